//! Fan-out across real processes: one `culdesac serve --workers 0` (the
//! API) and two `culdesac worker` processes on one PostgreSQL database (and
//! on one SQLite file) evaluate one tuning job's generations and one
//! comparison's cells together, as work chunks. Each result equals, byte
//! for byte in the JSON, what a single in-process service on SQLite
//! answers — and the tuned result equals the GA run directly (`Ga::run`,
//! no chunks) — whatever process evaluated what; both workers are shown to
//! have evaluated chunks (their `/metrics`), exactly once each. Then a
//! worker is SIGKILLed while it coordinates the job and holds a chunk: its
//! chunk is reclaimed after its lease, another worker takes the job over,
//! reuses the chunks already done and ends with the same result.

use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::helpers::*;
use crate::pg::PgDatabase;
use crate::processes::{Proc, sse, start};

/// The worlds a genome is scored on: eight of the paper's, with eight noise
/// seeds each, so that one evaluation (64 episodes) takes long enough (some
/// 100 ms on one thread) for a worker woken only by its 500 ms poll (SQLite)
/// to join a generation, and for a worker to be killed mid-chunk.
const WORLDS: [&str; 8] = [
    "u",
    "corner",
    "snail",
    "loop",
    "recursive-u",
    "dead-end",
    "convex-concave",
    "long-wall",
];

/// Eight genomes (6 children a generation with the default elitism of 2),
/// three generations: 8 + 6 + 6 = 20 evaluations.
fn tuning_request() -> Value {
    json!({
        "scenario_ids": WORLDS,
        "population": 8,
        "generations": 3,
        "seed": 11,
        "max_steps": 15000,
        "episode_seeds": [1, 2, 3, 4, 5, 6, 7, 8],
    })
}
const EVALUATIONS: u64 = 20;

fn comparison_request() -> Value {
    json!({
        "scenario_ids": ["u", "open"],
        "controllers": [{"kind": "genetic_fuzzy"}, {"kind": "pure_fuzzy"}],
        "seeds": [1, 2],
    })
}
const CELLS: u64 = 4;

