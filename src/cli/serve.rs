//! `culdesac serve`: the HTTP service until SIGTERM or Ctrl-C.
//!
//! Prints `listening on ADDR` on stdout once bound (so scripts and tests that
//! ask for port 0 learn the port); logs go to stderr (`RUST_LOG` filters,
//! `CULDESAC_LOG_FORMAT=json` for JSON lines).

use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use culdesac::app::Service;
use culdesac::config::{HttpConfig, Limits, QuotaLimits, RateLimits, ServiceConfig};
use culdesac::store::{Database, Quotas};
use tracing_subscriber::EnvFilter;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "CULDESAC_LISTEN", default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// The database: a SQLite file (created and migrated on first start), or
    /// a `postgres://` (`postgresql://`) URL of an existing PostgreSQL
    /// database (migrated on first start), shared by any number of `serve`
    /// and `worker` processes.
    #[arg(long, env = "CULDESAC_DATABASE", default_value = "./culdesac.db")]
    database: Database,
    /// Worker loops in this process: 0 serves the API only (no job is run
    /// here; `culdesac worker` processes on the same database run them);
    /// any other N is the same as --episode-workers N. Default: the per-kind
    /// counts below.
    #[arg(long, env = "CULDESAC_WORKERS")]
    workers: Option<usize>,
    #[command(flatten)]
    run: RunArgs,
    /// Queued plus running episodes before submissions get 503.
    #[arg(long, env = "CULDESAC_EPISODE_QUEUE", default_value_t = culdesac::config::DEFAULT_EPISODE_QUEUE)]
    episode_queue: u64,
    /// Queued plus running tuning jobs before submissions get 503.
    #[arg(long, env = "CULDESAC_TUNING_QUEUE", default_value_t = culdesac::config::DEFAULT_TUNING_QUEUE)]
    tuning_queue: u64,
    /// Queued plus running comparisons before submissions get 503.
    #[arg(long, env = "CULDESAC_COMPARISON_QUEUE", default_value_t = culdesac::config::DEFAULT_COMPARISON_QUEUE)]
    comparison_queue: u64,
    /// How long a request body may take to arrive, milliseconds (408 after),
    /// 100 to 59 999: less than the 60 s handler timeout.
    #[arg(long, env = "CULDESAC_BODY_READ_TIMEOUT_MS",
          default_value_t = culdesac::config::DEFAULT_BODY_READ_TIMEOUT.as_millis() as u64,
          value_parser = clap::value_parser!(u64).range(100..60_000))]
    body_read_timeout_ms: u64,
    /// Serve requests without an API key: when no key exists, also on a
    /// non-loopback address (open: every client is an administrator); when
    /// keys exist, as the anonymous principal (write scope, its own
    /// resources). Without it, a non-loopback address needs a key to start.
    #[arg(long, env = "CULDESAC_ALLOW_ANONYMOUS")]
    allow_anonymous: bool,
    /// Per key: queued plus running jobs (0: unlimited).
    #[arg(long, env = "CULDESAC_QUOTA_ACTIVE_JOBS", default_value_t = culdesac::config::DEFAULT_KEY_ACTIVE_JOBS)]
    quota_active_jobs: u64,
    /// Per key: episode steps per rolling 24 hours (0: unlimited).
    #[arg(long, env = "CULDESAC_QUOTA_STEPS_PER_DAY", default_value_t = culdesac::config::DEFAULT_KEY_STEPS_PER_DAY)]
    quota_steps_per_day: u64,
    /// Per key: bytes of trajectories and scenarios stored (0: unlimited).
    #[arg(long, env = "CULDESAC_QUOTA_STORED_BYTES", default_value_t = culdesac::config::DEFAULT_KEY_STORED_BYTES)]
    quota_stored_bytes: u64,
    /// Per key: the largest `max_steps` of one episode, 1 to 1 000 000.
    #[arg(long, env = "CULDESAC_QUOTA_STEPS_PER_EPISODE", default_value_t = culdesac::sim::MAX_STEPS,
          value_parser = clap::value_parser!(u64).range(1..=culdesac::sim::MAX_STEPS))]
    quota_steps_per_episode: u64,
    /// Per key: evaluations (population × generations × scenarios × seeds) of one tuning job.
    #[arg(long, env = "CULDESAC_QUOTA_EVALUATIONS_PER_JOB", default_value_t = culdesac::config::DEFAULT_KEY_EVALUATIONS_PER_JOB,
          value_parser = clap::value_parser!(u64).range(1..))]
    quota_evaluations_per_job: u64,
    /// Whole server: episode steps per rolling 24 hours (0: unlimited).
    #[arg(long, env = "CULDESAC_SERVER_STEPS_PER_DAY", default_value_t = 0)]
    server_steps_per_day: u64,
    /// Whole server: bytes of trajectories and scenarios stored (0: unlimited).
    #[arg(long, env = "CULDESAC_SERVER_STORED_BYTES", default_value_t = 0)]
    server_stored_bytes: u64,
    /// Requests per second of each key (0: unlimited).
    #[arg(long, env = "CULDESAC_RATE_LIMIT_PER_KEY", default_value_t = culdesac::config::DEFAULT_RATE_PER_KEY)]
    rate_limit_per_key: f64,
    /// Requests per second of each client address (0: unlimited); loopback
    /// clients are exempt unless --rate-limit-loopback.
    #[arg(long, env = "CULDESAC_RATE_LIMIT_PER_ADDRESS", default_value_t = culdesac::config::DEFAULT_RATE_PER_ADDRESS)]
    rate_limit_per_address: f64,
    /// Requests a key or address may send at once after a pause.
    #[arg(long, env = "CULDESAC_RATE_LIMIT_BURST", default_value_t = culdesac::config::DEFAULT_RATE_BURST,
          value_parser = clap::value_parser!(u32).range(1..))]
    rate_limit_burst: u32,
    /// Apply the per-address limit to loopback clients too (off by default:
    /// behind a reverse proxy on the same host, all clients are loopback).
    #[arg(long, env = "CULDESAC_RATE_LIMIT_LOOPBACK")]
    rate_limit_loopback: bool,
    /// Also serve `GET /metrics` (Prometheus text) on this address, alone and
    /// without auth: for a scraper on a private network (port 0 picks a free
    /// port, printed as `metrics listening on ADDR`). `/metrics` on --listen
    /// is served either way.
    #[arg(long, env = "CULDESAC_METRICS_LISTEN")]
    metrics_listen: Option<SocketAddr>,
    /// How long a request head may take to arrive, milliseconds: from the
    /// accept, or from its first byte after an idle keep-alive wait, to its
    /// end. The connection is closed after it (silent and header-dribbling
    /// clients hold a connection at most this long).
    #[arg(long, env = "CULDESAC_HEADER_READ_TIMEOUT_MS",
          default_value_t = culdesac::config::DEFAULT_HEADER_READ_TIMEOUT.as_millis() as u64,
          value_parser = clap::value_parser!(u64).range(1..))]
    header_read_timeout_ms: u64,
    /// How long a keep-alive connection may wait for its next request after
    /// its last response, milliseconds; closed after. Requests in flight
    /// (SSE streams too) are never cut.
    #[arg(long, env = "CULDESAC_IDLE_TIMEOUT_MS",
          default_value_t = culdesac::config::DEFAULT_IDLE_TIMEOUT.as_millis() as u64,
          value_parser = clap::value_parser!(u64).range(1..))]
    idle_timeout_ms: u64,
    /// Connections served at once; at the cap the server stops accepting
    /// until one ends (the kernel's listen backlog holds the rest).
    #[arg(long, env = "CULDESAC_MAX_CONNECTIONS", default_value_t = culdesac::config::DEFAULT_MAX_CONNECTIONS as u64,
          value_parser = clap::value_parser!(u64).range(1..=u32::MAX as u64))]
    max_connections: u64,
    /// Connections from one client IP address at once; one more is closed
    /// as soon as it is accepted.
    #[arg(long, env = "CULDESAC_MAX_CONNECTIONS_PER_ADDRESS", default_value_t = culdesac::config::DEFAULT_MAX_CONNECTIONS_PER_ADDRESS as u64,
          value_parser = clap::value_parser!(u64).range(1..=u32::MAX as u64))]
    max_connections_per_address: u64,
    /// A browser origin allowed to call the API (CORS), `scheme://host[:port]`;
    /// repeat it, or give a comma-separated list. None (the default): no CORS
    /// headers at all, browsers refuse cross-origin calls.
    #[arg(long = "cors-origin", value_name = "ORIGIN", env = "CULDESAC_CORS_ORIGINS",
          value_delimiter = ',', value_parser = parse_origin)]
    cors_origins: Vec<String>,
    /// The most trajectory samples stored per episode, at least 2. An
    /// episode whose max_steps could make more stores every k-th sample and
    /// its last (k = ceil((max_steps + 1) / (N - 1)), its `stored_every`);
    /// outcome and metrics still cover the whole run. The default keeps every
    /// episode of up to 99 999 steps whole (about 30 MB at most).
    #[arg(long, env = "CULDESAC_MAX_STORED_SAMPLES",
          default_value_t = culdesac::config::DEFAULT_MAX_STORED_SAMPLES,
          value_parser = clap::value_parser!(u64).range(2..))]
    max_stored_samples: u64,
    /// Delete finished jobs (completed, failed or cancelled episodes, tuning
    /// jobs and comparisons, with their trajectories and events) this many
    /// days after they finished, 1 to 36 500; checked at start and hourly.
    /// Scenarios and controllers are never deleted. Absent: keep forever.
    #[arg(long, env = "CULDESAC_RETENTION_DAYS",
          value_parser = clap::value_parser!(u64).range(1..=36_500))]
    retention_days: Option<u64>,
    /// Open sessions (external controllers over /v1/sessions) this process
    /// holds, 1 to 100 000; beyond, creating one is 503.
    #[arg(long, env = "CULDESAC_MAX_SESSIONS",
          default_value_t = culdesac::config::DEFAULT_MAX_SESSIONS as u64,
          value_parser = clap::value_parser!(u64).range(1..=100_000))]
    max_sessions: u64,
    /// Open sessions of one key (keys sharing a name share them), 1 to
    /// 100 000; beyond, creating one is 429.
    #[arg(long, env = "CULDESAC_MAX_SESSIONS_PER_KEY",
          default_value_t = culdesac::config::DEFAULT_MAX_SESSIONS_PER_KEY as u64,
          value_parser = clap::value_parser!(u64).range(1..=100_000))]
    max_sessions_per_key: u64,
    /// Seconds without a command after which a session expires (stored as a
    /// cancelled episode), 1 to 86 400.
    #[arg(long, env = "CULDESAC_SESSION_IDLE_S",
          default_value_t = culdesac::config::DEFAULT_SESSION_IDLE.as_secs(),
          value_parser = clap::value_parser!(u64).range(1..=86_400))]
    session_idle_s: u64,
}

