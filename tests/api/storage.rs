//! What the server keeps: the cap on stored samples per episode
//! (`max_stored_samples`, `stored_every`), retention (finished jobs
//! deleted, and evicted from the read cache), and the stored chunks' format
//! (compact since issue 17; text chunks of earlier versions still served).

use std::time::Duration;

use culdesac::config::Limits;
use culdesac::jobs::stored_stride;
use culdesac::nav::ControllerConfig;
use culdesac::scenario::ScenarioSpec;
use culdesac::sim::{Sample, run_episode};
use serde_json::{Value, json};

use culdesac::store::codec;
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{PgPool, SqlitePool};

use crate::helpers::{
    SseReader, TestApp, assert_problem, small_tuning, spawn_app, spawn_app_on_postgres,
    spawn_app_with, test_limits,
};

/// The motivating scenario: open space, the goal out of reach, so
/// the run lasts all its steps.
fn far_goal() -> Value {
    json!({
        "world": {"obstacles": [{"type": "circle", "center": [-50, -50], "radius": 1}]},
        "start": {"x": 0, "y": 0, "theta": 0.785},
        "goal": {"x": 9999, "y": 9999}
    })
}

/// Every sample of the run, one NDJSON line each, as an uncapped server
/// stores them (the default controller, as the server resolves it).
fn every_line(scenario: &Value, seed: u64, max_steps: u64) -> (Vec<Vec<u8>>, Value) {
    let spec: ScenarioSpec = serde_json::from_value(scenario.clone()).unwrap();
    let scenario = spec.build().expect("valid scenario");
    let mut controller = ControllerConfig::default()
        .to_spec()
        .build()
        .unwrap()
        .instantiate();
    let mut samples: Vec<Sample> = Vec::new();
    let report = run_episode(
        &scenario,
        controller.as_mut(),
        seed,
        max_steps,
        &mut samples,
    );
    let lines = samples
        .iter()
        .map(|s| serde_json::to_vec(s).unwrap())
        .collect();
    let summary = json!({"outcome": report.outcome, "metrics": report.metrics});
    (lines, summary)
}

async fn ndjson_lines(app: &TestApp, id: &str) -> Vec<Vec<u8>> {
    let response = app
        .client
        .get(app.url(&format!("/v1/episodes/{id}/trajectory")))
        .header("accept", "application/x-ndjson")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    let body = response.bytes().await.unwrap();
    body.split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .map(<[u8]>::to_vec)
        .collect()
}

