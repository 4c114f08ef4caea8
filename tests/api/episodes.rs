use serde_json::{Value, json};

use crate::helpers::*;

#[tokio::test]
async fn an_episode_by_scenario_id_runs_the_default_controller_to_an_outcome_with_metrics() {
    let app = spawn_app().await;
    let id = app
        .submit_episode(json!({"scenario_id": "u", "max_steps": 5000}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed");
    assert_eq!(episode["controller"]["kind"], "genetic_fuzzy");
    // The paper's U, default seed (0): the navigator gets out and reaches the goal.
    assert_eq!(episode["outcome"], "reached_goal", "{episode}");
    assert!(episode["metrics"]["steps"].as_u64().unwrap() > 0);
    assert!(episode["created_at"].is_string());
    assert_eq!(episode["scenario_id"], "u");
    app.stop().await;
}

#[tokio::test]
async fn an_inline_scenario_and_controller_give_the_same_episode_for_the_same_seed() {
    let app = spawn_app().await;
    let request = json!({
        "scenario": crate::scenarios::box_world(),
        "controller": {"kind": "pure_fuzzy", "params": {"fuzzy": {"speed_high": 0.1}}},
        "seed": 42,
        "max_steps": 4000,
    });
    let a = app.submit_episode(request.clone()).await;
    let b = app.submit_episode(request).await;
    let a_done = app.wait_finished(&format!("/v1/episodes/{a}")).await;
    let b_done = app.wait_finished(&format!("/v1/episodes/{b}")).await;
    assert_eq!(a_done["status"], "completed");
    assert_eq!(a_done["controller"]["kind"], "pure_fuzzy");
    assert_eq!(a_done["controller"]["params"]["fuzzy"]["speed_high"], 0.1);
    assert_eq!(a_done["metrics"], b_done["metrics"]);
    let ta = app
        .get(&format!("/v1/episodes/{a}/trajectory"))
        .await
        .json::<Value>()
        .await
        .unwrap();
    let tb = app
        .get(&format!("/v1/episodes/{b}/trajectory"))
        .await
        .json::<Value>()
        .await
        .unwrap();
    assert_eq!(ta["samples"], tb["samples"]);
    app.stop().await;
}

#[tokio::test]
async fn episodes_are_listed_newest_first_in_pages() {
    let app = spawn_app().await;
    let mut ids = Vec::new();
    for seed in 0..5 {
        ids.push(
            app.submit_episode(json!({"scenario_id": "open", "seed": seed, "max_steps": 500}))
                .await,
        );
    }
    let first = app.get_json("/v1/episodes?limit=3").await;
    let cursor = first["next_cursor"].as_str().unwrap().to_owned();
    let second = app
        .get_json(&format!("/v1/episodes?limit=3&cursor={cursor}"))
        .await;
    assert!(second["next_cursor"].is_null());
    let listed: Vec<(String, String)> = first["items"]
        .as_array()
        .unwrap()
        .iter()
        .chain(second["items"].as_array().unwrap())
        .map(|e| {
            let at = e["created_at"].as_str().unwrap().to_owned();
            (at, e["id"].as_str().unwrap().to_owned())
        })
        .collect();
    // Newest first; episodes submitted in the same millisecond by id.
    let mut newest_first = listed.clone();
    newest_first.sort_by(|a, b| b.cmp(a));
    assert_eq!(listed, newest_first);
    let mut listed: Vec<String> = listed.into_iter().map(|(_, id)| id).collect();
    listed.sort();
    ids.sort();
    assert_eq!(listed, ids);
    app.stop().await;
}

#[tokio::test]
async fn a_queued_episode_is_cancelled_at_once() {
    let app = spawn_app_with(culdesac::config::Limits {
        episode_workers: 0,
        ..test_limits()
    })
    .await;
    let id = app.submit_episode(json!({"scenario_id": "open"})).await;
    let response = app
        .client
        .post(app.url(&format!("/v1/episodes/{id}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 202);
    let episode = app.get_json(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "cancelled");
    assert!(episode["outcome"].is_null());
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_episode_is_a_404_problem_on_every_episode_route() {
    let app = spawn_app().await;
    for path in [
        "/v1/episodes/nope",
        "/v1/episodes/nope/trajectory",
        "/v1/episodes/nope/plot.svg",
    ] {
        assert_problem(app.get(path).await, 404).await;
    }
    let r = app
        .client
        .post(app.url("/v1/episodes/nope/cancel"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    app.stop().await;
}
