//! Live SSE streams at shutdown: they end with an explicit `shutdown` event
//! (not silently, not with the job's final event), and a client that
//! reconnects with `Last-Event-ID` to the next server on the same database
//! file continues exactly where it was.

use culdesac::config::Limits;
use serde_json::{Value, json};

use crate::helpers::*;
use crate::servers::Server;

fn limits(episode_workers: usize, tuning_workers: usize) -> Limits {
    Limits {
        episode_workers,
        tuning_workers,
        ..test_limits()
    }
}

fn assert_shutdown(event: &SseEvent) {
    assert_eq!(event.event, "shutdown", "{event:?}");
    assert_eq!(event.id, None, "it does not move Last-Event-ID");
    let data: Value = serde_json::from_str(&event.data).unwrap();
    assert_eq!(data["reason"], "server shutting down");
    assert!(data["retry_after_s"].as_u64().is_some_and(|s| s >= 1));
}

#[tokio::test]
async fn a_live_tuning_stream_ends_with_shutdown_and_continues_exactly_on_the_next_server() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("culdesac.db");
    let mut request = small_tuning(5);
    request["generations"] = json!(200);

    // First life: a few generations, then a graceful stop hands the job back
    // (200 generations of a few milliseconds: it cannot finish meanwhile).
    let first = Server::start(&db, limits(0, 1)).await;
    let job = first.post_json("/v1/tuning-jobs", &request).await;
    let path = format!("/v1/tuning-jobs/{}", job["id"].as_str().unwrap());
    first
        .wait_for(&path, |j| j["progress"]["generation"].as_u64() >= Some(2))
        .await;
    first.stop().await;

    // Second life without tuning workers: the job waits, the stream is live.
    let second = Server::start(&db, limits(0, 0)).await;
    let job = second.get_json(&path).await;
    assert_eq!(job["status"], "queued", "{job}");
    let stored = job["progress"]["generation"].as_u64().unwrap() as usize;
    let mut stream = second.events(&format!("{path}/events"), None).await;
    let mut seen = Vec::new();
    for _ in 0..stored {
        seen.push(stream.next().await.expect("a stored generation event"));
    }
    let stopping = tokio::spawn(second.stop());
    let rest = stream.collect().await;
    stopping.await.unwrap();
    assert_eq!(rest.len(), 1, "{rest:?}");
    assert_shutdown(&rest[0]);
    let last_id = seen.last().unwrap().id.clone().unwrap();

    // Third life: the job resumes; the stream continues after `last_id`.
    let third = Server::start(&db, limits(0, 1)).await;
    let resumed = third
        .events(&format!("{path}/events"), Some(&last_id))
        .await
        .collect()
        .await;
    let (end, continued) = resumed.split_last().unwrap();
    assert_eq!(end.event, "completed");
    seen.extend(continued.iter().cloned());
    let replay = third
        .events(&format!("{path}/events"), None)
        .await
        .collect()
        .await;
    assert_eq!(
        &replay[..replay.len() - 1],
        &seen[..],
        "no event lost or repeated"
    );
    assert_eq!(seen.len(), 200);
    third.stop().await;
}

#[tokio::test]
async fn a_live_trajectory_stream_ends_with_shutdown_and_resumes_on_the_next_server() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("culdesac.db");

    // No episode workers: the episode stays queued and its stream live.
    let first = Server::start(&db, limits(0, 1)).await;
    let episode = first
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "u", "seed": 3, "max_steps": 3000}),
        )
        .await;
    let id = episode["id"].as_str().unwrap().to_owned();
    let path = format!("/v1/episodes/{id}/trajectory");
    let plain = first.events(&path, None).await;
    let thinned = first.events(&format!("{path}?every=100"), None).await;
    let stopping = tokio::spawn(first.stop());
    for stream in [plain, thinned] {
        let events = stream.collect().await;
        assert_eq!(events.len(), 1, "{events:?}");
        assert_shutdown(&events[0]);
    }
    stopping.await.unwrap();

    // The next server runs it; a client resuming mid-way gets the rest.
    let second = Server::start(&db, limits(2, 1)).await;
    let resumed = second
        .events(&format!("{path}?every=100"), Some("250"))
        .await
        .collect()
        .await;
    let (end, samples) = resumed.split_last().unwrap();
    assert_eq!(end.event, "end");
    let full = second.get_json(&path).await;
    let full = full["samples"].as_array().unwrap();
    let last = full.len() - 1;
    let expected: Vec<usize> = (300..full.len())
        .step_by(100)
        .chain((last % 100 != 0).then_some(last))
        .collect();
    let ids: Vec<usize> = samples
        .iter()
        .map(|e| e.id.as_deref().unwrap().parse().unwrap())
        .collect();
    assert_eq!(ids, expected);
    for (event, i) in samples.iter().zip(&expected) {
        assert_eq!(
            &serde_json::from_str::<Value>(&event.data).unwrap(),
            &full[*i]
        );
    }
    second.stop().await;
}
