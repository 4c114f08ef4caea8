//! The service's configuration: where it listens, where it stores, and the
//! limits of its worker pools — one validated struct handed from the CLI (or
//! a test) to [`crate::app::Service::start`].

use std::net::SocketAddr;
use std::time::Duration;

use crate::store::{Database, Quotas};

/// Everything [`crate::app::Service`] needs to run.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Address to bind; port 0 picks a free one (the bound address is
    /// reported by [`crate::app::Service::addr`]).
    pub listen: SocketAddr,
    /// The SQLite file (created and migrated on first start) or the
    /// PostgreSQL database (migrated on first start).
    pub database: Database,
    /// Limits and pool sizes.
    pub limits: Limits,
    /// A second address serving only `GET /metrics`, without auth (for a
    /// scraper on a private network); `None` serves metrics on `listen` only.
    /// Port 0 picks a free one ([`crate::app::Service::metrics_addr`]).
    pub metrics_listen: Option<SocketAddr>,
    /// Connection timeouts and caps, and CORS.
    pub http: HttpConfig,
}

/// Pool sizes, queue capacities and lease timing.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Episodes simulated at once (each on a blocking thread).
    pub episode_workers: usize,
    /// Tuning jobs run at once (they share one rayon pool).
    pub tuning_workers: usize,
    /// Comparison jobs run at once (on the tuning jobs' rayon pool).
    pub comparison_workers: usize,
    /// Threads of the rayon pool that evaluates GA generations.
    pub tuning_threads: usize,
    /// Work chunks (pieces of a tuning generation or a comparison, any
    /// job's, from any process on the database) evaluated at once, each on
    /// the rayon pool; 0 evaluates none (an API-only process).
    pub chunk_workers: usize,
    /// Genomes per work chunk of the tuning generations this process
    /// coordinates (see `jobs::chunks`).
    pub chunk_genomes: usize,
    /// Queued plus running episodes accepted before `POST /v1/episodes` answers 503.
    pub episode_queue: u64,
    /// Queued plus running tuning jobs accepted before `POST /v1/tuning-jobs` answers 503.
    pub tuning_queue: u64,
    /// Queued plus running comparisons accepted before `POST /v1/comparisons` answers 503.
    pub comparison_queue: u64,
    /// How long a claim holds a job without a heartbeat; a killed server's
    /// jobs are taken over this long after it died.
    pub lease: Duration,
    /// The `Retry-After` of a 503 for a full queue, seconds.
    pub retry_after_secs: u64,
    /// How long a request body may take to arrive once its handler starts
    /// reading it; later is 408 with `Connection: close`. Keep it shorter
    /// than the 60 s handler timeout ([`REQUEST_TIMEOUT`]), which
    /// answers 503 instead.
    pub body_read_timeout: Duration,
    /// Serve requests without a key even when keys exist (as the anonymous
    /// principal, write scope), and let a service on a non-loopback address
    /// start without any key (then it runs open). `serve --allow-anonymous`.
    pub allow_anonymous: bool,
    /// Quotas, enforced at admission (429).
    pub quotas: QuotaLimits,
    /// Request-rate limits (429).
    pub rate: RateLimits,
    /// The most trajectory samples stored for one episode (at least 2). An
    /// episode whose step limit could make more stores every k-th sample
    /// and its last one, and says so (`stored_every`); see
    /// [`crate::jobs::stored_stride`].
    pub max_stored_samples: u64,
    /// How long finished jobs (completed, failed, cancelled) are kept after
    /// they finished; `None` keeps them forever. See [`crate::retention`].
    pub retention: Option<Duration>,
    /// Sessions (external controllers, `crate::sessions`).
    pub sessions: SessionLimits,
}

