use serde_json::{Value, json};

use crate::helpers::*;

async fn submit(app: &TestApp, body: &Value) -> String {
    let r = app.post_json("/v1/tuning-jobs", body).await;
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    let location = r.headers()["location"].to_str().unwrap().to_owned();
    let job: Value = r.json().await.unwrap();
    let id = job["id"].as_str().unwrap().to_owned();
    assert_eq!(location, format!("/v1/tuning-jobs/{id}"));
    assert_eq!(job["progress"]["generation"], 0);
    id
}

async fn events(app: &TestApp, id: &str) -> Vec<SseEvent> {
    SseReader::new(app.get(&format!("/v1/tuning-jobs/{id}/events")).await)
        .collect()
        .await
}

#[tokio::test]
async fn a_tuning_job_completes_with_a_controller_that_can_drive_an_episode() {
    let app = spawn_app().await;
    let id = submit(&app, &small_tuning(7)).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["progress"]["generation"], 3);
    assert_eq!(job["progress"]["generations"], 3);
    assert!(job["progress"]["best_fitness"].is_f64());
    assert!(job["progress"]["mean_fitness"].is_f64());
    let controller_id = job["controller_id"].as_str().unwrap();
    let controller = app
        .get_json(&format!("/v1/controllers/{controller_id}"))
        .await;
    assert_eq!(controller["kind"], "genetic_fuzzy");
    assert_eq!(controller["source"], json!({"tuning_job": id}));
    assert!(controller["params"]["fuzzy"].is_object());
    let listed = app.get_json("/v1/controllers").await;
    // The built-in controllers (one per kind) come first, then the tuned one.
    let builtins = culdesac::nav::ControllerKind::ALL.len();
    assert_eq!(listed["items"][builtins]["id"], controller_id);

    let episode = app
        .submit_episode(
            json!({"scenario_id": "u", "controller_id": controller_id, "max_steps": 3000}),
        )
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{episode}")).await;
    assert_eq!(episode["status"], "completed");
    assert_eq!(episode["controller_id"], controller_id);
    assert_eq!(episode["controller"]["params"], controller["params"]);

    let jobs = app.get_json("/v1/tuning-jobs").await;
    assert_eq!(jobs["items"][0]["id"], id.as_str());
    app.stop().await;
}

#[tokio::test]
async fn the_events_stream_follows_live_generations_and_replays_them_in_the_same_order() {
    let app = spawn_app().await;
    let id = submit(&app, &small_tuning(3)).await;
    let live = events(&app, &id).await;
    let replay = events(&app, &id).await;
    assert_eq!(live, replay);
    let (last, generations) = live.split_last().unwrap();
    assert_eq!(generations.len(), 3);
    for (i, e) in generations.iter().enumerate() {
        assert_eq!(e.event, "generation");
        assert_eq!(e.id.as_deref(), Some((i + 1).to_string().as_str()));
        let data: Value = serde_json::from_str(&e.data).unwrap();
        assert_eq!(data["generation"], i);
        // One numbering for people: `completed` is the event id and the
        // job's progress.generation after it.
        assert_eq!(data["completed"], i + 1);
        assert_eq!(data["generations"], 3);
        assert!(data["best_fitness"].is_f64());
    }
    assert_eq!(last.event, "completed");
    let data: Value = serde_json::from_str(&last.data).unwrap();
    let job = app.get_json(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(data["controller_id"], job["controller_id"]);

    let resumed = SseReader::new(
        app.client
            .get(app.url(&format!("/v1/tuning-jobs/{id}/events")))
            .header("last-event-id", "2")
            .send()
            .await
            .unwrap(),
    )
    .collect()
    .await;
    assert_eq!(resumed, live[2..]);
    app.stop().await;
}

#[tokio::test]
async fn a_running_tuning_job_is_cancelled_at_a_safe_point_and_its_stream_says_so() {
    let app = spawn_app().await;
    let mut request = small_tuning(5);
    request["generations"] = json!(1000);
    let id = submit(&app, &request).await;
    let path = format!("/v1/tuning-jobs/{id}");
    app.wait_for(&path, |j| j["progress"]["generation"].as_u64() >= Some(1))
        .await;
    let r = app
        .client
        .post(app.url(&format!("{path}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = app.wait_finished(&path).await;
    assert_eq!(job["status"], "cancelled");
    assert!(job["controller_id"].is_null());
    let stream = events(&app, &id).await;
    assert_eq!(stream.last().unwrap().event, "cancelled");
    let generations = stream.len() - 1;
    assert_eq!(
        generations as u64,
        job["progress"]["generation"].as_u64().unwrap()
    );
    // Cancelling again changes nothing.
    let r = app
        .client
        .post(app.url(&format!("{path}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    assert_eq!(app.get_json(&path).await["status"], "cancelled");
    app.stop().await;
}

#[tokio::test]
async fn inline_training_scenarios_are_accepted_and_validated_with_pointers() {
    let app = spawn_app().await;
    let mut bad = crate::scenarios::box_world();
    bad["goal"] = json!({"x": 2.0, "y": 1.5});
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenarios": [crate::scenarios::box_world(), bad], "population": 4, "generations": 1}),
        )
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenarios/1/goal");
    let mut request = small_tuning(1);
    request.as_object_mut().unwrap().remove("scenario_ids");
    request["scenarios"] = json!([crate::scenarios::box_world()]);
    request["generations"] = json!(1);
    let id = submit(&app, &request).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed");
    assert_eq!(job["scenario_count"], 1);
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_tuning_job_is_a_404_problem_on_every_tuning_route() {
    let app = spawn_app().await;
    assert_problem(app.get("/v1/tuning-jobs/nope").await, 404).await;
    assert_problem(app.get("/v1/tuning-jobs/nope/events").await, 404).await;
    let r = app
        .client
        .post(app.url("/v1/tuning-jobs/nope/cancel"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    // An episode's id is not a tuning job's.
    let episode = app.submit_episode(json!({"scenario_id": "open"})).await;
    assert_problem(app.get(&format!("/v1/tuning-jobs/{episode}")).await, 404).await;
    app.stop().await;
}
