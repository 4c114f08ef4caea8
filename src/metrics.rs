//! Prometheus metrics: one process-wide registry and its text exposition.
//!
//! An adapter, not part of the pure core. The registry is process-wide
//! (a `static`), not a value handed around, because its writers are
//! everywhere: the HTTP middleware (`api`), the workers (`jobs`: simulated
//! steps, GA evaluations) and the store (time waiting for SQLite's write
//! lock) all record, and one process is one scrape target — there is
//! nothing to tell apart. Series that the database already knows (jobs by
//! kind and state) are not kept here at all: the scrape reads them
//! ([`render`] takes them as an argument).
//!
//! Written by hand rather than with the `prometheus-client` crate: that
//! crate encodes OpenMetrics 1.0 text (`# EOF`, `_created` series, its own
//! content type), while scrapers and `promtool` read the classic text format
//! 0.0.4 asked for here; what this service needs — counters, one fixed-bucket
//! histogram type, gauges computed at scrape time — is a few hundred lines
//! with no dependency. Label sets live in a `Mutex<BTreeMap>`, so the
//! output order is stable (families in a fixed order, series sorted by
//! their label values).
//!
//! Families (see the README's "Metrics" section):
//!
//! | family | type | labels |
//! |---|---|---|
//! | `culdesac_http_requests_total` | counter | `route` (the template, or `unmatched`), `method`, `status` |
//! | `culdesac_http_request_duration_seconds` | histogram, 0.5 ms – 60 s | `route`, `method` |
//! | `culdesac_jobs` | gauge (read from the database) | `kind`, `state` |
//! | `culdesac_simulated_steps_total` | counter | `kind` (`episode`, `tuning`, `comparison`) |
//! | `culdesac_tuning_evaluations_total` | counter | |
//! | `culdesac_work_chunks_total` | counter | `event` (`claimed`, `completed`, `reclaimed`, `released`) |
//! | `culdesac_admissions_refused_total` | counter | `reason` |
//! | `culdesac_db_wait_seconds` | histogram, 50 µs – 10 s | `what` (the transaction) |
//! | `culdesac_db_retries_total` | counter | `reason` (a transient database error, see [`DB_RETRY_REASONS`]) |
//! | `culdesac_build_info` | gauge, 1 | `version` |
//! | `culdesac_uptime_seconds` | gauge | |
//! | `process_resident_memory_bytes` | gauge (Linux only) | |

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::{LazyLock, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

/// The content type of the exposition (Prometheus text format 0.0.4).
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// Upper bounds of the request duration histogram, seconds: 0.5 ms to 60 s
/// (the handler timeout).
pub const HTTP_BUCKETS: &[f64] = &[
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
    60.0,
];

/// Upper bounds of the database wait histogram, seconds: 50 µs to 10 s
/// (beyond the 5 s busy timeout).
pub const DB_WAIT_BUCKETS: &[f64] = &[
    0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0,
    2.5, 5.0, 10.0,
];

/// Admission refusal reasons pre-registered at 0, so dashboards see every
/// series before the first refusal. Others may be recorded too.
pub const ADMISSION_REASONS: &[&str] = &[
    "comparison_queue_full",
    "episode_queue_full",
    "quota_active_jobs",
    "quota_evaluations_per_job",
    "quota_server_steps_per_day",
    "quota_server_stored_bytes",
    "quota_steps_per_day",
    "quota_steps_per_episode",
    "quota_stored_bytes",
    "rate_limit_address",
    "rate_limit_key",
    "tuning_queue_full",
];

/// The events of `culdesac_work_chunks_total`: chunks this process's
/// workers claimed and completed, chunks its reaper put back to pending
/// after their lease ran out, chunks its workers handed back on shutdown.
pub const CHUNK_EVENTS: &[&str] = &["claimed", "completed", "reclaimed", "released"];

/// The reasons of `culdesac_db_retries_total`: the transient database
/// errors (`store::Transient`) a worker retried a write after.
pub const DB_RETRY_REASONS: &[&str] = &[
    "admin_shutdown",
    "busy",
    "connection",
    "deadlock",
    "disk_full",
    "pool_timeout",
    "serialization",
    "too_many_connections",
];

/// The kinds of `culdesac_simulated_steps_total`.
pub const STEP_KINDS: &[&str] = &["comparison", "episode", "tuning"];

/// HTTP methods recorded by name; any other is `other` (a client may send
/// any token as a method, and labels must stay bounded).
const METHODS: &[&str] = &[
    "CONNECT", "DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT", "TRACE",
];

fn owned(values: &[&str]) -> Vec<String> {
    values.iter().map(|v| (*v).to_owned()).collect()
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A counter family: label values → count.
struct Counters {
    name: &'static str,
    help: &'static str,
    labels: &'static [&'static str],
    series: Mutex<BTreeMap<Vec<String>, u64>>,
}

impl Counters {
    fn new(
        name: &'static str,
        help: &'static str,
        labels: &'static [&'static str],
        preset: &[&[&str]],
    ) -> Self {
        let series = preset.iter().map(|values| (owned(values), 0)).collect();
        Counters {
            name,
            help,
            labels,
            series: Mutex::new(series),
        }
    }

    fn add(&self, values: &[&str], n: u64) {
        debug_assert_eq!(values.len(), self.labels.len());
        *lock(&self.series).entry(owned(values)).or_insert(0) += n;
    }

    fn render(&self, out: &mut String) {
        header(out, self.name, self.help, "counter");
        for (values, count) in lock(&self.series).iter() {
            sample(out, self.name, self.labels, values, *count);
        }
    }
}