/// The bounds of sessions (`/v1/sessions`, `crate::sessions`); see
/// `docs/SESSIONS.md`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SessionLimits {
    /// Open sessions in this process (beyond: 503 with `Retry-After`).
    pub max_open: usize,
    /// Open sessions of one principal (beyond: 429); keys sharing a name
    /// share it. Not applied when the service runs open.
    pub max_open_per_key: usize,
    /// A session without a command for this long expires: it is stored as
    /// a cancelled episode and its WebSocket is closed with 4001.
    pub idle: Duration,
    /// The largest `max_steps` a session may ask for.
    pub max_steps: u64,
    /// Commands in one batch (HTTP `steps` or a WebSocket batch message).
    pub max_batch: usize,
}

/// Default cap on open sessions per process.
pub const DEFAULT_MAX_SESSIONS: usize = 64;
/// Default cap on open sessions per key.
pub const DEFAULT_MAX_SESSIONS_PER_KEY: usize = 8;
/// Default idle expiry of a session.
pub const DEFAULT_SESSION_IDLE: Duration = Duration::from_secs(300);
/// Default and largest step limit of a session.
pub const MAX_SESSION_STEPS: u64 = 100_000;
/// Commands per batch.
pub const MAX_SESSION_BATCH: usize = 256;

impl Default for SessionLimits {
    fn default() -> Self {
        SessionLimits {
            max_open: DEFAULT_MAX_SESSIONS,
            max_open_per_key: DEFAULT_MAX_SESSIONS_PER_KEY,
            idle: DEFAULT_SESSION_IDLE,
            max_steps: MAX_SESSION_STEPS,
            max_batch: MAX_SESSION_BATCH,
        }
    }
}

/// The quotas of each principal and of the whole server. Every principal
/// with a key gets `per_key` (keys that share a name share one quota); so
/// does the anonymous principal of `--allow-anonymous` once keys exist. A
/// service running open (no key exists) is one user: only the server's
/// quotas apply.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct QuotaLimits {
    /// Each principal's quotas.
    pub per_key: Quotas,
    /// The server's quotas, over all principals.
    pub server: Quotas,
    /// The most steps one episode may ask for (`max_steps`), per key.
    pub steps_per_episode: u64,
    /// The most episodes one tuning job may evaluate (population ×
    /// generations × scenarios × seeds), per key.
    pub evaluations_per_job: u64,
}

/// Default per-key quota of queued plus running jobs.
pub const DEFAULT_KEY_ACTIVE_JOBS: u64 = 32;
/// Default per-key quota of episode steps per 24 hours (3 333 episodes of the
/// default 30 000 steps, or about 55 hours of simulated time).
pub const DEFAULT_KEY_STEPS_PER_DAY: u64 = 100_000_000;
/// Default per-key quota of stored bytes (5 GiB).
pub const DEFAULT_KEY_STORED_BYTES: u64 = 5 * 1024 * 1024 * 1024;
/// Default per-key quota of evaluations per tuning job.
pub const DEFAULT_KEY_EVALUATIONS_PER_JOB: u64 = 500_000;

impl Default for QuotaLimits {
    fn default() -> Self {
        QuotaLimits {
            per_key: Quotas {
                active_jobs: Some(DEFAULT_KEY_ACTIVE_JOBS),
                steps_per_day: Some(DEFAULT_KEY_STEPS_PER_DAY),
                stored_bytes: Some(DEFAULT_KEY_STORED_BYTES),
            },
            server: Quotas::default(),
            steps_per_episode: crate::sim::MAX_STEPS,
            evaluations_per_job: DEFAULT_KEY_EVALUATIONS_PER_JOB,
        }
    }
}

/// Request-rate limits: a token bucket per key and per client address,
/// refilled at `per_second` and holding `burst` requests.
#[derive(Clone, Debug, PartialEq)]
pub struct RateLimits {
    /// Requests per second of each key (`None`: unlimited).
    pub per_key: Option<f64>,
    /// Requests per second of each client address (`None`: unlimited).
    pub per_address: Option<f64>,
    /// Requests a bucket holds: how many may come at once after a pause.
    pub burst: u32,
    /// Loopback clients skip the per-address limit: behind a reverse proxy on
    /// the same host every client has a loopback address, and one bucket for
    /// all of them would throttle everyone together.
    pub exempt_loopback: bool,
}

