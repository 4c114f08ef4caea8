//! The request bodies are read as their published JSON Schema reads them:
//! what the schema forbids is refused, what it allows is accepted.

use serde_json::json;

use crate::helpers::{assert_problem, spawn_app};

#[tokio::test]
async fn a_struct_sent_as_an_array_is_refused_with_its_pointer() {
    let app = spawn_app().await;
    let mut scenario = crate::scenarios::box_world();
    scenario["robot"] = json!([]);
    let body = assert_problem(app.post_json("/v1/scenarios", &scenario).await, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/robot");
    let detail = body["errors"][0]["detail"].as_str().unwrap();
    assert!(detail.contains("expected struct RobotSpec"), "{detail}");

    let r = app
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "u", "controller": ["pure_fuzzy"]}),
        )
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/controller");
    app.stop().await;
}

#[tokio::test]
async fn an_integral_float_is_an_integer_as_json_schema_says() {
    let app = spawn_app().await;
    let r = app
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "u", "seed": 7.0, "max_steps": 50.0}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let episode: serde_json::Value = r.json().await.unwrap();
    assert_eq!(episode["seed"], 7);
    assert_eq!(episode["max_steps"], 50);
    let r = app
        .post_json("/v1/episodes", &json!({"scenario_id": "u", "seed": 7.5}))
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/seed");
    app.stop().await;
}

#[tokio::test]
async fn the_largest_uint64_seed_is_accepted_as_the_schema_says() {
    let app = spawn_app().await;
    let r = app
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "u", "seed": u64::MAX, "max_steps": 10}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let spec: serde_json::Value = app.get("/openapi.json").await.json().await.unwrap();
    let seed = &spec["components"]["schemas"]["EpisodeRequest"]["properties"]["seed"];
    assert_eq!(seed["format"], "uint64");
    assert_eq!(seed["minimum"], 0);
    assert_eq!(seed["maximum"], u64::MAX);
    app.stop().await;
}