/// One histogram series: per-bucket (not cumulative) counts, sum and count.
struct Buckets {
    counts: Vec<u64>,
    sum: f64,
    count: u64,
}

/// A histogram family with fixed buckets.
struct Histograms {
    name: &'static str,
    help: &'static str,
    labels: &'static [&'static str],
    bounds: &'static [f64],
    series: Mutex<BTreeMap<Vec<String>, Buckets>>,
}

impl Histograms {
    fn new(
        name: &'static str,
        help: &'static str,
        labels: &'static [&'static str],
        bounds: &'static [f64],
    ) -> Self {
        Histograms {
            name,
            help,
            labels,
            bounds,
            series: Mutex::new(BTreeMap::new()),
        }
    }

    fn observe(&self, values: &[&str], seconds: f64) {
        debug_assert_eq!(values.len(), self.labels.len());
        // The first bucket whose bound is ≥ the value; past the last, only
        // `+Inf` (the count) holds it.
        let bucket = self.bounds.partition_point(|&le| le < seconds);
        let mut series = lock(&self.series);
        let entry = series.entry(owned(values)).or_insert_with(|| Buckets {
            counts: vec![0; self.bounds.len()],
            sum: 0.0,
            count: 0,
        });
        if let Some(c) = entry.counts.get_mut(bucket) {
            *c += 1;
        }
        entry.sum += seconds;
        entry.count += 1;
    }

    fn render(&self, out: &mut String) {
        header(out, self.name, self.help, "histogram");
        let bucket_name = format!("{}_bucket", self.name);
        let mut bucket_labels = self.labels.to_vec();
        bucket_labels.push("le");
        for (values, h) in lock(&self.series).iter() {
            let mut cumulative = 0;
            let mut with_le = values.clone();
            with_le.push(String::new());
            for (bound, count) in self.bounds.iter().zip(&h.counts) {
                cumulative += count;
                *with_le.last_mut().expect("le was pushed") = float(*bound);
                sample(out, &bucket_name, &bucket_labels, &with_le, cumulative);
            }
            *with_le.last_mut().expect("le was pushed") = "+Inf".to_owned();
            sample(out, &bucket_name, &bucket_labels, &with_le, h.count);
            sample_f(
                out,
                &format!("{}_sum", self.name),
                self.labels,
                values,
                h.sum,
            );
            sample(
                out,
                &format!("{}_count", self.name),
                self.labels,
                values,
                h.count,
            );
        }
    }
}

/// Everything recorded in this process.
struct Registry {
    started: Instant,
    http_requests: Counters,
    http_duration: Histograms,
    simulated_steps: Counters,
    tuning_evaluations: Counters,
    work_chunks: Counters,
    admissions_refused: Counters,
    db_wait: Histograms,
    db_retries: Counters,
}