/// Default request rate of a key.
pub const DEFAULT_RATE_PER_KEY: f64 = 50.0;
/// Default request rate of a client address.
pub const DEFAULT_RATE_PER_ADDRESS: f64 = 100.0;
/// Default bucket size.
pub const DEFAULT_RATE_BURST: u32 = 100;

impl Default for RateLimits {
    fn default() -> Self {
        RateLimits {
            per_key: Some(DEFAULT_RATE_PER_KEY),
            per_address: Some(DEFAULT_RATE_PER_ADDRESS),
            burst: DEFAULT_RATE_BURST,
            exempt_loopback: true,
        }
    }
}

/// Default capacity of the episode queue.
pub const DEFAULT_EPISODE_QUEUE: u64 = 256;
/// Default capacity of the tuning queue.
pub const DEFAULT_TUNING_QUEUE: u64 = 16;
/// Default capacity of the comparison queue.
pub const DEFAULT_COMPARISON_QUEUE: u64 = 16;
/// Default genomes per work chunk: small enough that a generation of the
/// default population (22 children) makes 6 chunks to spread over workers,
/// large enough that a chunk's two transactions are noise beside its
/// evaluations (each is `scenarios × seeds` episodes).
pub const DEFAULT_CHUNK_GENOMES: usize = 4;
/// Most genomes per work chunk (a whole population).
pub const MAX_CHUNK_GENOMES: usize = 512;

/// Default number of chunk workers for a pool of `threads` and chunks of
/// `chunk_genomes`: enough chunks in flight to keep every thread busy, plus
/// one so that a chunk's slowest evaluation does not leave threads idle.
pub fn default_chunk_workers(threads: usize, chunk_genomes: usize) -> usize {
    (threads.div_ceil(chunk_genomes.max(1)) + 1).max(2)
}

/// Default lease.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(15);
/// Default cap on the samples stored per episode: about 30 MB of NDJSON
/// (some 300 bytes a sample), and every episode of up to 99 999 steps —
/// more than three times the default step limit — stored whole.
pub const DEFAULT_MAX_STORED_SAMPLES: u64 = 100_000;
/// How long a request body may take to arrive, counted from when its handler
/// starts reading it, unless the router sets another (`serve
/// --body-read-timeout-ms`).
pub const DEFAULT_BODY_READ_TIMEOUT: Duration = Duration::from_secs(30);

/// How long a non-streaming request may take before it is answered 503.
/// (The timeout covers producing the response head; streamed bodies — SSE,
/// NDJSON — are not cut.)
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(60);

impl Default for Limits {
    fn default() -> Self {
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        Limits {
            episode_workers: cpus,
            tuning_workers: 1,
            comparison_workers: 1,
            tuning_threads: cpus,
            chunk_workers: default_chunk_workers(cpus, DEFAULT_CHUNK_GENOMES),
            chunk_genomes: DEFAULT_CHUNK_GENOMES,
            episode_queue: DEFAULT_EPISODE_QUEUE,
            tuning_queue: DEFAULT_TUNING_QUEUE,
            comparison_queue: DEFAULT_COMPARISON_QUEUE,
            lease: DEFAULT_LEASE,
            retry_after_secs: 2,
            body_read_timeout: DEFAULT_BODY_READ_TIMEOUT,
            allow_anonymous: false,
            quotas: QuotaLimits::default(),
            rate: RateLimits::default(),
            max_stored_samples: DEFAULT_MAX_STORED_SAMPLES,
            retention: None,
            sessions: SessionLimits::default(),
        }
    }
}