fn parse_origin(origin: &str) -> Result<String, String> {
    culdesac::config::parse_cors_origin(origin.trim())
}

/// `0` is unlimited.
fn limit(n: u64) -> Option<u64> {
    (n > 0).then_some(n)
}

/// `0` (or anything not positive and finite) is unlimited.
fn rate(per_second: f64) -> Option<f64> {
    (per_second.is_finite() && per_second > 0.0).then_some(per_second)
}

pub(crate) fn init_tracing() {
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("info,sqlx=warn,tower_http=info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let json = std::env::var("CULDESAC_LOG_FORMAT").is_ok_and(|f| f == "json");
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.with_ansi(false).try_init()
    };
}

pub(crate) async fn terminated() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// How a process runs jobs: the flags `serve` and `worker` share.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Episodes simulated at once (default: one per CPU).
    #[arg(long, env = "CULDESAC_EPISODE_WORKERS")]
    pub episode_workers: Option<usize>,
    /// Tuning jobs run at once.
    #[arg(long, env = "CULDESAC_TUNING_WORKERS", default_value_t = 1)]
    pub tuning_workers: usize,
    /// Threads evaluating GA generations (default: one per CPU).
    #[arg(long, env = "CULDESAC_TUNING_THREADS")]
    pub tuning_threads: Option<usize>,
    /// Comparisons run at once.
    #[arg(long, env = "CULDESAC_COMPARISON_WORKERS", default_value_t = 1)]
    pub comparison_workers: usize,
    /// Job lease, milliseconds: a killed process's jobs are resumed by
    /// another this long after it died (use the same value in every process).
    #[arg(long, env = "CULDESAC_LEASE_MS",
          default_value_t = culdesac::config::DEFAULT_LEASE.as_millis() as u64)]
    pub lease_ms: u64,
    /// Work chunks (pieces of any process's tuning generations and
    /// comparisons) evaluated at once (default: tuning threads ÷ chunk
    /// genomes + 1, at least 2).
    #[arg(long, env = "CULDESAC_CHUNK_WORKERS")]
    pub chunk_workers: Option<usize>,
    /// Genomes per work chunk of the tuning generations this process
    /// coordinates (1 to 512): smaller spreads a generation over more
    /// workers, larger costs fewer database round trips per generation.
    #[arg(long, env = "CULDESAC_CHUNK_GENOMES",
          default_value_t = culdesac::config::DEFAULT_CHUNK_GENOMES,
          value_parser = chunk_genomes)]
    pub chunk_genomes: usize,
}