static REGISTRY: LazyLock<Registry> = LazyLock::new(|| {
    let reasons: Vec<&[&str]> = ADMISSION_REASONS.iter().map(std::slice::from_ref).collect();
    let kinds: Vec<&[&str]> = STEP_KINDS.iter().map(std::slice::from_ref).collect();
    let chunk_events: Vec<&[&str]> = CHUNK_EVENTS.iter().map(std::slice::from_ref).collect();
    let retry_reasons: Vec<&[&str]> = DB_RETRY_REASONS.iter().map(std::slice::from_ref).collect();
    Registry {
        started: Instant::now(),
        http_requests: Counters::new(
            "culdesac_http_requests_total",
            "HTTP requests answered, by route template (unmatched for no route), method and status.",
            &["route", "method", "status"],
            &[],
        ),
        http_duration: Histograms::new(
            "culdesac_http_request_duration_seconds",
            "Time to the response head, seconds (streamed bodies continue after it).",
            &["route", "method"],
            HTTP_BUCKETS,
        ),
        simulated_steps: Counters::new(
            "culdesac_simulated_steps_total",
            "Control cycles simulated by the workers, by kind of job.",
            &["kind"],
            &kinds,
        ),
        tuning_evaluations: Counters::new(
            "culdesac_tuning_evaluations_total",
            "Genome evaluations done by tuning jobs.",
            &[],
            &[&[]],
        ),
        work_chunks: Counters::new(
            "culdesac_work_chunks_total",
            "Work chunks (pieces of a tuning generation or a comparison) claimed, completed, reclaimed after an expired lease and released on shutdown by this process.",
            &["event"],
            &chunk_events,
        ),
        admissions_refused: Counters::new(
            "culdesac_admissions_refused_total",
            "Submissions refused before admission (full queue, quota, rate limit), by reason.",
            &["reason"],
            &reasons,
        ),
        db_wait: Histograms::new(
            "culdesac_db_wait_seconds",
            "Time to get a pooled connection and SQLite's write lock (BEGIN IMMEDIATE), seconds, by transaction.",
            &["what"],
            DB_WAIT_BUCKETS,
        ),
        db_retries: Counters::new(
            "culdesac_db_retries_total",
            "Database writes retried after a transient error (connection lost, restart, lock, contention, disk full), by reason.",
            &["reason"],
            &retry_reasons,
        ),
    }
});

/// Creates the registry now (so uptime counts from the service's start and
/// every pre-registered series exists); recording creates it too.
pub fn init() {
    LazyLock::force(&REGISTRY);
}

/// Records one answered HTTP request. `route` is the matched route
/// template, or `None` for a request no route matched (recorded as
/// `unmatched`, never the raw path: labels must stay bounded).
pub fn http_request(route: Option<&str>, method: &str, status: u16, elapsed: Duration) {
    let route = route.unwrap_or("unmatched");
    let method = METHODS
        .iter()
        .find(|m| **m == method)
        .copied()
        .unwrap_or("other");
    let status = status.to_string();
    REGISTRY.http_requests.add(&[route, method, &status], 1);
    REGISTRY
        .http_duration
        .observe(&[route, method], elapsed.as_secs_f64());
}

/// Adds `steps` simulated control cycles to `kind` (`episode`, `tuning`,
/// `comparison`).
pub fn simulated_steps(kind: &'static str, steps: u64) {
    REGISTRY.simulated_steps.add(&[kind], steps);
}

/// Adds genome evaluations done by a tuning job.
pub fn tuning_evaluations(n: u64) {
    REGISTRY.tuning_evaluations.add(&[], n);
}

/// Adds `n` work chunk events (`event` is one of [`CHUNK_EVENTS`]).
pub fn work_chunks(event: &'static str, n: u64) {
    REGISTRY.work_chunks.add(&[event], n);
}

/// Counts one submission refused before admission, by `reason`
/// (`episode_queue_full`, `quota_active_jobs`, `rate_limit_key`, … — see
/// [`ADMISSION_REASONS`]).
pub fn admission_refused(reason: &str) {
    REGISTRY.admissions_refused.add(&[reason], 1);
}

/// Records how long a transaction (`what`) waited to begin.
pub fn db_wait(what: &'static str, waited: Duration) {
    REGISTRY.db_wait.observe(&[what], waited.as_secs_f64());
}

/// Counts one retry of a database write after a transient error
/// (`reason` is one of [`DB_RETRY_REASONS`]).
pub fn db_retry(reason: &'static str) {
    REGISTRY.db_retries.add(&[reason], 1);
}

/// Jobs by kind and state, as the database counts them (every pair, zeros
/// included), for [`render`].
pub type JobCounts = Vec<(&'static str, &'static str, u64)>;