/// How connections are held: timeouts, caps, and the browser origins allowed
/// to call the API (see [`crate::app`] for what each one does).
#[derive(Clone, Debug)]
pub struct HttpConfig {
    /// How long a request head may take: from accepting the connection, or
    /// from the first byte after an idle keep-alive period, to the end of
    /// the head. The connection is closed after it (no answer).
    pub header_read_timeout: Duration,
    /// How long a keep-alive connection may wait for its next request after
    /// its last response ended, with no byte of a new request; closed after.
    pub idle_timeout: Duration,
    /// Connections served at once; at the cap the server stops accepting
    /// until one ends (the kernel's listen backlog holds the rest).
    pub max_connections: usize,
    /// Connections from one client IP address at once; one more is closed
    /// as soon as it is accepted.
    pub max_connections_per_address: usize,
    /// Origins (`scheme://host[:port]`, as checked by [`parse_cors_origin`])
    /// allowed to call the API from a browser. Empty: no CORS headers at all.
    pub cors_origins: Vec<String>,
}

/// Default header read timeout.
pub const DEFAULT_HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// Default idle keep-alive timeout.
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// Default global connection cap.
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
/// Default per-address connection cap.
pub const DEFAULT_MAX_CONNECTIONS_PER_ADDRESS: usize = 256;

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            header_read_timeout: DEFAULT_HEADER_READ_TIMEOUT,
            idle_timeout: DEFAULT_IDLE_TIMEOUT,
            max_connections: DEFAULT_MAX_CONNECTIONS,
            max_connections_per_address: DEFAULT_MAX_CONNECTIONS_PER_ADDRESS,
            cors_origins: Vec::new(),
        }
    }
}

impl HttpConfig {
    /// Checks every field; the error says which one is wrong and why.
    pub fn validate(&self) -> Result<(), String> {
        if self.header_read_timeout.is_zero() {
            return Err("the header read timeout must be positive".into());
        }
        if self.idle_timeout.is_zero() {
            return Err("the idle timeout must be positive".into());
        }
        if self.max_connections == 0 || self.max_connections > u32::MAX as usize {
            return Err(format!(
                "max connections must be 1 to {}, not {}",
                u32::MAX,
                self.max_connections
            ));
        }
        if self.max_connections_per_address == 0 {
            return Err("max connections per address must be at least 1".into());
        }
        for origin in &self.cors_origins {
            parse_cors_origin(origin)?;
        }
        Ok(())
    }
}

/// Reads one `--cors-origin`: `http` or `https`, `://`, a host and an
/// optional port, nothing else (no path, not even `/`, no user, query or
/// fragment) — exactly what a browser sends in `Origin`. Returns it with the
/// scheme and host lowercased (as browsers send them).
pub fn parse_cors_origin(origin: &str) -> Result<String, String> {
    let bad = |why: &str| {
        Err(format!(
            "{origin:?} is not a CORS origin ({why}); write scheme://host[:port], e.g. https://app.example.com or http://localhost:3000"
        ))
    };
    let Some((scheme, authority)) = origin.split_once("://") else {
        return bad("no scheme://");
    };
    let scheme = scheme.to_ascii_lowercase();
    if scheme != "http" && scheme != "https" {
        return bad("the scheme must be http or https");
    }
    if authority.is_empty() {
        return bad("no host");
    }
    if authority.contains(['/', '?', '#']) {
        return bad("an origin has no path, query or fragment, not even a trailing /");
    }
    if authority.contains('@') {
        return bad("an origin has no user");
    }
    let uri: axum::http::uri::Authority = match authority.parse() {
        Ok(uri) => uri,
        Err(_) => return bad("not a valid host[:port]"),
    };
    if uri.host().is_empty() {
        return bad("no host");
    }
    if authority.ends_with(':') {
        return bad("an empty port");
    }
    Ok(format!("{scheme}://{}", authority.to_ascii_lowercase()))
}
