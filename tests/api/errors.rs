use serde_json::{Value, json};

use crate::helpers::*;

#[tokio::test]
async fn malformed_json_is_a_400_problem() {
    let app = spawn_app().await;
    let r = app
        .post_raw(
            "/v1/episodes",
            "application/json",
            b"{\"scenario_id\": ".to_vec(),
        )
        .await;
    assert_problem(r, 400).await;
    app.stop().await;
}

#[tokio::test]
async fn a_body_that_is_not_declared_json_is_a_415_problem() {
    let app = spawn_app().await;
    for content_type in ["text/plain", "application/x-www-form-urlencoded"] {
        let r = app
            .post_raw("/v1/scenarios", content_type, b"{}".to_vec())
            .await;
        assert_problem(r, 415).await;
    }
    let r = app
        .client
        .post(app.url("/v1/episodes"))
        .body("{}")
        .send()
        .await
        .unwrap();
    assert_problem(r, 415).await;
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_field_is_rejected_with_its_pointer() {
    let app = spawn_app().await;
    let r = app
        .post_json("/v1/episodes", &json!({"scenario_id": "u", "sed": 3}))
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/sed");
    assert!(
        body["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("sed")
    );
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenario_ids": ["u"], "populaton": 4}),
        )
        .await;
    assert_problem(r, 422).await;
    app.stop().await;
}

#[tokio::test]
async fn an_invalid_inline_scenario_points_into_the_request_body() {
    let app = spawn_app().await;
    let mut scenario = crate::scenarios::box_world();
    scenario["world"]["obstacles"][0] = json!({"type": "circle", "center": [3, 3], "radius": -2});
    let r = app
        .post_json("/v1/episodes", &json!({"scenario": scenario}))
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(
        body["errors"][0]["pointer"],
        "/scenario/world/obstacles/0/radius"
    );
    let mut scenario = crate::scenarios::box_world();
    scenario["start"]["x"] = json!("zero");
    let body = assert_problem(
        app.post_json("/v1/episodes", &json!({"scenario": scenario}))
            .await,
        422,
    )
    .await;
    assert_eq!(body["errors"][0]["pointer"], "/scenario/start/x");
    app.stop().await;
}

#[tokio::test]
async fn episode_requests_that_make_no_sense_are_422_problems_with_pointers() {
    let app = spawn_app().await;
    let cases = [
        (json!({}), "/scenario"),
        (
            json!({"scenario_id": "u", "scenario": crate::scenarios::box_world()}),
            "/scenario_id",
        ),
        (json!({"scenario_id": "u", "max_steps": 0}), "/max_steps"),
        (
            json!({"scenario_id": "u", "max_steps": 1_000_001}),
            "/max_steps",
        ),
        (json!({"scenario_id": "u", "seed": -1}), "/seed"),
        (
            json!({"scenario_id": "u", "controller": {"kind": "pure_fuzzy", "params": {"fuzzy": {"speed_high": 7}}}}),
            "/controller/params/fuzzy/speed_high",
        ),
        (
            json!({"scenario_id": "u", "controller": {"kind": "teleport"}}),
            "/controller/kind",
        ),
        (
            json!({"scenario_id": "u", "controller_id": "pure_fuzzy", "controller": {"kind": "pure_fuzzy"}}),
            "/controller_id",
        ),
    ];
    for (request, pointer) in cases {
        let body = assert_problem(app.post_json("/v1/episodes", &request).await, 422).await;
        assert_eq!(body["errors"][0]["pointer"], pointer, "{request}: {body}");
    }
    let r = app
        .post_json("/v1/episodes", &json!({"scenario_id": "nope"}))
        .await;
    let body = assert_problem(r, 404).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenario_id");
    app.stop().await;
}

#[tokio::test]
async fn tuning_requests_out_of_bounds_are_422_problems_with_pointers() {
    let app = spawn_app().await;
    let cases = [
        (
            json!({"scenario_ids": ["u"], "population": 2}),
            "/population",
        ),
        (
            json!({"scenario_ids": ["u"], "generations": 0}),
            "/generations",
        ),
        (
            json!({"scenario_ids": ["u"], "mutation_rate": 1.5}),
            "/mutation_rate",
        ),
        (
            json!({"scenario_ids": ["u"], "max_steps": 100_001}),
            "/max_steps",
        ),
        (json!({"scenario_ids": []}), "/scenario_ids"),
        (json!({}), "/scenario_ids"),
    ];
    for (request, pointer) in cases {
        let body = assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;
        assert_eq!(body["errors"][0]["pointer"], pointer, "{request}: {body}");
    }
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenario_ids": ["u", "nowhere"]}),
        )
        .await;
    let body = assert_problem(r, 404).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenario_ids/1");
    app.stop().await;
}

