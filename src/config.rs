//! The service's configuration: where it listens, where it stores, and the
//! limits of its worker pools — one validated struct handed from the CLI (or
//! a test) to [`crate::app::Service::start`].

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Everything [`crate::app::Service`] needs to run.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Address to bind; port 0 picks a free one (the bound address is
    /// reported by [`crate::app::Service::addr`]).
    pub listen: SocketAddr,
    /// The SQLite file, created and migrated on first start.
    pub database: PathBuf,
    /// Limits and pool sizes.
    pub limits: Limits,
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
    /// than the 60 s handler timeout ([`crate::api::REQUEST_TIMEOUT`]), which
    /// answers 503 instead.
    pub body_read_timeout: Duration,
    /// The most trajectory samples stored for one episode (at least 2). An
    /// episode whose step limit could make more stores every k-th sample
    /// and its last one, and says so (`stored_every`); see
    /// [`crate::jobs::stored_stride`].
    pub max_stored_samples: u64,
    /// How long finished jobs (completed, failed, cancelled) are kept after
    /// they finished; `None` keeps them forever. See [`crate::retention`].
    pub retention: Option<Duration>,
}

/// Default capacity of the episode queue.
pub const DEFAULT_EPISODE_QUEUE: u64 = 256;
/// Default capacity of the tuning queue.
pub const DEFAULT_TUNING_QUEUE: u64 = 16;
/// Default capacity of the comparison queue.
pub const DEFAULT_COMPARISON_QUEUE: u64 = 16;
/// Default lease.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(15);
/// Default cap on the samples stored per episode: about 30 MB of NDJSON
/// (some 300 bytes a sample), and every episode of up to 99 999 steps —
/// more than three times the default step limit — stored whole.
pub const DEFAULT_MAX_STORED_SAMPLES: u64 = 100_000;
/// Default body read timeout.
pub const DEFAULT_BODY_READ_TIMEOUT: Duration = crate::api::DEFAULT_BODY_READ_TIMEOUT;

impl Default for Limits {
    fn default() -> Self {
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        Limits {
            episode_workers: cpus,
            tuning_workers: 1,
            comparison_workers: 1,
            tuning_threads: cpus,
            episode_queue: DEFAULT_EPISODE_QUEUE,
            tuning_queue: DEFAULT_TUNING_QUEUE,
            comparison_queue: DEFAULT_COMPARISON_QUEUE,
            lease: DEFAULT_LEASE,
            retry_after_secs: 2,
            body_read_timeout: DEFAULT_BODY_READ_TIMEOUT,
            max_stored_samples: DEFAULT_MAX_STORED_SAMPLES,
            retention: None,
        }
    }
}
