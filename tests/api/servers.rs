//! A service over a database file the test chooses, so that several
//! servers can follow one another on the same file (in-process, unlike the
//! binary restarts of `restart.rs`).

use std::path::Path;

use culdesac::app::Service;
use culdesac::config::{Limits, ServiceConfig};
use serde_json::Value;

use crate::helpers::SseReader;

/// A service on a free port over the database file `database`.
pub struct Server {
    pub base: String,
    pub client: reqwest::Client,
    service: Service,
}

impl Server {
    pub async fn start(database: &Path, limits: Limits) -> Server {
        let service = Service::start(ServiceConfig {
            listen: "127.0.0.1:0".parse().unwrap(),
            database: database.to_owned().into(),
            limits,
            metrics_listen: None,
            http: Default::default(),
        })
        .await
        .expect("service starts");
        Server {
            base: format!("http://{}", service.addr()),
            client: reqwest::Client::new(),
            service,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub async fn get_json(&self, path: &str) -> Value {
        let r = self.client.get(self.url(path)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        r.json().await.unwrap()
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> Value {
        let r = self
            .client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202, "{path}");
        r.json().await.unwrap()
    }

    /// Opens an event stream, optionally resuming after `last_event_id`.
    pub async fn events(&self, path: &str, last_event_id: Option<&str>) -> SseReader {
        let mut request = self
            .client
            .get(self.url(path))
            .header("accept", "text/event-stream");
        if let Some(id) = last_event_id {
            request = request.header("last-event-id", id);
        }
        SseReader::new(request.send().await.unwrap())
    }

    /// Polls `path` until `done`, at most ~60 s.
    pub async fn wait_for(&self, path: &str, done: impl Fn(&Value) -> bool) -> Value {
        for _ in 0..3000 {
            let body = self.get_json(path).await;
            if done(&body) {
                return body;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("{path} never reached the expected state");
    }

    pub async fn stop(self) {
        self.service.stop().await.expect("clean stop");
    }
}
