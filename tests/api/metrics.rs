//! `GET /metrics`: Prometheus text format 0.0.4, read back by a strict
//! parser written here, with exact counts.
//!
//! The registry is process-wide and the other API tests run in parallel in
//! this process, so exact assertions on counters are made against the real
//! binary, spawned per test (its process is this test's alone), scraped on
//! its `--metrics-listen` address. In-process, only what comes from the
//! test's own database (`culdesac_jobs`) is exact; the rest is monotonic.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

use crate::helpers::*;

const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// One sample line: `name{labels} value`.
#[derive(Debug, Clone)]
struct Sample {
    name: String,
    labels: BTreeMap<String, String>,
    value: f64,
}

/// One family: its HELP, TYPE and samples, in order.
#[derive(Debug)]
struct Family {
    kind: String,
    samples: Vec<Sample>,
}

/// A parsed exposition.
#[derive(Debug)]
struct Exposition {
    families: BTreeMap<String, Family>,
}

impl Exposition {
    /// Parses strictly: every family has `# HELP` then `# TYPE` before its
    /// samples and appears once; every sample line is `name{labels} value`
    /// belonging to the family declared last; no series repeats; counters end
    /// in `_total`; histograms' buckets are cumulative, in increasing `le`,
    /// end with `le="+Inf"` equal to `_count`, and have a `_sum`.
    fn parse(text: &str) -> Exposition {
        assert!(text.ends_with('\n'), "the exposition ends with a newline");
        let mut families: BTreeMap<String, Family> = BTreeMap::new();
        let mut current: Option<String> = None;
        let mut help_for: Option<String> = None;
        let mut seen = BTreeSet::new();
        for (n, line) in text.lines().enumerate() {
            let n = n + 1;
            if let Some(rest) = line.strip_prefix("# HELP ") {
                let (name, help) = rest
                    .split_once(' ')
                    .unwrap_or_else(|| panic!("line {n}: HELP without text: {line:?}"));
                assert!(valid_name(name), "line {n}: bad name {name:?}");
                assert!(!help.trim().is_empty(), "line {n}: empty HELP");
                assert!(
                    !families.contains_key(name),
                    "line {n}: family {name} declared twice"
                );
                help_for = Some(name.to_owned());
                current = None;
            } else if let Some(rest) = line.strip_prefix("# TYPE ") {
                let (name, kind) = rest
                    .split_once(' ')
                    .unwrap_or_else(|| panic!("line {n}: TYPE without a type: {line:?}"));
                assert_eq!(
                    help_for.as_deref(),
                    Some(name),
                    "line {n}: TYPE {name} not right after its HELP"
                );
                assert!(
                    ["counter", "gauge", "histogram"].contains(&kind),
                    "line {n}: type {kind:?}"
                );
                if kind == "counter" {
                    assert!(name.ends_with("_total"), "line {n}: counter {name}");
                }
                families.insert(
                    name.to_owned(),
                    Family {
                        kind: kind.to_owned(),
                        samples: Vec::new(),
                    },
                );
                help_for = None;
                current = Some(name.to_owned());
            } else {
                assert!(!line.starts_with('#'), "line {n}: unexpected comment");
                let family = current
                    .as_ref()
                    .unwrap_or_else(|| panic!("line {n}: sample before HELP and TYPE: {line:?}"));
                let sample =
                    parse_sample(line).unwrap_or_else(|e| panic!("line {n}: {e}: {line:?}"));
                let f = families.get_mut(family).unwrap();
                let allowed: Vec<String> = if f.kind == "histogram" {
                    ["_bucket", "_sum", "_count"]
                        .iter()
                        .map(|s| format!("{family}{s}"))
                        .collect()
                } else {
                    vec![family.clone()]
                };
                assert!(
                    allowed.contains(&sample.name),
                    "line {n}: sample {} in family {family}",
                    sample.name
                );
                assert!(
                    seen.insert((sample.name.clone(), sample.labels.clone())),
                    "line {n}: series repeated"
                );
                f.samples.push(sample);
            }
        }
        assert!(help_for.is_none(), "a HELP without TYPE at the end");
        for (name, f) in &families {
            if f.kind == "histogram" {
                check_histogram(name, f);
            }
        }
        Exposition { families }
    }

