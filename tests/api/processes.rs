//! Roles across real processes on one database: `culdesac serve --workers 0`
//! (the API, running no job) and `culdesac worker` (the jobs, no API), on a
//! PostgreSQL database and on one SQLite file. An SSE client on the API
//! process follows an episode and a tuning job that the worker process runs,
//! so everything it sees travelled through the database (and, on
//! PostgreSQL, a `NOTIFY` woke it); the samples and the tuned result equal a
//! single-process run's, `Last-Event-ID` resumes across the processes, the
//! worker's health check answers, and SIGTERM drains it.

use std::process::Stdio;

use serde_json::{Value, json};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

use crate::helpers::*;
use crate::pg::PgDatabase;

/// A child process of the built binary, killed if the test ends early.
pub(crate) struct Proc {
    pub(crate) child: Child,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.start_kill();
    }
}

/// Starts `culdesac <args>` and returns it with the address printed on the
/// stdout line that starts with `prefix`.
pub(crate) async fn start(args: &[&str], prefix: &str, log: &std::path::Path) -> (Proc, String) {
    let log = std::fs::File::create(log).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(log)
        .kill_on_drop(true)
        .spawn()
        .expect("start culdesac");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let addr = loop {
        let line = lines
            .next_line()
            .await
            .unwrap()
            .unwrap_or_else(|| panic!("culdesac {args:?} exited before printing {prefix:?}"));
        if let Some(addr) = line.strip_prefix(prefix) {
            break addr.to_owned();
        }
    };
    // Keep draining stdout so the child never blocks on a full pipe.
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    (Proc { child }, addr)
}

pub(crate) async fn sse(
    client: &reqwest::Client,
    url: &str,
    last_event_id: Option<&str>,
) -> Vec<SseEvent> {
    let mut request = client.get(url).header("accept", "text/event-stream");
    if let Some(id) = last_event_id {
        request = request.header("last-event-id", id);
    }
    SseReader::new(request.send().await.unwrap())
        .collect()
        .await
}

fn data(events: &[SseEvent]) -> Vec<Value> {
    events
        .iter()
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect()
}

const EPISODE: fn() -> Value = || json!({"scenario_id": "snail", "seed": 3, "max_steps": 4000});

/// What one process (API and workers together, in-process) answers.
async fn single_process_run() -> (Value, Value, Value) {
    let app = spawn_app().await;
    let id = app.submit_episode(EPISODE()).await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    let trajectory = app.get_json(&format!("/v1/episodes/{id}/trajectory")).await;
    let tuning = app.post_json("/v1/tuning-jobs", &small_tuning(7)).await;
    assert_eq!(tuning.status(), 202);
    let tuning: Value = tuning.json().await.unwrap();
    let tuning_id = tuning["id"].as_str().unwrap();
    let tuned = app
        .wait_finished(&format!("/v1/tuning-jobs/{tuning_id}"))
        .await;
    let replay = sse(
        &app.client,
        &app.url(&format!("/v1/tuning-jobs/{tuning_id}/events")),
        None,
    )
    .await;
    let generations: Vec<Value> = replay
        .iter()
        .filter(|e| e.event == "generation")
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect();
    app.stop().await;
    (
        episode,
        trajectory,
        json!({"job": tuned, "generations": generations}),
    )
}

