//! Many requests at once, on a SQLite file and on PostgreSQL (each test body
//! takes the app; the `sqlite_`/`postgres_` wrappers start it).

use std::collections::HashSet;

use serde_json::json;

use crate::helpers::*;

async fn many_episodes_submitted_at_once_all_complete_and_none_is_lost(app: TestApp) {
    let submissions = (0..40).map(|seed| {
        let app = &app;
        async move {
            app.submit_episode(json!({"scenario_id": "corner", "seed": seed, "max_steps": 2000}))
                .await
        }
    });
    let ids: Vec<String> = futures::future::join_all(submissions).await;
    assert_eq!(ids.iter().collect::<HashSet<_>>().len(), 40);
    for id in &ids {
        let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
        assert_eq!(episode["status"], "completed", "{episode}");
        assert_eq!(episode["attempts"], 1);
    }
    let listed = app.get_json("/v1/episodes?limit=100").await;
    let listed: HashSet<String> = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(listed, ids.into_iter().collect());
    app.stop().await;
}

fn no_workers_five_places() -> culdesac::config::Limits {
    culdesac::config::Limits {
        episode_workers: 0,
        episode_queue: 5,
        ..test_limits()
    }
}

async fn a_full_episode_queue_answers_503_with_retry_after_and_only_when_full(app: TestApp) {
    let submissions = (0..12).map(|seed| {
        let app = &app;
        async move {
            app.post_json(
                "/v1/episodes",
                &json!({"scenario_id": "open", "seed": seed}),
            )
            .await
        }
    });
    let responses = futures::future::join_all(submissions).await;
    let mut accepted = 0;
    for r in responses {
        match r.status().as_u16() {
            202 => accepted += 1,
            503 => {
                assert!(r.headers().get("retry-after").is_some());
                assert_problem(r, 503).await;
            }
            other => panic!("unexpected status {other}"),
        }
    }
    assert_eq!(accepted, 5, "exactly the capacity is admitted");
    // Cancelling one frees a place.
    let page = app.get_json("/v1/episodes").await;
    let id = page["items"][0]["id"].as_str().unwrap().to_owned();
    let cancel = app
        .client
        .post(app.url(&format!("/v1/episodes/{id}/cancel")))
        .send()
        .await
        .unwrap();
    // No worker runs, so the episode is queued: cancelled at once.
    assert_eq!(cancel.status(), 202);
    let cancelled: serde_json::Value = cancel.json().await.unwrap();
    assert_eq!(cancelled["id"], id.as_str());
    assert_eq!(cancelled["status"], "cancelled", "{cancelled}");
    let r = app
        .post_json("/v1/episodes", &json!({"scenario_id": "open"}))
        .await;
    assert_eq!(r.status(), 202);
    app.stop().await;
}

#[tokio::test]
async fn sqlite_many_episodes_submitted_at_once_all_complete_and_none_is_lost() {
    many_episodes_submitted_at_once_all_complete_and_none_is_lost(spawn_app().await).await;
}

#[tokio::test]
async fn postgres_many_episodes_submitted_at_once_all_complete_and_none_is_lost() {
    let name = "postgres_many_episodes_submitted_at_once_all_complete_and_none_is_lost";
    if let Some(app) = spawn_app_on_postgres(name, test_limits()).await {
        many_episodes_submitted_at_once_all_complete_and_none_is_lost(app).await;
    }
}

#[tokio::test]
async fn sqlite_a_full_episode_queue_answers_503_with_retry_after_and_only_when_full() {
    let app = spawn_app_with(no_workers_five_places()).await;
    a_full_episode_queue_answers_503_with_retry_after_and_only_when_full(app).await;
}

#[tokio::test]
async fn postgres_a_full_episode_queue_answers_503_with_retry_after_and_only_when_full() {
    let name = "postgres_a_full_episode_queue_answers_503_with_retry_after_and_only_when_full";
    if let Some(app) = spawn_app_on_postgres(name, no_workers_five_places()).await {
        a_full_episode_queue_answers_503_with_retry_after_and_only_when_full(app).await;
    }
}

/// Another process holding SQLite's write lock past the busy timeout makes
/// a write answer 503 with `Retry-After` (a moment later it can succeed),
/// not 500, and the refused request leaves nothing behind.
#[tokio::test]
async fn a_write_lock_held_elsewhere_past_the_timeout_answers_503_and_writes_nothing() {
    use sqlx::Connection;
    let app = spawn_app().await;
    let before = app.get_json("/v1/episodes?limit=100").await["items"]
        .as_array()
        .unwrap()
        .len();
    let url = format!("sqlite://{}", app.database().display());
    let mut other = sqlx::SqliteConnection::connect(&url).await.unwrap();
    sqlx::query("BEGIN IMMEDIATE")
        .execute(&mut other)
        .await
        .unwrap();

    let response = app
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "corner", "seed": 1, "max_steps": 100}),
        )
        .await;
    assert_eq!(response.headers()["retry-after"], "1");
    let problem = assert_problem(response, 503).await;
    assert_eq!(problem["type"], "urn:culdesac:problem:database-busy");

    sqlx::query("ROLLBACK").execute(&mut other).await.unwrap();
    other.close().await.unwrap();
    let listed = app.get_json("/v1/episodes?limit=100").await;
    assert_eq!(listed["items"].as_array().unwrap().len(), before);
    // The same request, retried, is admitted.
    app.submit_episode(json!({"scenario_id": "corner", "seed": 1, "max_steps": 100}))
        .await;
    app.stop().await;
}