    /// The value of the series `name{labels}` (exact label set), if present.
    fn get(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        let want: BTreeMap<String, String> = labels
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        self.families
            .values()
            .flat_map(|f| &f.samples)
            .find(|s| s.name == name && s.labels == want)
            .map(|s| s.value)
    }

    /// Like [`Exposition::get`], 0 for a series not (yet) present.
    fn count(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        self.get(name, labels).unwrap_or(0.0)
    }

    fn family(&self, name: &str) -> &Family {
        self.families
            .get(name)
            .unwrap_or_else(|| panic!("no family {name}"))
    }
}

fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == ':')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

fn parse_sample(line: &str) -> Result<Sample, String> {
    let name_end = line.find(['{', ' ']).ok_or("no value after the name")?;
    let name = &line[..name_end];
    if !valid_name(name) {
        return Err(format!("bad metric name {name:?}"));
    }
    let mut labels = BTreeMap::new();
    let mut rest = &line[name_end..];
    if let Some(inner) = rest.strip_prefix('{') {
        let mut chars = inner.char_indices().peekable();
        let end;
        loop {
            let start = chars.peek().map(|(i, _)| *i).ok_or("unclosed {")?;
            if inner[start..].starts_with('}') {
                end = start + 1;
                break;
            }
            let eq = inner[start..].find('=').ok_or("label without =")? + start;
            let label = &inner[start..eq];
            if !valid_name(label) || label.contains(':') {
                return Err(format!("bad label name {label:?}"));
            }
            while chars.peek().is_some_and(|(i, _)| *i <= eq) {
                chars.next();
            }
            if chars.next().map(|(_, c)| c) != Some('"') {
                return Err("label value not quoted".into());
            }
            let mut value = String::new();
            loop {
                match chars.next().ok_or("unterminated label value")?.1 {
                    '"' => break,
                    '\\' => match chars.next().ok_or("dangling escape")?.1 {
                        '\\' => value.push('\\'),
                        '"' => value.push('"'),
                        'n' => value.push('\n'),
                        c => return Err(format!("bad escape \\{c}")),
                    },
                    '\n' => return Err("newline in a label value".into()),
                    c => value.push(c),
                }
            }
            if labels.insert(label.to_owned(), value).is_some() {
                return Err(format!("label {label} repeated"));
            }
            match chars.next().ok_or("unclosed {")? {
                (_, ',') => {}
                (i, '}') => {
                    end = i + 1;
                    break;
                }
                (_, c) => return Err(format!("{c:?} after a label value")),
            }
        }
        rest = &inner[end..];
    }
    let value = rest
        .strip_prefix(' ')
        .ok_or("no single space before the value")?;
    if value.contains(' ') {
        return Err("a timestamp or trailing text after the value".into());
    }
    let value = match value {
        "+Inf" => f64::INFINITY,
        "-Inf" => f64::NEG_INFINITY,
        "NaN" => f64::NAN,
        v => v.parse().map_err(|_| format!("bad value {v:?}"))?,
    };
    Ok(Sample {
        name: name.to_owned(),
        labels,
        value,
    })
}

