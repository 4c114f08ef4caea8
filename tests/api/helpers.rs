//! `spawn_app()` and friends: a running service per test, request helpers,
//! bounded polling, and a small SSE reader.

use std::time::Duration;

use culdesac::app::Service;
use culdesac::config::{HttpConfig, Limits, ServiceConfig};
use futures::StreamExt;
use serde_json::{Value, json};
use tempfile::TempDir;

/// A running service on a free port, with its own database file (or its
/// own PostgreSQL database, dropped with it).
pub struct TestApp {
    pub base: String,
    pub client: reqwest::Client,
    service: Option<Service>,
    _dir: TempDir,
    _pg: Option<crate::pg::PgDatabase>,
}

/// Limits for tests: small pools, a short lease.
pub fn test_limits() -> Limits {
    Limits {
        episode_workers: 2,
        tuning_workers: 1,
        tuning_threads: 2,
        lease: Duration::from_millis(600),
        ..Limits::default()
    }
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(test_limits()).await
}

pub async fn spawn_app_with(limits: Limits) -> TestApp {
    spawn_app_with_http(limits, HttpConfig::default()).await
}

pub async fn spawn_app_with_http(limits: Limits, http: HttpConfig) -> TestApp {
    let dir = tempfile::tempdir().expect("temporary directory");
    let config = ServiceConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        database: dir.path().join("culdesac.db").into(),
        limits,
        metrics_listen: None,
        http,
    };
    let service = Service::start(config).await.expect("service starts");
    TestApp {
        base: format!("http://{}", service.addr()),
        client: reqwest::Client::new(),
        service: Some(service),
        _dir: dir,
        _pg: None,
    }
}

/// A service that runs no job itself (no workers of any kind), on its own
/// SQLite file: what is submitted stays queued until [`TestApp::start_workers`].
/// A stream opened before then can only be followed live: no sample, no
/// generation exists yet to be replayed.
pub async fn spawn_app_without_workers() -> TestApp {
    spawn_app_with(Limits {
        episode_workers: 0,
        tuning_workers: 0,
        comparison_workers: 0,
        chunk_workers: 0,
        ..test_limits()
    })
    .await
}

/// A running service on the SQLite file at `database` (which the caller
/// owns: a small filesystem, a file from an earlier run).
pub async fn spawn_app_on_file(database: &std::path::Path, limits: Limits) -> TestApp {
    let config = ServiceConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        database: database.to_owned().into(),
        limits,
        metrics_listen: None,
        http: HttpConfig::default(),
    };
    let service = Service::start(config).await.expect("service starts");
    TestApp {
        base: format!("http://{}", service.addr()),
        client: reqwest::Client::new(),
        service: Some(service),
        _dir: tempfile::tempdir().expect("temporary directory"),
        _pg: None,
    }
}

/// A running service on a fresh PostgreSQL database; `None` (after a loud
/// message) when PostgreSQL is absent and not required.
pub async fn spawn_app_on_postgres(test: &str, limits: Limits) -> Option<TestApp> {
    let pg = crate::pg::PgDatabase::create(test).await?;
    let dir = tempfile::tempdir().expect("temporary directory");
    let config = ServiceConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        database: culdesac::store::Database::Postgres(pg.url.clone()),
        limits,
        metrics_listen: None,
        http: HttpConfig::default(),
    };
    let service = Service::start(config).await.expect("service starts");
    Some(TestApp {
        base: format!("http://{}", service.addr()),
        client: reqwest::Client::new(),
        service: Some(service),
        _dir: dir,
        _pg: Some(pg),
    })
}

impl TestApp {
    /// The service's SQLite file.
    pub fn database(&self) -> std::path::PathBuf {
        self._dir.path().join("culdesac.db")
    }

    /// A worker process (`culdesac worker`, in this process) on the service's
    /// SQLite file, with the test limits; stop it with [`stop_workers`].
    pub async fn start_workers(&self) -> culdesac::app::WorkerProcess {
        let database = culdesac::store::Database::Sqlite(self.database());
        culdesac::app::WorkerProcess::start(&database, &test_limits(), None)
            .await
            .expect("the workers start")
    }

    /// The service's PostgreSQL database, if it runs on one.
    pub fn postgres_url(&self) -> Option<&str> {
        self._pg.as_ref().map(|pg| pg.url.as_str())
    }

    /// The running service (for what HTTP does not reach, e.g. a retention
    /// pass now).
    pub fn service(&self) -> &Service {
        self.service.as_ref().expect("the service runs")
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("GET")
    }

    pub async fn get_json(&self, path: &str) -> Value {
        let response = self.get(path).await;
        assert_eq!(response.status(), 200, "GET {path}");
        response.json().await.expect("JSON body")
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("POST")
    }

