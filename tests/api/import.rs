use base64::Engine;
use serde_json::{Value, json};

use crate::helpers::*;

/// A 10 × 10 room of 0.5 m cells walled all round.
fn room() -> String {
    let mut map = String::from("10 10 0.5\n");
    for r in 0..10 {
        let row: String = (0..10)
            .map(|c| {
                if r == 0 || r == 9 || c == 0 || c == 9 {
                    '#'
                } else {
                    '.'
                }
            })
            .collect();
        map.push_str(&row);
        map.push('\n');
    }
    map
}

/// A 6 × 4 Moving AI map with a wall cell in the middle.
const TINY_MAP: &str = "type octile\nheight 4\nwidth 6\nmap\n......\n......\n..@...\n......\n";

async fn import(app: &TestApp, body: &Value) -> reqwest::Response {
    app.post_json("/v1/scenarios/import", body).await
}

#[tokio::test]
async fn an_inline_text_map_with_start_and_goal_is_stored_and_runs_as_an_episode() {
    let app = spawn_app().await;
    let r = import(
        &app,
        &json!({"content": room(), "name": "room", "start": {"x": 1.25, "y": 1.25}, "goal": {"x": 3.75, "y": 3.75}}),
    )
    .await;
    assert_eq!(r.status(), 201);
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["format"], "text");
    assert_eq!(body["skipped"], json!([]));
    let scenario = &body["scenarios"][0];
    assert_eq!(scenario["name"], "room");
    let id = scenario["id"].as_str().unwrap();
    let stored = app.get_json(&format!("/v1/scenarios/{id}")).await;
    assert_eq!(stored["world"]["grid"]["rows"][0], "##########");
    // Facing the goal when no theta is given.
    let theta = stored["start"]["theta"].as_f64().unwrap();
    assert!((theta - std::f64::consts::FRAC_PI_4).abs() < 1e-9);

    let episode = app
        .submit_episode(json!({"scenario_id": id, "max_steps": 3000}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{episode}")).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    assert_eq!(episode["outcome"], "reached_goal", "{episode}");
    app.stop().await;
}

#[tokio::test]
async fn store_false_converts_without_storing() {
    let app = spawn_app().await;
    let r = import(
        &app,
        &json!({"content": room(), "start": {"x": 1.25, "y": 1.25, "theta": 0.0}, "goal": {"x": 3.75, "y": 3.75}, "store": false}),
    )
    .await;
    assert_eq!(r.status(), 200);
    let body: Value = r.json().await.unwrap();
    assert!(body["scenarios"][0].get("id").is_none());
    assert_eq!(body["scenarios"][0]["start"]["theta"], 0.0);
    let listed = app.get_json("/v1/scenarios?limit=100").await;
    assert!(
        listed["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["source"] == "builtin")
    );
    app.stop().await;
}

#[tokio::test]
async fn a_map_with_a_short_row_is_a_422_pointing_at_content_with_the_line() {
    let app = spawn_app().await;
    let r = import(
        &app,
        &json!({"content": "4 3 1.0\n....\n...\n....\n", "start": {"x": 0.5, "y": 0.5}, "goal": {"x": 3.5, "y": 2.5}}),
    )
    .await;
    let problem = assert_problem(r, 422).await;
    assert_eq!(problem["errors"][0]["pointer"], "/content");
    let detail = problem["errors"][0]["detail"].as_str().unwrap();
    assert!(detail.contains("line 3"), "{detail}");
    app.stop().await;
}

#[tokio::test]
async fn a_moving_ai_map_and_its_scen_make_one_scenario_per_buildable_problem() {
    let app = spawn_app().await;
    let scen = "version 1\n\
        0\ttiny.map\t6\t4\t0\t0\t5\t3\t6.0\n\
        0\ttiny.map\t6\t4\t5\t0\t0\t3\t6.0\n\
        0\ttiny.map\t6\t4\t2\t2\t0\t0\t3.0\n\
        0\ttiny.map\t6\t4\t0\t3\t5\t0\t6.0\n";
    let r = import(
        &app,
        &json!({"content": TINY_MAP, "problems": scen, "name": "tiny.map", "cell": 1.0}),
    )
    .await;
    assert_eq!(r.status(), 201);
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["format"], "movingai", "format detected");
    let names: Vec<&str> = body["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["tiny#0", "tiny#1", "tiny#3"]);
    // The third starts inside the wall cell: skipped and said so.
    assert_eq!(body["skipped"][0]["index"], 2);
    assert_eq!(body["skipped"][0]["name"], "tiny#2");
    assert_eq!(body["skipped"][0]["errors"][0]["pointer"], "/start");
    for s in body["scenarios"].as_array().unwrap() {
        let id = s["id"].as_str().unwrap();
        app.get_json(&format!("/v1/scenarios/{id}")).await;
    }
    app.stop().await;
}

#[tokio::test]
async fn a_problem_file_for_another_map_is_a_422_pointing_at_problems() {
    let app = spawn_app().await;
    let scen = "version 1\n0\tother.map\t6\t4\t0\t0\t5\t3\t6.0\n";
    let r = import(
        &app,
        &json!({"content": TINY_MAP, "problems": scen, "name": "tiny.map"}),
    )
    .await;
    let problem = assert_problem(r, 422).await;
    assert_eq!(problem["errors"][0]["pointer"], "/problems");
    assert!(problem["detail"].as_str().unwrap().contains("line 2"));
    app.stop().await;
}

#[tokio::test]
async fn an_import_where_no_problem_builds_is_a_422() {
    let app = spawn_app().await;
    // The start is the centre of a wall cell.
    let r = import(
        &app,
        &json!({"content": room(), "start": {"x": 0.25, "y": 0.25}, "goal": {"x": 3.75, "y": 3.75}}),
    )
    .await;
    let problem = assert_problem(r, 422).await;
    assert_eq!(problem["errors"][0]["pointer"], "/start");
    app.stop().await;
}

#[tokio::test]
async fn formats_are_detected_and_a_bare_map_or_an_unknown_format_is_a_422() {
    let app = spawn_app().await;
    let r = import(&app, &json!({"content": room()})).await;
    assert_eq!(
        assert_problem(r, 422).await["errors"][0]["pointer"],
        "/start"
    );
    let r = import(&app, &json!({"content": "hello\n"})).await;
    let problem = assert_problem(r, 422).await;
    assert_eq!(problem["errors"][0]["pointer"], "/content");
    assert!(problem["detail"].as_str().unwrap().contains("format"));
    let r = import(&app, &json!({"content": room(), "cell": 2.0, "start": {"x": 1.25, "y": 1.25}, "goal": {"x": 3.75, "y": 3.75}})).await;
    assert_eq!(
        assert_problem(r, 422).await["errors"][0]["pointer"],
        "/cell"
    );
    app.stop().await;
}

#[tokio::test]
async fn a_ros_map_with_its_pgm_in_base64_is_imported() {
    let app = spawn_app().await;
    let yaml = "image: room.pgm\nresolution: 0.5\norigin: [-1.0, -1.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    let mut pgm = b"P5\n8 8\n255\n".to_vec();
    for r in 0..8 {
        for c in 0..8 {
            pgm.push(if r == 0 || r == 7 || c == 0 || c == 7 {
                0
            } else {
                254
            });
        }
    }
    let r = import(
        &app,
        &json!({
            "content": yaml,
            "pgm_base64": base64::engine::general_purpose::STANDARD.encode(&pgm),
            "start": {"x": 0.25, "y": 0.25},
            "goal": {"x": 1.75, "y": 1.75},
        }),
    )
    .await;
    assert_eq!(r.status(), 201, "{:?}", r.text().await);
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["format"], "ros");
    assert_eq!(
        body["scenarios"][0]["world"]["grid"]["origin"],
        json!([-1.0, -1.0])
    );
    let r = import(&app, &json!({"content": yaml, "pgm_base64": "not base64!", "start": {"x": 0.25, "y": 0.25}, "goal": {"x": 1.75, "y": 1.75}})).await;
    assert_eq!(
        assert_problem(r, 422).await["errors"][0]["pointer"],
        "/pgm_base64"
    );
    app.stop().await;
}

#[tokio::test]
async fn the_shared_barn_problem_imports_as_one_scenario() {
    let (Some(json_path), Some(map_path)) = (
        crate::maps::shared("barn/maps/barn_000.json"),
        crate::maps::shared("barn/maps/barn_000.txt"),
    ) else {
        return;
    };
    let json_text = std::fs::read_to_string(json_path).unwrap();
    let map = std::fs::read_to_string(map_path).unwrap();
    let app = spawn_app().await;
    let r = import(&app, &json!({"content": json_text, "barn_map": map})).await;
    assert_eq!(r.status(), 201, "{:?}", r.text().await);
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["format"], "barn");
    assert_eq!(body["scenarios"].as_array().unwrap().len(), 1);
    assert_eq!(body["scenarios"][0]["name"], "barn_000");
    let r = import(&app, &json!({"content": json_text})).await;
    assert_eq!(
        assert_problem(r, 422).await["errors"][0]["pointer"],
        "/barn_map"
    );
    app.stop().await;
}