async fn api_and_worker_processes_share_one_database(database: &str) {
    let logs = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let (api, addr) = start(
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--workers",
            "0",
            "--database",
            database,
        ],
        "listening on ",
        &logs.path().join("api.log"),
    )
    .await;
    let base = format!("http://{addr}");

    // Queued on the API process, which runs no job.
    let posted = client
        .post(format!("{base}/v1/episodes"))
        .json(&EPISODE())
        .send()
        .await
        .unwrap();
    assert_eq!(posted.status(), 202);
    let id = posted.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let tuning = client
        .post(format!("{base}/v1/tuning-jobs"))
        .json(&small_tuning(7))
        .send()
        .await
        .unwrap();
    assert_eq!(tuning.status(), 202);
    let tuning_id = tuning.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let queued: Value = client
        .get(format!("{base}/v1/episodes/{id}"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(queued["status"], "queued", "no worker exists yet");

    // Streams opened before any worker exists, on the API process.
    let trajectory_url = format!("{base}/v1/episodes/{id}/trajectory");
    let events_url = format!("{base}/v1/tuning-jobs/{tuning_id}/events");
    let live = tokio::spawn({
        let (client, url) = (client.clone(), trajectory_url.clone());
        async move { sse(&client, &url, None).await }
    });
    let live_tuning = tokio::spawn({
        let (client, url) = (client.clone(), events_url.clone());
        async move { sse(&client, &url, None).await }
    });

    let (mut worker, health) = start(
        &[
            "worker",
            "--database",
            database,
            "--health-listen",
            "127.0.0.1:0",
            "--tuning-threads",
            "2",
        ],
        "health listening on ",
        &logs.path().join("worker.log"),
    )
    .await;
    let healthz = client
        .get(format!("http://{health}/healthz"))
        .send()
        .await
        .unwrap();
    assert_eq!(healthz.status(), 200);
    let healthz: Value = healthz.json().await.unwrap();
    assert_eq!(healthz["workers"], true);
    assert_eq!(healthz["database"], true);

    let live = live.await.unwrap();
    let live_tuning = live_tuning.await.unwrap();
    let (single_episode, single_trajectory, single_tuned) = single_process_run().await;

    // The episode: every sample, in order, then its end, as one process has it.
    let (end, samples) = live.split_last().unwrap();
    assert_eq!(end.event, "end", "{:?}", end);
    assert_eq!(
        Value::from(data(samples)),
        single_trajectory["samples"],
        "samples streamed across processes equal a single-process run's"
    );
    let end: Value = serde_json::from_str(&end.data).unwrap();
    assert_eq!(end["outcome"], single_episode["outcome"]);
    assert_eq!(end["metrics"], single_episode["metrics"]);
    let ids: Vec<_> = samples.iter().map(|e| e.id.clone().unwrap()).collect();
    assert_eq!(ids.first().map(String::as_str), Some("0"));

    // Last-Event-ID resumes after that sample, on the API process.
    let resumed = sse(&client, &trajectory_url, Some("99")).await;
    let (_, rest) = resumed.split_last().unwrap();
    assert_eq!(rest.first().and_then(|e| e.id.as_deref()), Some("100"));
    assert_eq!(data(rest), data(&samples[100..]));

    // The tuning job: one event per generation and the same result.
    let generations: Vec<_> = live_tuning
        .iter()
        .filter(|e| e.event == "generation")
        .collect();
    assert_eq!(generations.len(), 3, "{live_tuning:?}");
    let tuned: Value = client
        .get(format!("{base}/v1/tuning-jobs/{tuning_id}"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(tuned["status"], "completed");
    assert_eq!(tuned["progress"], single_tuned["job"]["progress"]);
    assert_eq!(
        Value::from(
            generations
                .iter()
                .map(|e| serde_json::from_str::<Value>(&e.data).unwrap())
                .collect::<Vec<_>>()
        ),
        single_tuned["generations"],
        "generations streamed across processes equal a single-process run's"
    );
    let resumed = sse(&client, &events_url, Some("2")).await;
    let resumed: Vec<_> = resumed.iter().filter(|e| e.event == "generation").collect();
    assert_eq!(resumed.len(), 1);
    assert_eq!(resumed[0].id.as_deref(), Some("3"));

    // SIGTERM drains the worker: it exits cleanly.
    let pid = worker.child.id().unwrap().to_string();
    let killed = Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .await
        .unwrap();
    assert!(killed.success());
    let status = worker.child.wait().await.unwrap();
    assert!(status.success(), "worker exit status {status:?}");
    drop(api);
}

#[tokio::test]
async fn an_api_process_streams_what_a_worker_process_runs_on_postgresql() {
    let Some(db) =
        PgDatabase::create("an_api_process_streams_what_a_worker_process_runs_on_postgresql").await
    else {
        return;
    };
    api_and_worker_processes_share_one_database(&db.url).await;
}

#[tokio::test]
async fn an_api_process_streams_what_a_worker_process_runs_on_one_sqlite_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shared.db");
    api_and_worker_processes_share_one_database(path.to_str().unwrap()).await;
}