    pub async fn post_raw(
        &self,
        path: &str,
        content_type: &str,
        body: Vec<u8>,
    ) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .header("content-type", content_type)
            .body(body)
            .send()
            .await
            .expect("POST")
    }

    /// Submits an episode and returns its id (asserting 202 + Location).
    pub async fn submit_episode(&self, body: Value) -> String {
        let response = self.post_json("/v1/episodes", &body).await;
        assert_eq!(response.status(), 202, "{:?}", response.text().await);
        let location = response.headers()["location"].to_str().unwrap().to_owned();
        let episode: Value = response.json().await.unwrap();
        let id = episode["id"].as_str().unwrap().to_owned();
        assert_eq!(location, format!("/v1/episodes/{id}"));
        id
    }

    /// Polls `path` until `done(body)`, at most ~60 s.
    pub async fn wait_for(&self, path: &str, done: impl Fn(&Value) -> bool) -> Value {
        for _ in 0..3000 {
            let body = self.get_json(path).await;
            if done(&body) {
                return body;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        panic!("{path} never reached the expected state");
    }

    pub async fn wait_finished(&self, path: &str) -> Value {
        self.wait_for(path, |b| {
            matches!(
                b["status"].as_str(),
                Some("completed" | "failed" | "cancelled")
            )
        })
        .await
    }

    pub async fn stop(mut self) {
        if let Some(service) = self.service.take() {
            service.stop().await.expect("clean stop");
        }
    }
}

/// A small tuning request that finishes in well under a second.
pub fn small_tuning(seed: u64) -> Value {
    json!({
        "scenario_ids": ["u"],
        "population": 4,
        "generations": 3,
        "seed": seed,
        "max_steps": 3000,
        "episode_seeds": [1],
    })
}

/// Asserts a problem+json answer with this status; returns its body.
pub async fn assert_problem(response: reqwest::Response, status: u16) -> Value {
    assert_eq!(response.status(), status);
    let content_type = response.headers()["content-type"]
        .to_str()
        .unwrap()
        .to_owned();
    assert_eq!(content_type, "application/problem+json");
    let body: Value = response.json().await.expect("problem body");
    assert_eq!(body["status"], status);
    assert!(body["type"].is_string() && body["title"].is_string());
    assert!(body["detail"].as_str().is_some_and(|d| !d.is_empty()));
    body
}

/// One server-sent event.
#[derive(Debug, Clone, PartialEq)]
pub struct SseEvent {
    pub event: String,
    pub id: Option<String>,
    pub data: String,
}

/// Reads events off a `text/event-stream` response.
pub struct SseReader {
    stream: futures::stream::BoxStream<'static, reqwest::Result<axum::body::Bytes>>,
    buffer: String,
}

impl SseReader {
    pub fn new(response: reqwest::Response) -> Self {
        assert_eq!(response.status(), 200);
        let content_type = response.headers()["content-type"]
            .to_str()
            .unwrap()
            .to_owned();
        assert!(
            content_type.starts_with("text/event-stream"),
            "{content_type}"
        );
        SseReader {
            stream: response.bytes_stream().boxed(),
            buffer: String::new(),
        }
    }

    /// The next event (comments skipped), or `None` when the stream ends.
    pub async fn next(&mut self) -> Option<SseEvent> {
        loop {
            if let Some(end) = self.buffer.find("\n\n") {
                let block: String = self.buffer.drain(..end + 2).collect();
                let mut event = SseEvent {
                    event: "message".into(),
                    id: None,
                    data: String::new(),
                };
                let mut any = false;
                for line in block.lines() {
                    if let Some(v) = line.strip_prefix("event:") {
                        event.event = v.trim_start().to_owned();
                        any = true;
                    } else if let Some(v) = line.strip_prefix("data:") {
                        if !event.data.is_empty() {
                            event.data.push('\n');
                        }
                        event.data.push_str(v.strip_prefix(' ').unwrap_or(v));
                        any = true;
                    } else if let Some(v) = line.strip_prefix("id:") {
                        event.id = Some(v.trim_start().to_owned());
                    }
                }
                if any {
                    return Some(event);
                }
                continue;
            }
            let chunk = tokio::time::timeout(Duration::from_secs(60), self.stream.next())
                .await
                .expect("the stream stalled for a minute")?;
            self.buffer
                .push_str(&String::from_utf8_lossy(&chunk.expect("stream chunk")));
        }
    }

    /// Every remaining event.
    pub async fn collect(mut self) -> Vec<SseEvent> {
        let mut all = Vec::new();
        while let Some(e) = self.next().await {
            all.push(e);
        }
        all
    }
}

/// Asserts a problem+json answer with this status that names the request:
/// `instance` is `path` and `request_id` the answer's `x-request-id`.
/// Returns its body.
pub async fn assert_problem_of(response: reqwest::Response, status: u16, path: &str) -> Value {
    let request_id = response.headers()["x-request-id"]
        .to_str()
        .expect("a visible request id")
        .to_owned();
    let body = assert_problem(response, status).await;
    assert_eq!(body["instance"], path, "{body}");
    assert_eq!(body["request_id"], request_id.as_str(), "{body}");
    body
}

/// The first `limit` items of every page of `path` (a list), following
/// `next_cursor` to the end.
pub async fn all_pages(app: &TestApp, path: &str, limit: u32) -> Vec<Value> {
    let mut items = Vec::new();
    let mut cursor: Option<String> = None;
    for _ in 0..10_000 {
        let url = match &cursor {
            None => format!("{path}?limit={limit}"),
            Some(c) => format!("{path}?limit={limit}&cursor={c}"),
        };
        let page = app.get_json(&url).await;
        items.extend(page["items"].as_array().expect("items").iter().cloned());
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => return items,
        }
    }
    panic!("{path} never reached its last page");
}

/// Stops a worker process started by [`TestApp::start_workers`].
pub async fn stop_workers(workers: culdesac::app::WorkerProcess) {
    workers.shutdown_token().cancel();
    workers.wait().await.expect("the workers stop");
}

/// Asserts the job at `path` is still queued: nothing of it can be stored yet.
pub async fn assert_queued(app: &TestApp, path: &str) {
    assert_eq!(app.get_json(path).await["status"], "queued", "{path}");
}
