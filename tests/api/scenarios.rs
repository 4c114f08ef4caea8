use serde_json::{Value, json};

use crate::helpers::*;

pub fn box_world() -> Value {
    json!({
        "name": "box",
        "world": {"obstacles": [
            {"type": "polygon", "points": [[1.5, 1.0], [2.5, 1.0], [2.5, 2.0], [1.5, 2.0]]},
            {"type": "segment", "from": [-2.0, 3.0], "to": [0.5, 3.0]},
            {"type": "circle", "center": [4.0, 0.5], "radius": 0.3}
        ]},
        "start": {"x": 0.0, "y": 0.0, "theta": 0.7},
        "goal": {"x": 3.5, "y": 3.5}
    })
}

#[tokio::test]
async fn a_posted_scenario_is_stored_under_its_location() {
    let app = spawn_app().await;
    let response = app.post_json("/v1/scenarios", &box_world()).await;
    assert_eq!(response.status(), 201);
    let location = response.headers()["location"].to_str().unwrap().to_owned();
    let created: Value = response.json().await.unwrap();
    assert_eq!(
        location,
        format!("/v1/scenarios/{}", created["id"].as_str().unwrap())
    );
    let fetched = app.get_json(&location).await;
    assert_eq!(fetched, created);
    assert_eq!(fetched["source"], "user");
    assert_eq!(fetched["world"]["obstacles"][2]["radius"], 0.3);
    assert_eq!(fetched["goal"], json!({"x": 3.5, "y": 3.5}));
    app.stop().await;
}

#[tokio::test]
async fn the_scenario_list_starts_with_the_builtin_paper_worlds_then_pages_stored_ones() {
    let app = spawn_app().await;
    let mut stored = Vec::new();
    for i in 0..3 {
        let mut world = box_world();
        world["name"] = json!(format!("box {i}"));
        let r: Value = app
            .post_json("/v1/scenarios", &world)
            .await
            .json()
            .await
            .unwrap();
        stored.push(r["id"].as_str().unwrap().to_owned());
    }
    let mut ids = Vec::new();
    let mut cursor: Option<String> = None;
    for _ in 0..20 {
        let path = match &cursor {
            None => "/v1/scenarios?limit=4".to_owned(),
            Some(c) => format!("/v1/scenarios?limit=4&cursor={c}"),
        };
        let page = app.get_json(&path).await;
        let items = page["items"].as_array().unwrap();
        assert!(items.len() <= 4);
        ids.extend(items.iter().map(|s| {
            let id = s["id"].as_str().unwrap().to_owned();
            (s["created_at"].as_str().unwrap_or("").to_owned(), id)
        }));
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => break,
        }
    }
    let builtins: Vec<&str> = ids[..9].iter().map(|(_, id)| id.as_str()).collect();
    assert_eq!(builtins, culdesac::builtin::NAMES);
    // Then the stored ones, newest first (ties within a millisecond by id).
    let rest = ids[9..].to_vec();
    let mut newest_first = rest.clone();
    newest_first.sort_by(|a, b| b.cmp(a));
    assert_eq!(rest, newest_first);
    let mut rest_ids: Vec<String> = rest.into_iter().map(|(_, id)| id).collect();
    rest_ids.sort();
    stored.sort();
    assert_eq!(rest_ids, stored);
    app.stop().await;
}

#[tokio::test]
async fn a_builtin_scenario_is_found_by_its_name() {
    let app = spawn_app().await;
    let u = app.get_json("/v1/scenarios/u").await;
    assert_eq!(u["id"], "u");
    assert_eq!(u["source"], "builtin");
    assert_eq!(u["name"], "u");
    assert!(u["world"]["obstacles"].as_array().unwrap().len() >= 3);
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_scenario_id_is_a_404_problem() {
    let app = spawn_app().await;
    let body = assert_problem(app.get("/v1/scenarios/nope").await, 404).await;
    let detail = body["detail"].as_str().unwrap();
    assert!(detail.contains("nope"));
    // …and says which ids exist: every built-in, and where the stored ones are.
    assert!(
        detail.contains("open, corner, u, loop, recursive-u, snail, dead-end, convex-concave, long-wall, or trap-N (N from 0 to 9999)"),
        "{detail}"
    );
    assert!(detail.contains("GET /v1/scenarios"), "{detail}");
    // The same words where a request body names an unknown scenario.
    let body = assert_problem(
        app.post_json("/v1/episodes", &serde_json::json!({"scenario_id": "snial"}))
            .await,
        404,
    )
    .await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("the built-in worlds are open, corner")
    );
    app.stop().await;
}

#[tokio::test]
async fn a_scenario_with_a_negative_radius_is_rejected_with_a_pointer_to_the_radius() {
    let app = spawn_app().await;
    let mut world = box_world();
    world["world"]["obstacles"][2]["radius"] = json!(-1.0);
    let body = assert_problem(app.post_json("/v1/scenarios", &world).await, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/world/obstacles/2/radius");
    assert!(
        body["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("radius")
    );
    app.stop().await;
}

#[tokio::test]
async fn a_start_inside_an_obstacle_is_rejected_with_a_pointer_to_the_start() {
    let app = spawn_app().await;
    let mut world = box_world();
    world["start"] = json!({"x": 2.0, "y": 1.5, "theta": 0.0});
    let body = assert_problem(app.post_json("/v1/scenarios", &world).await, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/start");
    app.stop().await;
}

#[tokio::test]
async fn a_misspelt_scenario_field_is_rejected_not_ignored() {
    let app = spawn_app().await;
    let mut world = box_world();
    world["goal_tolerence"] = json!(0.3);
    let body = assert_problem(app.post_json("/v1/scenarios", &world).await, 422).await;
    assert!(
        body["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("goal_tolerence")
    );
    app.stop().await;
}
