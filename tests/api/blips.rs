//! A database blip is not fatal (issue 28): the connections of a running
//! service are cut over and over — `pg_terminate_backend` on its own
//! PostgreSQL database, which answers its next statement with `57P01
//! terminating connection due to administrator command`, exactly what a
//! `pg_ctlcluster … restart` sends — while episodes, a tuning job and a
//! comparison run. Every job still completes, none fails, the results are
//! bit for bit those of an undisturbed SQLite run, and the retries are
//! counted in `culdesac_db_retries_total`. (Before the retries, the first
//! cut that hit a trajectory write failed its episode with `storing the
//! trajectory failed: database error: … terminating connection due to
//! administrator command`.) The machine's server is never restarted: a
//! restart is tests/netns' chaos run, on a cluster of its own.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde_json::{Value, json};
use sqlx::Connection;

use crate::helpers::*;

/// The jobs of the run: (collection, request).
fn requests() -> Vec<(&'static str, Value)> {
    let mut jobs: Vec<(&'static str, Value)> = [
        ("snail", 1),
        ("snail", 2),
        ("u", 3),
        ("corner", 4),
        ("recursive-u", 5),
        ("snail", 6),
    ]
    .into_iter()
    .map(|(scenario, seed)| ("episodes", json!({"scenario_id": scenario, "seed": seed})))
    .collect();
    jobs.push(("tuning-jobs", small_tuning(7)));
    jobs.push((
        "comparisons",
        json!({"scenario_ids": ["u", "corner"], "controllers": [{"kind": "genetic_fuzzy"},
               {"kind": "bug2"}], "seeds": [1, 2], "max_steps": 4000}),
    ));
    jobs
}

/// GET `path`, through the 503s of a database that is away: its 200 body.
async fn body_through(app: &TestApp, path: &str) -> reqwest::Response {
    for _ in 0..600 {
        let response = app.get(path).await;
        match response.status().as_u16() {
            200 => return response,
            503 => tokio::time::sleep(Duration::from_millis(50)).await,
            other => panic!("GET {path}: {other} {}", response.text().await.unwrap()),
        }
    }
    panic!("GET {path} stayed unavailable");
}

/// GET `path` as JSON, through 503s.
pub(crate) async fn get_through(app: &TestApp, path: &str) -> Value {
    body_through(app, path)
        .await
        .json()
        .await
        .expect("JSON body")
}

/// GET `path` as text (NDJSON, metrics), through 503s.
pub(crate) async fn text_through(app: &TestApp, path: &str) -> String {
    body_through(app, path).await.text().await.expect("body")
}

/// The job at `path` once it has finished (polled through 503s).
pub(crate) async fn finished_through(app: &TestApp, path: &str) -> Value {
    for _ in 0..2400 {
        let job = get_through(app, path).await;
        if matches!(
            job["status"].as_str(),
            Some("completed" | "failed" | "cancelled")
        ) {
            return job;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("{path} never finished");
}

/// Submits every request (through 503s) and returns the jobs' paths.
pub(crate) async fn submit_all(app: &TestApp) -> Vec<String> {
    let mut paths = Vec::new();
    for (collection, body) in requests() {
        let id = loop {
            let response = app.post_json(&format!("/v1/{collection}"), &body).await;
            match response.status().as_u16() {
                202 => break response.json::<Value>().await.unwrap()["id"].clone(),
                503 => tokio::time::sleep(Duration::from_millis(50)).await,
                other => panic!(
                    "POST {collection}: {other} {}",
                    response.text().await.unwrap()
                ),
            }
        };
        paths.push(format!("/v1/{collection}/{}", id.as_str().unwrap()));
    }
    paths
}

/// What a finished job's result is, for comparing two runs: its status,
/// outcome, metrics and result, and for an episode its whole trajectory.
pub(crate) async fn outcome(app: &TestApp, path: &str) -> Value {
    let job = finished_through(app, path).await;
    let mut kept = json!({
        "status": job["status"], "error": job["error"], "outcome": job["outcome"],
        "metrics": job["metrics"], "result": job["result"], "samples": job["samples"],
    });
    if path.starts_with("/v1/episodes/") {
        let trajectory = get_through(app, &format!("{path}/trajectory")).await;
        kept["samples_stored"] = trajectory["samples"].clone();
    }
    kept
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_outlive_their_connections_being_terminated_again_and_again() {
    let limits = culdesac::config::Limits {
        lease: Duration::from_secs(3),
        ..test_limits()
    };
    let Some(app) = spawn_app_on_postgres("blips", limits.clone()).await else {
        return;
    };
    let url = app.postgres_url().unwrap().to_owned();
    let database = url.rsplit('/').next().unwrap().to_owned();

    let paths = submit_all(&app).await;
    // Cut every connection of the service every 40 ms until the jobs end.
    let done = Arc::new(AtomicBool::new(false));
    let cutter = {
        let (done, admin) = (Arc::clone(&done), crate::pg::admin_url());
        tokio::spawn(async move {
            let mut conn = sqlx::postgres::PgConnection::connect(&admin).await.unwrap();
            let mut cuts = 0u64;
            while !done.load(Ordering::Acquire) {
                let cut: Vec<bool> = sqlx::query_scalar(
                    "SELECT pg_terminate_backend(pid) FROM pg_stat_activity
                     WHERE datname = $1 AND pid <> pg_backend_pid()",
                )
                .bind(&database)
                .fetch_all(&mut conn)
                .await
                .unwrap();
                cuts += cut.into_iter().filter(|c| *c).count() as u64;
                tokio::time::sleep(Duration::from_millis(40)).await;
            }
            cuts
        })
    };
    for path in &paths {
        finished_through(&app, path).await;
    }
    done.store(true, Ordering::Release);
    let cuts = cutter.await.unwrap();
    // Read once the cuts have stopped: a streamed body (the trajectory)
    // whose connection is cut mid-way ends early, as documented.
    let mut cut_run = Vec::new();
    for path in &paths {
        cut_run.push(outcome(&app, path).await);
    }
    assert!(cuts >= 20, "only {cuts} connections were cut");
    for (path, got) in paths.iter().zip(&cut_run) {
        assert_eq!(got["status"], "completed", "{path}: {}", got["error"]);
    }
    let metrics = text_through(&app, "/metrics").await;
    let retried: u64 = metrics
        .lines()
        .filter(|l| l.starts_with("culdesac_db_retries_total{"))
        .map(|l| l.rsplit(' ').next().unwrap().parse::<u64>().unwrap())
        .sum();
    assert!(retried > 0, "no retry counted:\n{metrics}");
    app.stop().await;

    // The same requests on SQLite, undisturbed.
    let quiet = spawn_app_with(limits).await;
    let quiet_paths = submit_all(&quiet).await;
    for ((path, got), quiet_path) in paths.iter().zip(&cut_run).zip(&quiet_paths) {
        let expected = outcome(&quiet, quiet_path).await;
        for (field, value) in expected.as_object().unwrap() {
            assert!(
                got[field] == *value,
                "{path}: {field} differs from the undisturbed run's"
            );
        }
    }
    quiet.stop().await;
}
