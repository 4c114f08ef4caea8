//! The durability guarantees with a real process: SIGKILL mid-job, restart on
//! the same file, and the same answer as a run that was never interrupted.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

use crate::helpers::*;

/// The built binary serving `database` on a free port.
struct Server {
    child: Child,
    base: String,
    client: reqwest::Client,
}

impl Server {
    fn start(database: &Path, log: &Path, extra: &[&str]) -> Server {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_culdesac"))
            .args(["serve", "--listen", "127.0.0.1:0", "--lease-ms", "600"])
            .args(["--tuning-threads", "2"])
            .arg("--database")
            .arg(database)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .expect("start culdesac serve");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr = line
            .trim()
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_owned();
        Server {
            child,
            base: format!("http://{addr}"),
            client: reqwest::Client::new(),
        }
    }

    async fn get(&self, path: &str) -> Value {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{path}");
        r.json().await.unwrap()
    }

    async fn post(&self, path: &str, body: &Value) -> Value {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202, "{path}");
        r.json().await.unwrap()
    }

    async fn wait_for(&self, path: &str, done: impl Fn(&Value) -> bool) -> Value {
        for _ in 0..6000 {
            let body = self.get(path).await;
            if done(&body) {
                return body;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        panic!("{path} never reached the expected state");
    }

    fn kill(mut self) {
        self.child.kill().unwrap(); // SIGKILL
        self.child.wait().unwrap();
    }

    fn terminate(mut self) -> std::process::ExitStatus {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
        assert!(sent.success());
        self.child.wait().unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A tuning job of ~8 generations of a fraction of a second each.
fn long_enough_tuning() -> Value {
    json!({
        "scenario_ids": ["snail", "recursive-u", "loop", "dead-end"],
        "population": 8,
        "generations": 8,
        "seed": 11,
        "max_steps": 30000,
        "episode_seeds": [1, 2, 3],
    })
}

fn running_mid_job(job: &Value) -> bool {
    let g = job["progress"]["generation"].as_u64().unwrap_or(0);
    job["status"] == "running" && (1..8).contains(&g)
}

fn finished(job: &Value) -> bool {
    matches!(
        job["status"].as_str(),
        Some("completed" | "failed" | "cancelled")
    )
}

/// The same job on a fresh database, never interrupted.
async fn uninterrupted(request: &Value) -> (Value, Value, Vec<SseEvent>) {
    let app = spawn_app().await;
    let job: Value = app
        .post_json("/v1/tuning-jobs", request)
        .await
        .json()
        .await
        .unwrap();
    let path = format!("/v1/tuning-jobs/{}", job["id"].as_str().unwrap());
    let job = app.wait_finished(&path).await;
    assert_eq!(job["status"], "completed");
    let controller = app
        .get_json(&format!(
            "/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .await;
    let events = SseReader::new(app.get(&format!("{path}/events")).await)
        .collect()
        .await;
    app.stop().await;
    (job, controller, events)
}

async fn generation_events(server: &Server, id: &str) -> Vec<SseEvent> {
    let r = server
        .client
        .get(format!("{}/v1/tuning-jobs/{id}/events", server.base))
        .send()
        .await
        .unwrap();
    SseReader::new(r).collect().await
}

#[tokio::test]
async fn a_tuning_job_killed_with_sigkill_resumes_and_ends_with_the_uninterrupted_result() {
    killed_and_resumed(long_enough_tuning()).await;
}

/// The same for CMA-ES: its checkpoint (mean, σ, C, paths, RNG position)
/// resumes to the uninterrupted run's controller, events and σ.
#[tokio::test]
async fn a_cmaes_tuning_job_killed_with_sigkill_resumes_and_ends_with_the_uninterrupted_result() {
    let mut request = long_enough_tuning();
    request["algorithm"] = json!("cmaes");
    killed_and_resumed(request).await;
}

async fn killed_and_resumed(request: Value) {
    let dir = tempfile::tempdir().unwrap();
    let (db, log) = (
        dir.path().join("culdesac.db"),
        dir.path().join("server.log"),
    );

    // First life: no episode workers, so submitted episodes stay queued.
    let server = Server::start(&db, &log, &["--episode-workers", "0"]);
    let queued = server
        .post(
            "/v1/episodes",
            &json!({"scenario_id": "u", "max_steps": 3000}),
        )
        .await;
    let job = server.post("/v1/tuning-jobs", &request).await;
    let id = job["id"].as_str().unwrap().to_owned();
    let path = format!("/v1/tuning-jobs/{id}");
    // Killed mid-job: running, with a generation stored and more to go.
    server.wait_for(&path, running_mid_job).await;
    server.kill();

    // Second life on the same file.
    let server = Server::start(&db, &log, &[]);
    let job = server.wait_for(&path, finished).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert!(
        job["attempts"].as_u64().unwrap() >= 2,
        "the kill interrupted the job: {job}"
    );
    let controller = server
        .get(&format!(
            "/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .await;
    let events = generation_events(&server, &id).await;
    let episode = server
        .wait_for(
            &format!("/v1/episodes/{}", queued["id"].as_str().unwrap()),
            finished,
        )
        .await;
    assert_eq!(
        episode["status"], "completed",
        "the queued episode ran after the restart"
    );

    let (reference_job, reference_controller, reference_events) = uninterrupted(&request).await;
    assert_eq!(controller["params"], reference_controller["params"]);
    assert_eq!(job["result"], reference_job["result"]);
    assert_eq!(job["progress"], reference_job["progress"]);
    let data = |events: &[SseEvent]| events.iter().map(|e| e.data.clone()).collect::<Vec<_>>();
    let (events, reference_events) = (data(&events), data(&reference_events));
    // Generation events identical, none duplicated; the final event names
    // each run's own controller.
    assert_eq!(events.len(), reference_events.len());
    assert_eq!(
        events[..events.len() - 1],
        reference_events[..reference_events.len() - 1]
    );
    if request["algorithm"] == "cmaes" {
        assert!(job["progress"]["sigma"].is_f64(), "{job}");
        assert!(events[0].contains("\"sigma\""), "{}", events[0]);
    }
}

#[tokio::test]
async fn sigterm_stops_the_server_gracefully_and_leaves_the_running_job_resumable() {
    let dir = tempfile::tempdir().unwrap();
    let (db, log) = (
        dir.path().join("culdesac.db"),
        dir.path().join("server.log"),
    );
    let request = long_enough_tuning();
    let server = Server::start(&db, &log, &[]);
    let job = server.post("/v1/tuning-jobs", &request).await;
    let id = job["id"].as_str().unwrap().to_owned();
    let path = format!("/v1/tuning-jobs/{id}");
    server.wait_for(&path, running_mid_job).await;
    // An open stream must not keep the server from stopping.
    let stream = server
        .client
        .get(format!("{}{path}/events", server.base))
        .send()
        .await
        .unwrap();
    let status = server.terminate();
    assert!(status.success(), "graceful exit: {status:?}");
    let mut events = SseReader::new(stream);
    while events.next().await.is_some() {}

    let server = Server::start(&db, &log, &[]);
    let job = server.get(&path).await;
    assert_ne!(job["status"], "failed");
    let job = server.wait_for(&path, finished).await;
    assert_eq!(job["status"], "completed", "{job}");
    let controller = server
        .get(&format!(
            "/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .await;
    let (_, reference_controller, _) = uninterrupted(&request).await;
    assert_eq!(controller["params"], reference_controller["params"]);
}

/// A process that starts takes no lease for its first lease: it may be
/// starting right after a database outage, while a live worker elsewhere has
/// not renewed yet. An immediate start-up reap once took the chaos run's
/// tuning job's last attempt that way. Once a lease has passed, the new
/// process does reap a lease that nobody renews.
#[tokio::test]
async fn a_process_that_starts_reaps_no_lease_until_a_lease_has_passed() {
    use culdesac::app::WorkerProcess;
    use culdesac::config::Limits;
    use culdesac::store::{Database, EnqueueOptions, JobKind, JobStatus, LeaseStatus, Store};

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("culdesac.db");
    let store = Store::open(&path).await.unwrap();
    let id = store
        .enqueue(
            JobKind::Episode,
            &json!({ "n": 1 }),
            &EnqueueOptions::default(),
        )
        .await
        .unwrap()
        .job
        .id;
    // A live worker elsewhere, whose lease has run out by the stored clock
    // (as every lease does across an outage longer than the lease).
    let short = std::time::Duration::from_millis(100);
    let live = store
        .claim(&[JobKind::Episode], "elsewhere-0", short)
        .await
        .unwrap()
        .expect("the job is claimed");
    tokio::time::sleep(short * 3).await;

    let lease = std::time::Duration::from_millis(1500);
    let limits = Limits {
        episode_workers: 0,
        tuning_workers: 0,
        comparison_workers: 0,
        chunk_workers: 0,
        lease,
        ..Limits::default()
    };
    let process = WorkerProcess::start(&Database::Sqlite(path.clone()), &limits, None)
        .await
        .unwrap();
    tokio::time::sleep(lease / 3).await;
    // The live worker's heartbeat, landing a third of a lease after the new
    // process started, finds its lease still its own ...
    assert!(matches!(
        store
            .heartbeat(&id, &live.lease_token, short, None)
            .await
            .unwrap(),
        LeaseStatus::Held { .. }
    ));
    // ... and a lease that nobody renews is taken once the new process has
    // been up (and the database prompt) for a lease.
    let mut status = JobStatus::Running;
    for _ in 0..100 {
        status = store.get_job(&id).await.unwrap().unwrap().status;
        if status == JobStatus::Queued {
            break;
        }
        tokio::time::sleep(short).await;
    }
    assert_eq!(
        status,
        JobStatus::Queued,
        "the new process never reaped the dead lease"
    );
    assert!(matches!(
        store
            .heartbeat(&id, &live.lease_token, short, None)
            .await
            .unwrap(),
        LeaseStatus::Lost
    ));
    process.shutdown_token().cancel();
    process.wait().await.unwrap();
}