/// The same tuning run straight through the GA (`Ga::run`: plan, evaluate
/// and reduce in one process, no chunk, no store).
fn direct_tuning() -> Value {
    let request = tuning_request();
    let mut config = request.clone();
    config.as_object_mut().unwrap().remove("scenario_ids");
    let config: culdesac::tuning::TuningConfig = serde_json::from_value(config).unwrap();
    let scenarios = WORLDS
        .iter()
        .map(|name| culdesac::builtin::builtin(name).unwrap().build().unwrap())
        .collect();
    let tuning = culdesac::tuning::Tuning::new(scenarios, &config).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut state = tuning.initial_state();
    let outcome = tuning
        .ga
        .run(&mut state, &tuning.fitness, &pool, &|| false, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap();
    json!({
        "best_fitness": outcome.best_fitness,
        "found_in_generation": outcome.found_in_generation,
        "generations": outcome.generations,
        "evaluations": outcome.evaluations,
        "best_genome": outcome.best_genome,
    })
}

/// Polls a job until it is finished (or panics after `limit`).
async fn finished(client: &reqwest::Client, url: &str, limit: Duration) -> Value {
    let start = Instant::now();
    loop {
        let job: Value = client.get(url).send().await.unwrap().json().await.unwrap();
        if matches!(
            job["status"].as_str(),
            Some("completed" | "failed" | "cancelled")
        ) {
            return job;
        }
        assert!(start.elapsed() < limit, "{url} not finished: {job}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Everything a finished tuning job answers that does not name this one
/// run (its ids and times): status, result, progress, the generation
/// events, the stored controller's parameters.
async fn tuning_outcome(client: &reqwest::Client, base: &str, id: &str) -> Value {
    let job = finished(
        client,
        &format!("{base}/v1/tuning-jobs/{id}"),
        Duration::from_secs(300),
    )
    .await;
    assert_eq!(job["status"], "completed", "{job}");
    let controller: Value = client
        .get(format!(
            "{base}/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let events = sse(client, &format!("{base}/v1/tuning-jobs/{id}/events"), None).await;
    let generations: Vec<Value> = events
        .iter()
        .filter(|e| e.event == "generation")
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect();
    json!({
        "status": job["status"],
        "result": job["result"],
        "progress": job["progress"],
        "generations": generations,
        "params": controller["params"],
    })
}

async fn post(client: &reqwest::Client, url: &str, body: &Value) -> String {
    let posted = client.post(url).json(body).send().await.unwrap();
    assert_eq!(posted.status(), 202);
    posted.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned()
}

/// What one process (API and workers in-process, SQLite) answers: the
/// tuning outcome and the comparison's table.
async fn single_process() -> (Value, Value) {
    let app = spawn_app().await;
    let base = app.url("");
    let base = base.trim_end_matches('/');
    let tuning = post(
        &app.client,
        &format!("{base}/v1/tuning-jobs"),
        &tuning_request(),
    )
    .await;
    let tuned = tuning_outcome(&app.client, base, &tuning).await;
    let comparison = post(
        &app.client,
        &format!("{base}/v1/comparisons"),
        &comparison_request(),
    )
    .await;
    let compared = finished(
        &app.client,
        &format!("{base}/v1/comparisons/{comparison}"),
        Duration::from_secs(300),
    )
    .await;
    assert_eq!(compared["status"], "completed", "{compared}");
    app.stop().await;
    (tuned, compared["results"].clone())
}

/// One series of a Prometheus text exposition (0 when absent).
fn series(text: &str, name_and_labels: &str) -> f64 {
    text.lines()
        .find_map(|line| line.strip_prefix(name_and_labels)?.trim().parse().ok())
        .unwrap_or(0.0)
}

/// This process's work chunk counters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Chunks {
    claimed: f64,
    completed: f64,
    reclaimed: f64,
    released: f64,
}

async fn chunks(client: &reqwest::Client, metrics_url: &str) -> Chunks {
    let text = client
        .get(metrics_url)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let get = |event: &str| {
        series(
            &text,
            &format!("culdesac_work_chunks_total{{event=\"{event}\"}}"),
        )
    };
    Chunks {
        claimed: get("claimed"),
        completed: get("completed"),
        reclaimed: get("reclaimed"),
        released: get("released"),
    }
}

/// `culdesac worker` on `database`, one thread and one chunk at a time, so
/// that one generation needs both workers; returns it with its `/metrics`.
async fn worker(database: &str, extra: &[&str], log: &std::path::Path) -> (Proc, String) {
    let mut args = vec![
        "worker",
        "--database",
        database,
        "--health-listen",
        "127.0.0.1:0",
        "--tuning-threads",
        "1",
        "--chunk-workers",
        "1",
    ];
    args.extend_from_slice(extra);
    let (proc, health) = start(&args, "health listening on ", log).await;
    (proc, format!("http://{health}/metrics"))
}

async fn api(database: &str, log: &std::path::Path) -> (Proc, String) {
    let (proc, addr) = start(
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
        log,
    )
    .await;
    (proc, format!("http://{addr}"))
}

async fn two_workers_evaluate_one_job_together(database: &str) {
    let logs = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let (api, base) = api(database, &logs.path().join("api.log")).await;
    let one = ["--chunk-genomes", "1", "--lease-ms", "3000"];
    let (w1, m1) = worker(database, &one, &logs.path().join("w1.log")).await;
    let (w2, m2) = worker(database, &one, &logs.path().join("w2.log")).await;

    let tuning = post(
        &client,
        &format!("{base}/v1/tuning-jobs"),
        &tuning_request(),
    )
    .await;
    let tuned = tuning_outcome(&client, &base, &tuning).await;
    let (c1, c2) = (chunks(&client, &m1).await, chunks(&client, &m2).await);

    let comparison = post(
        &client,
        &format!("{base}/v1/comparisons"),
        &comparison_request(),
    )
    .await;
    let compared = finished(
        &client,
        &format!("{base}/v1/comparisons/{comparison}"),
        Duration::from_secs(300),
    )
    .await;
    let (d1, d2) = (chunks(&client, &m1).await, chunks(&client, &m2).await);

    let (single_tuned, single_table) = single_process().await;
    assert_eq!(
        tuned, single_tuned,
        "fanned out over two workers = one process"
    );
    assert_eq!(
        tuned["result"],
        direct_tuning(),
        "= the GA run without chunks"
    );
    assert_eq!(compared["status"], "completed", "{compared}");
    assert_eq!(compared["results"], single_table);

    // One genome per chunk: every evaluation is one chunk, done once, and
    // each worker did some of them.
    assert!(c1.completed > 0.0 && c2.completed > 0.0, "{c1:?} {c2:?}");
    assert_eq!(c1.completed + c2.completed, EVALUATIONS as f64);
    assert_eq!(
        c1.claimed + c2.claimed,
        EVALUATIONS as f64,
        "no chunk twice"
    );
    assert_eq!(tuned["result"]["evaluations"], EVALUATIONS);
    assert_eq!(
        d1.completed + d2.completed - c1.completed - c2.completed,
        CELLS as f64,
        "one chunk per comparison cell"
    );
    for (proc, metrics) in [(&w1, &m1), (&w2, &m2)] {
        let text = client
            .get(metrics)
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(
            series(&text, "culdesac_tuning_evaluations_total") > 0.0,
            "worker {:?} evaluated genomes",
            proc.child.id()
        );
    }
    drop((w1, w2, api));
}

#[tokio::test]
async fn two_worker_processes_on_postgresql_evaluate_one_tuning_job_and_one_comparison_together() {
    let Some(db) = PgDatabase::create(
        "two_worker_processes_on_postgresql_evaluate_one_tuning_job_and_one_comparison_together",
    )
    .await
    else {
        return;
    };
    two_workers_evaluate_one_job_together(&db.url).await;
}

#[tokio::test]
async fn two_worker_processes_on_one_sqlite_file_evaluate_one_tuning_job_and_one_comparison_together()
 {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shared.db");
    two_workers_evaluate_one_job_together(path.to_str().unwrap()).await;
}

#[tokio::test]
async fn a_coordinator_killed_while_it_holds_a_chunk_costs_a_lease_and_changes_nothing() {
    let Some(db) = PgDatabase::create(
        "a_coordinator_killed_while_it_holds_a_chunk_costs_a_lease_and_changes_nothing",
    )
    .await
    else {
        return;
    };
    let logs = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let (api, base) = api(&db.url, &logs.path().join("api.log")).await;
    let api_metrics = format!("{base}/metrics");
    // Two genomes a chunk: generation 0 is four chunks, evaluated one at a
    // time by the only worker, which also coordinates the job.
    let flags = ["--chunk-genomes", "2", "--lease-ms", "1000"];
    let (mut doomed, doomed_metrics) =
        worker(&db.url, &flags, &logs.path().join("doomed.log")).await;
    let tuning = post(
        &client,
        &format!("{base}/v1/tuning-jobs"),
        &tuning_request(),
    )
    .await;

    // Wait until it has stored one or more of generation 0's chunks and
    // holds the next one, then SIGKILL it.
    let start = Instant::now();
    loop {
        let c = chunks(&client, &doomed_metrics).await;
        if (1.0..4.0).contains(&c.completed) && c.claimed > c.completed + c.released {
            break;
        }
        assert!(
            c.completed < 4.0,
            "generation 0 ended before the kill: {c:?}"
        );
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no chunk claimed: {c:?}"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    doomed.child.start_kill().unwrap();
    let status = doomed.child.wait().await.unwrap();
    assert!(!status.success(), "killed: {status:?}");
    let running: Value = client
        .get(format!("{base}/v1/tuning-jobs/{tuning}"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(running["status"], "running", "held by the dead worker");

    let survivor_log = logs.path().join("survivor.log");
    let (survivor, survivor_metrics) = worker(&db.url, &flags, &survivor_log).await;
    let tuned = tuning_outcome(&client, &base, &tuning).await;
    let (single_tuned, _) = single_process().await;
    assert_eq!(tuned, single_tuned, "a killed coordinator changes nothing");
    assert_eq!(tuned["result"], direct_tuning());

    // The dead worker's chunk went back to pending after its lease (some
    // reaper put it back: the API process's or the survivor's) and the
    // survivor reused the chunks it had stored.
    let reclaimed = chunks(&client, &api_metrics).await.reclaimed
        + chunks(&client, &survivor_metrics).await.reclaimed;
    assert!(reclaimed >= 1.0, "the held chunk was reclaimed");
    let log = std::fs::read_to_string(&survivor_log).unwrap();
    assert!(
        log.contains("reusing chunks already evaluated"),
        "the survivor reused the done chunks: {log}"
    );
    drop((survivor, api));
}
