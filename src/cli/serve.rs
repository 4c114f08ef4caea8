//! `culdesac serve`: the HTTP service until SIGTERM or Ctrl-C.
//!
//! Prints `listening on ADDR` on stdout once bound (so scripts and tests that
//! ask for port 0 learn the port); logs go to stderr (`RUST_LOG` filters,
//! `CULDESAC_LOG_FORMAT=json` for JSON lines).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use culdesac::app::Service;
use culdesac::config::{Limits, ServiceConfig};
use tracing_subscriber::EnvFilter;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "CULDESAC_LISTEN", default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// SQLite database file, created and migrated on first start.
    #[arg(long, env = "CULDESAC_DATABASE", default_value = "./culdesac.db")]
    database: PathBuf,
    /// Episodes simulated at once (default: one per CPU).
    #[arg(long, env = "CULDESAC_EPISODE_WORKERS")]
    episode_workers: Option<usize>,
    /// Tuning jobs run at once.
    #[arg(long, env = "CULDESAC_TUNING_WORKERS", default_value_t = 1)]
    tuning_workers: usize,
    /// Threads evaluating GA generations (default: one per CPU).
    #[arg(long, env = "CULDESAC_TUNING_THREADS")]
    tuning_threads: Option<usize>,
    /// Queued plus running episodes before submissions get 503.
    #[arg(long, env = "CULDESAC_EPISODE_QUEUE", default_value_t = culdesac::config::DEFAULT_EPISODE_QUEUE)]
    episode_queue: u64,
    /// Queued plus running tuning jobs before submissions get 503.
    #[arg(long, env = "CULDESAC_TUNING_QUEUE", default_value_t = culdesac::config::DEFAULT_TUNING_QUEUE)]
    tuning_queue: u64,
    /// Comparisons run at once.
    #[arg(long, env = "CULDESAC_COMPARISON_WORKERS", default_value_t = 1)]
    comparison_workers: usize,
    /// Queued plus running comparisons before submissions get 503.
    #[arg(long, env = "CULDESAC_COMPARISON_QUEUE", default_value_t = culdesac::config::DEFAULT_COMPARISON_QUEUE)]
    comparison_queue: u64,
    /// Job lease, milliseconds: a killed server's jobs are resumed this long after it died.
    #[arg(long, env = "CULDESAC_LEASE_MS", default_value_t = 15_000)]
    lease_ms: u64,
    /// How long a request body may take to arrive, milliseconds (408 after),
    /// 100 to 59 999: less than the 60 s handler timeout.
    #[arg(long, env = "CULDESAC_BODY_READ_TIMEOUT_MS", default_value_t = 30_000,
          value_parser = clap::value_parser!(u64).range(100..60_000))]
    body_read_timeout_ms: u64,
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
}

fn init_tracing() {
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

async fn terminated() {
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

pub fn serve(args: ServeArgs) -> Result<ExitCode> {
    init_tracing();
    let defaults = Limits::default();
    let config = ServiceConfig {
        listen: args.listen,
        database: args.database,
        limits: Limits {
            episode_workers: args.episode_workers.unwrap_or(defaults.episode_workers),
            tuning_workers: args.tuning_workers,
            tuning_threads: args.tuning_threads.unwrap_or(defaults.tuning_threads),
            episode_queue: args.episode_queue,
            tuning_queue: args.tuning_queue,
            comparison_workers: args.comparison_workers.max(1),
            comparison_queue: args.comparison_queue,
            lease: Duration::from_millis(args.lease_ms.max(100)),
            body_read_timeout: Duration::from_millis(args.body_read_timeout_ms),
            max_stored_samples: args.max_stored_samples,
            retention: args
                .retention_days
                .map(|days| Duration::from_secs(days * 24 * 3600)),
            ..defaults
        },
    };
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        let service = Service::start(config).await?;
        println!("listening on {}", service.addr());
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
