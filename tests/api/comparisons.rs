use serde_json::{Value, json};

use crate::helpers::*;

async fn submit(app: &TestApp, body: &Value) -> String {
    let r = app.post_json("/v1/comparisons", body).await;
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    let location = r.headers()["location"].to_str().unwrap().to_owned();
    let job: Value = r.json().await.unwrap();
    let id = job["id"].as_str().unwrap().to_owned();
    assert_eq!(location, format!("/v1/comparisons/{id}"));
    assert!(job["results"].is_null());
    id
}

fn two_by_two() -> Value {
    json!({
        "scenario_ids": ["u", "open"],
        "controllers": [{"kind": "genetic_fuzzy"}, {"kind": "pure_fuzzy"}],
        "seeds": [1, 2],
    })
}

fn row<'a>(results: &'a [Value], controller: &str, scenario: &str) -> &'a Value {
    results
        .iter()
        .find(|r| r["controller"] == controller && r["scenario"] == scenario)
        .unwrap_or_else(|| panic!("no row {controller} × {scenario}"))
}

#[tokio::test]
async fn a_comparison_of_two_controllers_on_two_scenarios_completes_with_four_sane_rows() {
    let app = spawn_app().await;
    let id = submit(&app, &two_by_two()).await;
    let job = app.wait_finished(&format!("/v1/comparisons/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["runs"], 8);
    let results = job["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        assert_eq!(r["runs"], 2, "{r}");
        let rate = r["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{r}");
        let failed: u64 = r["failures"]
            .as_object()
            .unwrap()
            .values()
            .map(|n| n.as_u64().unwrap())
            .sum();
        assert_eq!(failed as f64, 2.0 * (1.0 - rate), "{r}");
        assert!(
            r["min_clearance_m"].as_f64().is_some_and(|c| c > 0.0),
            "{r}"
        );
    }
    // The paper's point: table 1 alone is trapped in the U, the navigator is not.
    let gf = row(results, "genetic_fuzzy", "u");
    assert_eq!(gf["success_rate"], 1.0, "{gf}");
    assert!(gf["mean_time_s"].as_f64().is_some_and(|t| t > 0.0));
    assert!(
        gf["path_efficiency"]
            .as_f64()
            .is_some_and(|e| e > 0.0 && e <= 1.0)
    );
    let pf = row(results, "pure_fuzzy", "u");
    assert_eq!(pf["success_rate"], 0.0, "{pf}");
    assert!(pf["mean_time_s"].is_null());

    let listed = app.get_json("/v1/comparisons").await;
    assert_eq!(listed["items"][0]["id"], id.as_str());
    app.stop().await;
}

#[tokio::test]
async fn the_same_request_gives_the_same_table() {
    let app = spawn_app().await;
    let body = json!({
        "scenario_ids": ["corner"],
        "controllers": [{"kind": "bug2"}, {"kind": "genetic_fuzzy"}],
        "seeds": [4],
        "max_steps": 5000,
    });
    let a = submit(&app, &body).await;
    let b = submit(&app, &body).await;
    let a = app.wait_finished(&format!("/v1/comparisons/{a}")).await;
    let b = app.wait_finished(&format!("/v1/comparisons/{b}")).await;
    assert_eq!(a["status"], "completed");
    assert_eq!(a["results"], b["results"]);
    app.stop().await;
}

#[tokio::test]
async fn the_plot_has_one_panel_per_cell_once_completed() {
    let app = spawn_app().await;
    let id = submit(&app, &two_by_two()).await;
    app.wait_finished(&format!("/v1/comparisons/{id}")).await;
    let r = app.get(&format!("/v1/comparisons/{id}/plot.svg")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let svg = r.text().await.unwrap();
    assert!(svg.starts_with("<svg"));
    // draw_panel paints one white, grey-edged background per panel.
    assert_eq!(svg.matches(r##"stroke="#d0d0d0""##).count(), 4);
    assert!(svg.contains("u · pure_fuzzy") && svg.contains("open · genetic_fuzzy"));
    app.stop().await;
}

#[tokio::test]
async fn repeated_controllers_get_numbered_labels_and_ids_are_labels() {
    let app = spawn_app().await;
    let id = submit(
        &app,
        &json!({
            "scenario_ids": ["open"],
            "controllers": [
                {"kind": "genetic_fuzzy"},
                {"kind": "genetic_fuzzy"},
                {"controller_id": "bug1"},
            ],
            "seeds": [1],
            "max_steps": 2000,
        }),
    )
    .await;
    let job = app.get_json(&format!("/v1/comparisons/{id}")).await;
    let labels: Vec<&str> = job["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, ["genetic_fuzzy", "genetic_fuzzy#2", "bug1"]);
    assert_eq!(job["controllers"][2]["controller_id"], "bug1");
    let job = app.wait_finished(&format!("/v1/comparisons/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["results"][1]["controller"], "genetic_fuzzy#2");
    app.stop().await;
}

#[tokio::test]
async fn bad_comparison_requests_are_422_with_pointers() {
    let app = spawn_app().await;
    let cases = [
        (
            json!({"scenario_ids": ["u"], "controllers": [{"kind": "teleport"}]}),
            "/controllers/0/kind",
        ),
        (
            json!({"scenario_ids": ["u"], "controllers": [{"kind": "genetic_fuzzy"}, {"kind": "pure_fuzzy", "params": {"fuzzy": {"speed_high": 7}}}]}),
            "/controllers/1/params/fuzzy/speed_high",
        ),
        (
            json!({"scenario_ids": [], "controllers": [{"kind": "bug2"}]}),
            "/scenario_ids",
        ),
        (
            json!({"scenario_ids": ["u"], "controllers": []}),
            "/controllers",
        ),
        (
            json!({"scenario_ids": ["u"], "controllers": [{"kind": "bug2"}], "seeds": (0..17).collect::<Vec<u64>>()}),
            "/seeds",
        ),
        (
            json!({"scenario_ids": ["u"], "controllers": [{"kind": "bug2"}], "max_steps": 0}),
            "/max_steps",
        ),
        (
            json!({"scenario_ids": ["u"], "controllers": [{}]}),
            "/controllers/0",
        ),
        (
            json!({"scenario_ids": vec!["u"; 32], "controllers": vec![json!({"kind": "bug2"}); 16], "seeds": [1, 2, 3, 4, 5]}),
            "",
        ),
    ];
    for (body, pointer) in cases {
        let r = app.post_json("/v1/comparisons", &body).await;
        let problem = assert_problem(r, 422).await;
        let pointers: Vec<&str> = problem["errors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["pointer"].as_str().unwrap())
            .collect();
        assert!(pointers.contains(&pointer), "{body}: {problem}");
    }
    app.stop().await;
}

#[tokio::test]
async fn unknown_ids_are_404() {
    let app = spawn_app().await;
    let r = app
        .post_json(
            "/v1/comparisons",
            &json!({"scenario_ids": ["u", "nowhere"], "controllers": [{"kind": "bug2"}]}),
        )
        .await;
    let problem = assert_problem(r, 404).await;
    assert_eq!(problem["errors"][0]["pointer"], "/scenario_ids/1");
    let r = app
        .post_json(
            "/v1/comparisons",
            &json!({"scenario_ids": ["u"], "controllers": [{"controller_id": "nobody"}]}),
        )
        .await;
    let problem = assert_problem(r, 404).await;
    assert_eq!(
        problem["errors"][0]["pointer"],
        "/controllers/0/controller_id"
    );
    assert_problem(app.get("/v1/comparisons/nothing").await, 404).await;
    assert_problem(app.get("/v1/comparisons/nothing/plot.svg").await, 404).await;
    app.stop().await;
}

#[tokio::test]
async fn the_plot_of_an_unfinished_comparison_is_a_409_problem() {
    // No comparison worker: the job stays queued.
    let app = spawn_app_with(culdesac::config::Limits {
        comparison_workers: 0,
        ..test_limits()
    })
    .await;
    let id = submit(&app, &two_by_two()).await;
    let problem = assert_problem(
        app.get(&format!("/v1/comparisons/{id}/plot.svg")).await,
        409,
    )
    .await;
    assert!(problem["detail"].as_str().unwrap().contains("queued"));
    app.stop().await;
}