#[tokio::test]
async fn a_capped_server_stores_every_kth_sample_and_the_last_and_says_so() {
    let cap = 1_000;
    let app = spawn_app_with(Limits {
        max_stored_samples: cap,
        ..test_limits()
    })
    .await;
    let max_steps = 50_000;
    let stride = stored_stride(max_steps, cap);
    assert_eq!(stride, 51);
    let response = app
        .post_json(
            "/v1/episodes",
            &json!({"scenario": far_goal(), "max_steps": max_steps, "seed": 4}),
        )
        .await;
    assert_eq!(response.status(), 202);
    let queued: Value = response.json().await.unwrap();
    assert_eq!(queued["stored_every"], stride, "said at admission");
    let id = queued["id"].as_str().unwrap();
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    assert_eq!(episode["stored_every"], stride);

    let (all, full) = every_line(&far_goal(), 4, max_steps);
    assert_eq!(
        all.len() as u64,
        max_steps + 1,
        "the run lasts all its steps"
    );
    // Outcome and metrics are those of the whole run.
    assert_eq!(episode["outcome"], full["outcome"]);
    assert_eq!(episode["metrics"], full["metrics"]);
    assert_eq!(episode["metrics"]["steps"], max_steps);

    let stored = ndjson_lines(&app, id).await;
    let mut expected: Vec<Vec<u8>> = all.iter().step_by(stride as usize).cloned().collect();
    if !(all.len() - 1).is_multiple_of(stride as usize) {
        expected.push(all.last().unwrap().clone());
    }
    assert_eq!(expected.len(), 982);
    assert!(stored.len() as u64 <= cap);
    assert_eq!(episode["samples"], stored.len());
    assert_eq!(stored.len(), expected.len());
    for (n, (got, want)) in stored.iter().zip(&expected).enumerate() {
        assert!(
            got == want,
            "stored sample {n} differs from sample {} of the run",
            n * 51
        );
    }
    assert_eq!(
        stored.last(),
        all.last(),
        "the stored path ends where the robot ended"
    );

    // Reads index the stored samples: `every` and SSE ids count them.
    let every = app
        .get_json(&format!("/v1/episodes/{id}/trajectory?every=100&fields=t"))
        .await;
    let times: Vec<f64> = every["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["t"].as_f64().unwrap())
        .collect();
    assert_eq!(
        times.len(),
        11,
        "stored samples 0, 100, …, 900 and the last"
    );
    assert!((times[1] - 100.0 * 51.0 * 0.1).abs() < 1e-6, "{times:?}");
    assert!(
        (times[10] - max_steps as f64 * 0.1).abs() < 1e-6,
        "{times:?}"
    );
    app.stop().await;
}

#[tokio::test]
async fn an_uncapped_episode_stores_every_sample_byte_for_byte_as_before() {
    let app = spawn_app().await; // the default cap
    assert_eq!(
        Limits::default().max_stored_samples,
        culdesac::config::DEFAULT_MAX_STORED_SAMPLES
    );
    let id = app
        .submit_episode(json!({"scenario_id": "u", "seed": 3}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    assert_eq!(episode["max_steps"], 30_000);
    assert_eq!(episode["stored_every"], 1);
    let spec = culdesac::builtin::builtin("u").unwrap();
    let (all, _) = every_line(&serde_json::to_value(spec).unwrap(), 3, 30_000);
    let stored = ndjson_lines(&app, &id).await;
    assert_eq!(episode["samples"], all.len());
    assert!(
        stored == all,
        "the stored trajectory is every sample, unchanged"
    );

    // The longest episode the default cap stores whole, and the first it
    // does not.
    let cap = culdesac::config::DEFAULT_MAX_STORED_SAMPLES;
    for (max_steps, every) in [(cap - 1, 1), (cap, 2)] {
        let response = app
            .post_json(
                "/v1/episodes",
                &json!({"scenario_id": "u", "max_steps": max_steps}),
            )
            .await;
        assert_eq!(response.status(), 202);
        let queued: Value = response.json().await.unwrap();
        assert_eq!(queued["stored_every"], every, "max_steps {max_steps}");
    }
    app.stop().await;
}

#[tokio::test]
async fn a_retention_pass_deletes_an_old_completed_episode_and_evicts_it_from_the_cache() {
    let app = spawn_app().await;
    let old = app
        .submit_episode(json!({"scenario_id": "u", "max_steps": 300}))
        .await;
    let path = format!("/v1/episodes/{old}");
    assert_eq!(app.wait_finished(&path).await["status"], "completed");
    // Read it twice (the second answer comes from the read cache), and its
    // picture (cached too).
    let first = app.get(&path).await;
    let etag = first.headers()["etag"].to_str().unwrap().to_owned();
    let again = app.get(&path).await;
    assert_eq!(again.headers()["etag"].to_str().unwrap(), etag);
    assert_eq!(app.get(&format!("{path}/plot.svg")).await.status(), 200);

    tokio::time::sleep(Duration::from_millis(3)).await; // the next millisecond
    let cutoff = culdesac::store::timestamp_before(Duration::ZERO);
    let recent = app
        .submit_episode(json!({"scenario_id": "u", "max_steps": 300}))
        .await;
    let deleted = app.service().retention().run_once(&cutoff).await.unwrap();
    assert_eq!(
        deleted, 1,
        "only the episode that finished before the cutoff"
    );

    for gone in [
        path.clone(),
        format!("{path}/trajectory"),
        format!("{path}/plot.svg"),
    ] {
        assert_eq!(app.get(&gone).await.status(), 404, "{gone}");
    }
    let revalidated = app
        .client
        .get(app.url(&path))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(revalidated.status(), 404);
    let listed = app.get_json("/v1/episodes").await;
    let ids: Vec<&str> = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, vec![recent.as_str()]);
    let path = format!("/v1/episodes/{recent}");
    assert_eq!(app.wait_finished(&path).await["status"], "completed");
    app.stop().await;
}

/// Polls `path` until it answers 404 (bounded, ~60 s).
async fn wait_gone(app: &TestApp, path: &str) {
    for _ in 0..3000 {
        if app.get(path).await.status() == 404 {
            return;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{path} was never deleted");
}

#[tokio::test]
async fn the_retention_loop_deletes_finished_jobs_but_not_scenarios_or_controllers() {
    // A retention far below a day: passes every second (the shortest period).
    let app = spawn_app_with(Limits {
        retention: Some(Duration::from_millis(1)),
        ..test_limits()
    })
    .await;
    let scenario = app
        .post_json("/v1/scenarios", &far_goal())
        .await
        .json::<Value>()
        .await
        .unwrap();
    let scenario_id = scenario["id"].as_str().unwrap();
    let tuning = app.post_json("/v1/tuning-jobs", &small_tuning(1)).await;
    assert_eq!(tuning.status(), 202);
    let tuning_id = tuning.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let episode = app
        .submit_episode(json!({"scenario_id": scenario_id, "max_steps": 200}))
        .await;
    wait_gone(&app, &format!("/v1/episodes/{episode}")).await;
    wait_gone(&app, &format!("/v1/tuning-jobs/{tuning_id}")).await;
    // The tuning job completed (it was deleted as finished) and its
    // controller stays, as does the scenario.
    let controllers = app.get_json("/v1/controllers?limit=100").await;
    let stored: Vec<&Value> = controllers["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["source"]["tuning_job"] == tuning_id.as_str())
        .collect();
    assert_eq!(stored.len(), 1, "{controllers}");
    assert_eq!(
        app.get(&format!("/v1/scenarios/{scenario_id}"))
            .await
            .status(),
        200
    );
    app.stop().await;
}

/// The stored chunks, read and written with plain SQL (as an earlier
/// version of the service wrote them).
enum Raw {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

impl Raw {
    async fn of(app: &TestApp) -> Raw {
        match app.postgres_url() {
            Some(url) => Raw::Postgres(PgPool::connect(url).await.expect("raw connection")),
            None => Raw::Sqlite(
                SqlitePool::connect_with(SqliteConnectOptions::new().filename(app.database()))
                    .await
                    .expect("raw connection"),
            ),
        }
    }

    async fn chunks(&self, id: &str) -> Vec<(i64, Vec<u8>)> {
        const SQL: &str = "SELECT seq, bytes FROM trajectory_chunks WHERE job_id = $1 ORDER BY seq";
        match self {
            Raw::Sqlite(pool) => sqlx::query_as(SQL).bind(id).fetch_all(pool).await,
            Raw::Postgres(pool) => sqlx::query_as(SQL).bind(id).fetch_all(pool).await,
        }
        .expect("chunks")
    }

    async fn set(&self, id: &str, seq: i64, bytes: &[u8]) {
        const SQL: &str = "UPDATE trajectory_chunks SET bytes = $1 WHERE job_id = $2 AND seq = $3";
        let rows = match self {
            Raw::Sqlite(pool) => sqlx::query(SQL)
                .bind(bytes)
                .bind(id)
                .bind(seq)
                .execute(pool)
                .await
                .map(|done| done.rows_affected()),
            Raw::Postgres(pool) => sqlx::query(SQL)
                .bind(bytes)
                .bind(id)
                .bind(seq)
                .execute(pool)
                .await
                .map(|done| done.rows_affected()),
        };
        assert_eq!(rows.expect("rewritten"), 1);
    }
}

/// Every kind of trajectory answer of episode `id` (its id masked), and its
/// picture.
async fn bodies(app: &TestApp, id: &str) -> Vec<(String, String)> {
    let path = format!("/v1/episodes/{id}/trajectory");
    let mut out = Vec::new();
    for (accept, query, last_event) in [
        ("application/json", "", None),
        ("application/x-ndjson", "", None),
        ("text/event-stream", "", None),
        ("application/json", "?fields=t,x,ranges,mode&every=7", None),
        ("application/x-ndjson", "?every=100", None),
        (
            "text/event-stream",
            "?fields=grades,clearance&every=3",
            Some("300"),
        ),
    ] {
        let mut request = app
            .client
            .get(app.url(&format!("{path}{query}")))
            .header("accept", accept);
        if let Some(last) = last_event {
            request = request.header("last-event-id", last);
        }
        let response = request.send().await.unwrap();
        assert_eq!(response.status(), 200, "{accept} {query}");
        let body = response.text().await.unwrap().replace(id, "ID");
        out.push((format!("{accept} {query}"), body));
    }
    let plot = app.get(&format!("/v1/episodes/{id}/plot.svg")).await;
    assert_eq!(plot.status(), 200);
    out.push(("plot".into(), plot.text().await.unwrap()));
    out
}

/// Two runs of the same episode; one's chunks are rewritten as the NDJSON
/// text every version before issue 17 stored. Every answer stays the same.
async fn chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies(app: TestApp) {
    let body = json!({"scenario_id": "u", "seed": 3, "max_steps": 3000});
    let compact = app.submit_episode(body.clone()).await;
    let old = app.submit_episode(body).await;
    for id in [&compact, &old] {
        let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
        assert_eq!(episode["status"], "completed", "{episode}");
    }
    let raw = Raw::of(&app).await;
    let stored = raw.chunks(&old).await;
    assert!(stored.len() > 2, "several chunks");
    let mut text = Vec::new();
    for (seq, bytes) in &stored {
        assert_eq!(
            codec::format_of(bytes).unwrap(),
            codec::FORMAT_COLUMNS,
            "chunk {seq} is stored compactly"
        );
        let old_text = codec::ndjson(&codec::to_samples(bytes).unwrap());
        assert!(old_text.len() > 8 * bytes.len(), "chunk {seq}");
        raw.set(&old, *seq, &old_text).await;
        text.extend_from_slice(&old_text);
    }
    assert!(
        raw.chunks(&old)
            .await
            .iter()
            .all(|(_, b)| codec::format_of(b).unwrap() == b'{'),
        "rewritten as text"
    );
    let (new_bodies, old_bodies) = (bodies(&app, &compact).await, bodies(&app, &old).await);
    for ((what, new), (_, old)) in new_bodies.iter().zip(&old_bodies) {
        assert!(new == old, "{what}: the answers differ");
        assert!(!new.is_empty());
    }
    // The NDJSON answer is the text as stored, and that text is the run's.
    assert!(old_bodies[1].1.as_bytes() == text.as_slice());
    let spec = culdesac::builtin::builtin("u").unwrap();
    let (lines, _) = every_line(&serde_json::to_value(spec).unwrap(), 3, 3000);
    assert!(lines.join(&b'\n') == text[..text.len() - 1]);
    app.stop().await;
}

#[tokio::test]
async fn sqlite_chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies() {
    chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies(spawn_app().await).await;
}

#[tokio::test]
async fn postgres_chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies() {
    let name = "postgres_chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies";
    if let Some(app) = spawn_app_on_postgres(name, test_limits()).await {
        chunks_stored_as_text_by_an_earlier_version_serve_the_same_bodies(app).await;
    }
}

/// A chunk this version cannot read: a first byte of a format from the
/// future, or a columns chunk whose frame is cut.
async fn unreadable_chunks_answer_a_problem_not_a_panic(app: TestApp) {
    // 5,001 samples: 20 chunks, the last four past the first read's 16.
    let id = app
        .submit_episode(json!({"scenario": far_goal(), "max_steps": 5000, "seed": 2}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    let raw = Raw::of(&app).await;
    let stored = raw.chunks(&id).await;
    assert_eq!(stored.len(), 20);
    let path = format!("/v1/episodes/{id}/trajectory");
    let get = |accept: &'static str, last_event: Option<&'static str>| {
        let mut request = app.client.get(app.url(&path)).header("accept", accept);
        if let Some(last) = last_event {
            request = request.header("last-event-id", last);
        }
        request.send()
    };
    let whole = get("application/x-ndjson", None).await.unwrap();
    assert_eq!(whole.status(), 200);
    let whole = whole.bytes().await.unwrap();

    // Chunk 2 unknown, then cut short: every answer that starts with it is
    // a 500 problem naming the chunk, and the server goes on serving.
    let mut cut = stored[2].1.clone();
    cut.truncate(cut.len() / 2);
    for bad in [vec![9u8, 1, 2, 3], cut] {
        raw.set(&id, 2, &bad).await;
        for (accept, last_event) in [
            ("application/json", None),
            ("application/x-ndjson", None),
            ("text/event-stream", None),
            ("text/event-stream", Some("600")),
        ] {
            let problem = assert_problem(get(accept, last_event).await.unwrap(), 500).await;
            assert_eq!(
                problem["type"], "urn:culdesac:problem:unreadable-trajectory",
                "{problem}"
            );
            let detail = problem["detail"].as_str().unwrap();
            assert!(
                detail.contains("chunk 2 ") && detail.contains(&id),
                "{detail}"
            );
        }
        let plot = app.get(&format!("/v1/episodes/{id}/plot.svg")).await;
        let problem = assert_problem(plot, 500).await;
        assert_eq!(
            problem["type"],
            "urn:culdesac:problem:unreadable-trajectory"
        );
    }
    // Past chunk 2 the stream still starts at 200, from its own chunk.
    let mut events = SseReader::new(get("text/event-stream", Some("767")).await.unwrap());
    assert_eq!(events.next().await.unwrap().id.as_deref(), Some("768"));
    raw.set(&id, 2, &stored[2].1).await;

    // A chunk beyond the first read's 16: the head is sent already, so the
    // body ends early — short of the samples, and not valid JSON.
    raw.set(&id, 18, &[9, 1, 2, 3]).await;
    let ndjson = get("application/x-ndjson", None).await.unwrap();
    assert_eq!(ndjson.status(), 200);
    let body = ndjson.bytes().await.unwrap();
    let lines = body.iter().filter(|b| **b == b'\n').count();
    assert_eq!(lines, 18 * 256, "the samples of chunks 0 to 17");
    assert!(whole.starts_with(&body));
    let json = get("application/json", None).await.unwrap();
    assert_eq!(json.status(), 200);
    let text = json.bytes().await.unwrap();
    assert!(serde_json::from_slice::<Value>(&text).is_err());
    raw.set(&id, 18, &stored[18].1).await;
    let again = get("application/x-ndjson", None).await.unwrap();
    assert!(
        again.bytes().await.unwrap() == whole,
        "served again once repaired"
    );
    app.stop().await;
}

#[tokio::test]
async fn sqlite_unreadable_chunks_answer_a_problem_not_a_panic() {
    unreadable_chunks_answer_a_problem_not_a_panic(spawn_app().await).await;
}

#[tokio::test]
async fn postgres_unreadable_chunks_answer_a_problem_not_a_panic() {
    let name = "postgres_unreadable_chunks_answer_a_problem_not_a_panic";
    if let Some(app) = spawn_app_on_postgres(name, test_limits()).await {
        unreadable_chunks_answer_a_problem_not_a_panic(app).await;
    }
}