/// The whole exposition: `jobs` from the database, the rest from this
/// process's registry.
pub fn render(jobs: &JobCounts) -> String {
    let r = &*REGISTRY;
    let mut out = String::with_capacity(16 * 1024);
    r.http_requests.render(&mut out);
    r.http_duration.render(&mut out);
    header(
        &mut out,
        "culdesac_jobs",
        "Jobs in the database by kind and state.",
        "gauge",
    );
    for (kind, state, n) in jobs {
        sample(
            &mut out,
            "culdesac_jobs",
            &["kind", "state"],
            &[*kind, *state],
            *n,
        );
    }
    r.simulated_steps.render(&mut out);
    r.tuning_evaluations.render(&mut out);
    r.work_chunks.render(&mut out);
    r.admissions_refused.render(&mut out);
    r.db_wait.render(&mut out);
    r.db_retries.render(&mut out);
    header(
        &mut out,
        "culdesac_build_info",
        "The running build; the value is always 1.",
        "gauge",
    );
    sample(
        &mut out,
        "culdesac_build_info",
        &["version"],
        &[env!("CARGO_PKG_VERSION")],
        1,
    );
    header(
        &mut out,
        "culdesac_uptime_seconds",
        "Seconds since the service started.",
        "gauge",
    );
    sample_f(
        &mut out,
        "culdesac_uptime_seconds",
        &[],
        &[] as &[&str],
        r.started.elapsed().as_secs_f64(),
    );
    if let Some(rss) = resident_memory_bytes() {
        header(
            &mut out,
            "process_resident_memory_bytes",
            "Resident memory size in bytes.",
            "gauge",
        );
        sample(
            &mut out,
            "process_resident_memory_bytes",
            &[],
            &[] as &[&str],
            rss,
        );
    }
    out
}

/// `VmRSS` of `/proc/self/status` in bytes (Linux; `None` elsewhere).
fn resident_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: u64 = line
        .trim_start_matches("VmRSS:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib * 1024)
}

fn header(out: &mut String, name: &str, help: &str, kind: &str) {
    // HELP text escapes `\` and newlines.
    let help = help.replace('\\', r"\\").replace('\n', r"\n");
    let _ = writeln!(out, "# HELP {name} {help}");
    let _ = writeln!(out, "# TYPE {name} {kind}");
}

fn labels<S: AsRef<str>>(out: &mut String, names: &[&str], values: &[S]) {
    if names.is_empty() {
        return;
    }
    out.push('{');
    for (i, (name, value)) in names.iter().zip(values).enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str(name);
        out.push_str("=\"");
        for c in value.as_ref().chars() {
            match c {
                '\\' => out.push_str(r"\\"),
                '"' => out.push_str("\\\""),
                '\n' => out.push_str(r"\n"),
                c => out.push(c),
            }
        }
        out.push('"');
    }
    out.push('}');
}

fn sample<S: AsRef<str>>(out: &mut String, name: &str, names: &[&str], values: &[S], value: u64) {
    out.push_str(name);
    labels(out, names, values);
    let _ = writeln!(out, " {value}");
}

fn sample_f<S: AsRef<str>>(out: &mut String, name: &str, names: &[&str], values: &[S], value: f64) {
    out.push_str(name);
    labels(out, names, values);
    let _ = writeln!(out, " {}", float(value));
}

/// A float as the text format writes it: `+Inf`, `-Inf`, `NaN`, else the
/// shortest decimal that reads back the same.
fn float(v: f64) -> String {
    if v.is_nan() {
        "NaN".to_owned()
    } else if v == f64::INFINITY {
        "+Inf".to_owned()
    } else if v == f64::NEG_INFINITY {
        "-Inf".to_owned()
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative_and_end_at_count() {
        let h = Histograms::new("t_seconds", "test", &["what"], &[0.1, 1.0]);
        h.observe(&["a"], 0.05);
        h.observe(&["a"], 0.1);
        h.observe(&["a"], 0.5);
        h.observe(&["a"], 5.0);
        let mut out = String::new();
        h.render(&mut out);
        assert_eq!(
            out,
            "# HELP t_seconds test\n# TYPE t_seconds histogram\n\
             t_seconds_bucket{what=\"a\",le=\"0.1\"} 2\n\
             t_seconds_bucket{what=\"a\",le=\"1\"} 3\n\
             t_seconds_bucket{what=\"a\",le=\"+Inf\"} 4\n\
             t_seconds_sum{what=\"a\"} 5.65\n\
             t_seconds_count{what=\"a\"} 4\n"
        );
    }

    #[test]
    fn counters_sort_series_and_escape_label_values() {
        let c = Counters::new("t_total", "a \\ b\nc", &["x"], &[&["b"]]);
        c.add(&["a\"\\\n"], 2);
        c.add(&["b"], 3);
        c.add(&["b"], 1);
        let mut out = String::new();
        c.render(&mut out);
        assert_eq!(
            out,
            "# HELP t_total a \\\\ b\\nc\n# TYPE t_total counter\n\
             t_total{x=\"a\\\"\\\\\\n\"} 2\nt_total{x=\"b\"} 4\n"
        );
    }

    #[test]
    fn unknown_methods_and_routes_stay_bounded() {
        http_request(None, "BREW", 404, Duration::from_millis(1));
        let text = render(&Vec::new());
        assert!(text.contains(
            "culdesac_http_requests_total{route=\"unmatched\",method=\"other\",status=\"404\"}"
        ));
        assert!(!text.contains("BREW"));
    }
}