fn check_histogram(name: &str, f: &Family) {
    let bucket = format!("{name}_bucket");
    let mut series: BTreeMap<BTreeMap<String, String>, Vec<(f64, f64)>> = BTreeMap::new();
    for s in f.samples.iter().filter(|s| s.name == bucket) {
        let mut labels = s.labels.clone();
        let le = labels
            .remove("le")
            .unwrap_or_else(|| panic!("{bucket} without le"));
        let le = if le == "+Inf" {
            f64::INFINITY
        } else {
            le.parse().unwrap_or_else(|_| panic!("{bucket}: le={le:?}"))
        };
        series.entry(labels).or_default().push((le, s.value));
    }
    for s in f.samples.iter().filter(|s| s.name != bucket) {
        let mut labels = s.labels.clone();
        labels.remove("le");
        assert!(
            series.contains_key(&labels),
            "{}{:?} without buckets",
            s.name,
            s.labels
        );
    }
    for (labels, buckets) in &series {
        for pair in buckets.windows(2) {
            assert!(pair[0].0 < pair[1].0, "{name}{labels:?}: le out of order");
            assert!(pair[0].1 <= pair[1].1, "{name}{labels:?}: not cumulative");
        }
        let last = buckets.last().unwrap();
        assert_eq!(
            last.0,
            f64::INFINITY,
            "{name}{labels:?}: last le is not +Inf"
        );
        let find = |suffix: &str| {
            f.samples
                .iter()
                .find(|s| s.name == format!("{name}{suffix}") && &s.labels == labels)
                .unwrap_or_else(|| panic!("{name}{suffix}{labels:?} missing"))
                .value
        };
        assert_eq!(last.1, find("_count"), "{name}{labels:?}: +Inf ≠ _count");
        assert!(find("_sum") >= 0.0);
    }
}

/// Every family the service promises.
const FAMILIES: &[&str] = &[
    "culdesac_http_requests_total",
    "culdesac_http_request_duration_seconds",
    "culdesac_jobs",
    "culdesac_simulated_steps_total",
    "culdesac_tuning_evaluations_total",
    "culdesac_work_chunks_total",
    "culdesac_admissions_refused_total",
    "culdesac_db_wait_seconds",
    "culdesac_build_info",
    "culdesac_uptime_seconds",
];

async fn scrape(client: &reqwest::Client, url: &str) -> Exposition {
    let r = client.get(url).send().await.expect("GET /metrics");
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], CONTENT_TYPE);
    let text = r.text().await.unwrap();
    let exposition = Exposition::parse(&text);
    for name in FAMILIES {
        exposition.family(name);
    }
    exposition
}

/// The built binary on a fresh database, with a metrics-only listener.
struct Binary {
    child: Child,
    base: String,
    metrics: String,
    client: reqwest::Client,
    _dir: tempfile::TempDir,
}

impl Binary {
    fn start(extra: &[&str]) -> Binary {
        let dir = tempfile::tempdir().unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_culdesac"))
            .args([
                "serve",
                "--listen",
                "127.0.0.1:0",
                "--metrics-listen",
                "127.0.0.1:0",
            ])
            .args(["--episode-workers", "1", "--tuning-threads", "2"])
            .arg("--database")
            .arg(dir.path().join("culdesac.db"))
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start culdesac serve");
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut read = |prefix: &str| {
            let mut line = String::new();
            out.read_line(&mut line).unwrap();
            line.trim()
                .strip_prefix(prefix)
                .unwrap_or_else(|| panic!("expected {prefix:?}, got {line:?}"))
                .to_owned()
        };
        let base = format!("http://{}", read("listening on "));
        let metrics = format!("http://{}/metrics", read("metrics listening on "));
        Binary {
            child,
            base,
            metrics,
            client: reqwest::Client::new(),
            _dir: dir,
        }
    }

    async fn scrape(&self) -> Exposition {
        scrape(&self.client, &self.metrics).await
    }

    async fn post(&self, path: &str, body: &Value) -> reqwest::Response {
        self.client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .unwrap()
    }

    async fn submit(&self, path: &str, body: &Value) -> String {
        let r = self.post(path, body).await;
        assert_eq!(r.status(), 202, "{:?}", r.text().await);
        let job: Value = r.json().await.unwrap();
        format!("{path}/{}", job["id"].as_str().unwrap())
    }