#[tokio::test]
async fn a_body_over_the_limit_is_a_413_problem() {
    let app = spawn_app().await;
    let mut body = b"{\"name\": \"".to_vec();
    body.extend(std::iter::repeat_n(b'x', 9 * 1024 * 1024));
    body.extend(b"\"}");
    let r = app
        .post_raw("/v1/scenarios", "application/json", body)
        .await;
    assert_problem(r, 413).await;
    app.stop().await;
}

#[tokio::test]
async fn a_large_grid_within_the_limit_is_accepted() {
    let app = spawn_app().await;
    let side = 1024;
    let mut rows = vec![".".repeat(side); side];
    rows[side / 2] = "#".repeat(side / 4) + &".".repeat(side - side / 4);
    let scenario = json!({
        "world": {"obstacles": [], "grid": {"cell": 0.05, "origin": [-25.6, -25.6], "rows": rows}},
        "start": {"x": 0.0, "y": -5.0, "theta": 1.57},
        "goal": {"x": 0.0, "y": 5.0}
    });
    let r = app.post_json("/v1/scenarios", &scenario).await;
    assert_eq!(r.status(), 201, "{:?}", r.text().await);
    app.stop().await;
}

#[tokio::test]
async fn unknown_routes_and_methods_are_404_and_405_problems() {
    let app = spawn_app().await;
    assert_problem(app.get("/v2/nothing").await, 404).await;
    let r = app
        .client
        .delete(app.url("/v1/episodes"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 405).await;
    let r = app
        .client
        .put(app.url("/v1/scenarios/u"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 405).await;
    app.stop().await;
}

#[tokio::test]
async fn bad_page_parameters_are_400_problems() {
    let app = spawn_app().await;
    for path in [
        "/v1/episodes?limit=0",
        "/v1/episodes?limit=101",
        "/v1/episodes?limit=ten",
        "/v1/episodes?cursor=zz",
        "/v1/scenarios?cursor=q1",
        "/v1/controllers?cursor=b99",
    ] {
        let body = assert_problem(app.get(path).await, 400).await;
        assert!(body["errors"][0]["parameter"].is_string(), "{path}: {body}");
    }
    app.stop().await;
}

#[tokio::test]
async fn nothing_a_client_sends_crashes_the_server_or_changes_stored_data() {
    let app = spawn_app().await;
    let stored: Value = app
        .post_json("/v1/scenarios", &crate::scenarios::box_world())
        .await
        .json()
        .await
        .unwrap();
    let deep = "[".repeat(100_000);
    let garbage: Vec<Vec<u8>> = vec![
        vec![0xff, 0xfe, 0x00, 0x01],
        deep.into_bytes(),
        b"null".to_vec(),
        b"[]".to_vec(),
        b"\"just a string\"".to_vec(),
        b"{\"world\": {\"obstacles\": [{\"type\": \"circle\", \"center\": [1e308, 1e308], \"radius\": 1e308}]}, \"start\": {\"x\": 0, \"y\": 0, \"theta\": 0}, \"goal\": {\"x\": 1, \"y\": 1}}".to_vec(),
        b"{\"world\": {\"obstacles\": [{\"type\": \"polygon\", \"points\": [[0,0],[1,1],[0,0]]}]}, \"start\": {\"x\": 5, \"y\": 5, \"theta\": 0}, \"goal\": {\"x\": 9, \"y\": 9}}".to_vec(),
        b"{\"world\": {\"obstacles\": [], \"grid\": {\"cell\": 0.0, \"origin\": [0,0], \"rows\": [\"#\"]}}, \"start\": {\"x\": 5, \"y\": 5, \"theta\": 0}, \"goal\": {\"x\": 9, \"y\": 9}}".to_vec(),
        b"{\"scenario_id\": \"u\", \"max_steps\": 18446744073709551616}".to_vec(),
    ];
    for path in ["/v1/scenarios", "/v1/episodes", "/v1/tuning-jobs"] {
        for body in &garbage {
            let r = app.post_raw(path, "application/json", body.clone()).await;
            let status = r.status().as_u16();
            assert!((400..500).contains(&status), "{path}: {status}");
            assert_eq!(r.headers()["content-type"], "application/problem+json");
        }
    }
    assert_eq!(app.get("/healthz").await.status(), 200);
    let again = app
        .get_json(&format!("/v1/scenarios/{}", stored["id"].as_str().unwrap()))
        .await;
    assert_eq!(again, stored);
    let page = app.get_json("/v1/scenarios?limit=100").await;
    assert_eq!(
        page["items"].as_array().unwrap().len(),
        culdesac::builtin::NAMES.len() + 1
    );
    app.stop().await;
}