/// Reads `--chunk-genomes`: 1 to `MAX_CHUNK_GENOMES`.
fn chunk_genomes(text: &str) -> Result<usize, String> {
    let max = culdesac::config::MAX_CHUNK_GENOMES;
    match text.parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number from 1 to {max}")),
    }
}

impl RunArgs {
    /// The lease these flags ask for (at least 100 ms).
    pub fn lease(&self) -> Duration {
        Duration::from_millis(self.lease_ms.max(100))
    }

    /// The chunk workers these flags ask for, with `threads` pool threads.
    pub fn chunk_workers(&self, threads: usize) -> usize {
        self.chunk_workers
            .unwrap_or_else(|| culdesac::config::default_chunk_workers(threads, self.chunk_genomes))
    }
}

pub fn serve(args: ServeArgs) -> Result<ExitCode> {
    init_tracing();
    let defaults = Limits::default();
    let api_only = args.workers == Some(0);
    let episode_workers = args
        .workers
        .or(args.run.episode_workers)
        .unwrap_or(defaults.episode_workers);
    let tuning_threads = args.run.tuning_threads.unwrap_or(defaults.tuning_threads);
    let config = ServiceConfig {
        listen: args.listen,
        database: args.database,
        metrics_listen: args.metrics_listen,
        limits: Limits {
            episode_workers,
            tuning_workers: if api_only { 0 } else { args.run.tuning_workers },
            tuning_threads,
            chunk_workers: if api_only {
                0
            } else {
                args.run.chunk_workers(tuning_threads)
            },
            chunk_genomes: args.run.chunk_genomes,
            episode_queue: args.episode_queue,
            tuning_queue: args.tuning_queue,
            comparison_workers: if api_only {
                0
            } else {
                args.run.comparison_workers.max(1)
            },
            comparison_queue: args.comparison_queue,
            lease: args.run.lease(),
            body_read_timeout: Duration::from_millis(args.body_read_timeout_ms),
            allow_anonymous: args.allow_anonymous,
            quotas: QuotaLimits {
                per_key: Quotas {
                    active_jobs: limit(args.quota_active_jobs),
                    steps_per_day: limit(args.quota_steps_per_day),
                    stored_bytes: limit(args.quota_stored_bytes),
                },
                server: Quotas {
                    active_jobs: None,
                    steps_per_day: limit(args.server_steps_per_day),
                    stored_bytes: limit(args.server_stored_bytes),
                },
                steps_per_episode: args.quota_steps_per_episode,
                evaluations_per_job: args.quota_evaluations_per_job,
            },
            rate: RateLimits {
                per_key: rate(args.rate_limit_per_key),
                per_address: rate(args.rate_limit_per_address),
                burst: args.rate_limit_burst,
                exempt_loopback: !args.rate_limit_loopback,
            },
            max_stored_samples: args.max_stored_samples,
            retention: args
                .retention_days
                .map(|days| Duration::from_secs(days * 24 * 3600)),
            sessions: culdesac::config::SessionLimits {
                max_open: args.max_sessions as usize,
                max_open_per_key: args.max_sessions_per_key as usize,
                idle: Duration::from_secs(args.session_idle_s),
                ..culdesac::config::SessionLimits::default()
            },
            ..defaults
        },
        http: HttpConfig {
            header_read_timeout: Duration::from_millis(args.header_read_timeout_ms),
            idle_timeout: Duration::from_millis(args.idle_timeout_ms),
            max_connections: args.max_connections as usize,
            max_connections_per_address: args.max_connections_per_address as usize,
            cors_origins: args.cors_origins,
        },
    };
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        let service = Service::start(config).await?;
        println!("listening on {}", service.addr());
        if let Some(addr) = service.metrics_addr() {
            println!("metrics listening on {addr}");
        }
        let stop = service.shutdown_token();
        tokio::spawn(async move {
            terminated().await;
            tracing::info!("shutting down");
            stop.cancel();
        });
        service.wait().await
    })?;
    Ok(ExitCode::SUCCESS)
}