    /// Polls until the job finishes; returns the GETs it took and the job.
    async fn wait_finished(&self, path: &str) -> (u64, Value) {
        for polls in 1..=6000 {
            let r = self
                .client
                .get(format!("{}{path}", self.base))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200);
            let job: Value = r.json().await.unwrap();
            if matches!(
                job["status"].as_str(),
                Some("completed" | "failed" | "cancelled")
            ) {
                return (polls, job);
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        panic!("{path} never finished");
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn requests<'a>(route: &'a str, method: &'a str, status: &'a str) -> [(&'a str, &'a str); 3] {
    [("route", route), ("method", method), ("status", status)]
}

#[tokio::test]
async fn a_process_of_its_own_counts_exactly_what_it_was_asked_and_simulated() {
    let server = Binary::start(&[]);
    let before = server.scrape().await;
    // A fresh process: no request yet, every pre-registered series at 0.
    assert!(
        before
            .family("culdesac_http_requests_total")
            .samples
            .is_empty()
    );
    for kind in ["episode", "tuning", "comparison"] {
        assert_eq!(
            before.get("culdesac_simulated_steps_total", &[("kind", kind)]),
            Some(0.0)
        );
    }
    assert_eq!(
        before.get("culdesac_tuning_evaluations_total", &[]),
        Some(0.0)
    );
    assert_eq!(
        before.get(
            "culdesac_build_info",
            &[("version", env!("CARGO_PKG_VERSION"))]
        ),
        Some(1.0)
    );

    let run = json!({"scenario_id": "u", "controller": {"kind": "pure_fuzzy"}, "seed": 3, "max_steps": 4000});
    let episode = server.submit("/v1/episodes", &run).await;
    let (polls, episode) = server.wait_finished(&episode).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    let steps = episode["metrics"]["steps"].as_u64().unwrap();
    assert!(steps > 0);
    let unknown = server
        .client
        .get(format!("{}/no/such/path", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(unknown.status(), 404);

    let after = server.scrape().await;
    let total = "culdesac_http_requests_total";
    assert_eq!(
        after.count(total, &requests("/v1/episodes", "POST", "202")),
        1.0
    );
    assert_eq!(
        after.count(total, &requests("/v1/episodes/{id}", "GET", "200")),
        polls as f64
    );
    assert_eq!(
        after.count(total, &requests("unmatched", "GET", "404")),
        1.0
    );
    let text = format!("{:?}", after.families);
    assert!(!text.contains("/no/such/path"), "a raw path became a label");
    // Scrapes of the metrics listener are not requests to the service.
    assert_eq!(after.count(total, &requests("/metrics", "GET", "200")), 0.0);
    assert_eq!(
        after.count(
            "culdesac_http_request_duration_seconds_count",
            &[("route", "/v1/episodes"), ("method", "POST")]
        ),
        1.0
    );
    assert_eq!(
        after.count("culdesac_simulated_steps_total", &[("kind", "episode")]),
        steps as f64
    );
    // The database's own count: one episode, completed; every other pair 0.
    let jobs = &after.family("culdesac_jobs").samples;
    assert_eq!(jobs.len(), 3 * 5);
    for s in jobs {
        let expected = if s.labels["kind"] == "episode" && s.labels["state"] == "completed" {
            1.0
        } else {
            0.0
        };
        assert_eq!(s.value, expected, "{s:?}");
    }
    // One admission transaction, one claim that found it (a claim runs
    // BEGIN IMMEDIATE only when a job is queued).
    assert_eq!(
        after.count("culdesac_db_wait_seconds_count", &[("what", "admit")]),
        1.0
    );
    assert!(after.count("culdesac_db_wait_seconds_count", &[("what", "claim")]) >= 1.0);
    assert!(
        after.count(
            "culdesac_db_wait_seconds_count",
            &[("what", "append_trajectory_chunk")]
        ) >= 1.0
    );

    // A comparison of that same run simulates the same steps (determinism).
    let comparison = server
        .submit(
            "/v1/comparisons",
            &json!({"scenario_ids": ["u"], "controllers": [{"kind": "pure_fuzzy"}],
                    "seeds": [3], "max_steps": 4000}),
        )
        .await;
    let (_, comparison) = server.wait_finished(&comparison).await;
    assert_eq!(comparison["status"], "completed", "{comparison}");
    // A tuning job's evaluations are what its result reports.
    let tuning = server.submit("/v1/tuning-jobs", &small_tuning(5)).await;
    let (_, tuning) = server.wait_finished(&tuning).await;
    assert_eq!(tuning["status"], "completed", "{tuning}");
    let evaluations = tuning["result"]["evaluations"]
        .as_u64()
        .unwrap_or_else(|| panic!("no evaluations in {tuning}"));

    let last = server.scrape().await;
    assert_eq!(
        last.count("culdesac_simulated_steps_total", &[("kind", "comparison")]),
        steps as f64
    );
    assert_eq!(
        last.count("culdesac_tuning_evaluations_total", &[]),
        evaluations as f64
    );
    assert!(last.count("culdesac_simulated_steps_total", &[("kind", "tuning")]) > 0.0);
    assert_eq!(
        last.count("culdesac_simulated_steps_total", &[("kind", "episode")]),
        steps as f64
    );
    for (kind, n) in [("episode", 1.0), ("comparison", 1.0), ("tuning", 1.0)] {
        assert_eq!(
            last.get("culdesac_jobs", &[("kind", kind), ("state", "completed")]),
            Some(n)
        );
    }

    // The main listener serves the same exposition, and counts its scrapes.
    let main = scrape(&server.client, &format!("{}/metrics", server.base)).await;
    assert_eq!(main.count(total, &requests("/metrics", "GET", "200")), 0.0);
    let again = scrape(&server.client, &format!("{}/metrics", server.base)).await;
    assert_eq!(again.count(total, &requests("/metrics", "GET", "200")), 1.0);
}

#[tokio::test]
async fn a_full_queue_is_counted_as_a_refused_admission_by_reason() {
    let server = Binary::start(&["--episode-queue", "0"]);
    let r = server
        .post("/v1/episodes", &json!({"scenario_id": "u"}))
        .await;
    assert_eq!(r.status(), 503);
    let after = server.scrape().await;
    let refused = &after.family("culdesac_admissions_refused_total").samples;
    for reason in culdesac::metrics::ADMISSION_REASONS {
        let expected = if *reason == "episode_queue_full" {
            1.0
        } else {
            0.0
        };
        assert_eq!(
            after.get("culdesac_admissions_refused_total", &[("reason", reason)]),
            Some(expected),
            "{reason}"
        );
    }
    assert_eq!(refused.len(), culdesac::metrics::ADMISSION_REASONS.len());
    assert_eq!(
        after.count(
            "culdesac_http_requests_total",
            &requests("/v1/episodes", "POST", "503")
        ),
        1.0
    );
}

#[tokio::test]
async fn in_process_the_jobs_gauge_is_the_test_database_and_counters_only_grow() {
    let app = spawn_app().await;
    let before = scrape(&app.client, &app.url("/metrics")).await;
    let id = app
        .submit_episode(json!({"scenario_id": "u", "max_steps": 2000}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed");
    assert_eq!(app.get("/nowhere").await.status(), 404);
    let after = scrape(&app.client, &app.url("/metrics")).await;
    assert_eq!(
        after.get(
            "culdesac_jobs",
            &[("kind", "episode"), ("state", "completed")]
        ),
        Some(1.0)
    );
    assert_eq!(
        after.get("culdesac_jobs", &[("kind", "episode"), ("state", "queued")]),
        Some(0.0)
    );
    let total = "culdesac_http_requests_total";
    for labels in [
        requests("/v1/episodes", "POST", "202"),
        requests("unmatched", "GET", "404"),
        requests("/metrics", "GET", "200"),
    ] {
        assert!(
            after.count(total, &labels) >= before.count(total, &labels) + 1.0,
            "{labels:?}"
        );
    }
    let steps = episode["metrics"]["steps"].as_f64().unwrap();
    let kind = [("kind", "episode")];
    assert!(
        after.count("culdesac_simulated_steps_total", &kind)
            >= before.count("culdesac_simulated_steps_total", &kind) + steps
    );
    app.stop().await;
}
