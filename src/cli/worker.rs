//! `culdesac worker`: job workers without an HTTP API, on a shared database.
//!
//! Any number of `worker` processes, on any number of hosts, claim jobs from
//! the same PostgreSQL database as the `serve` processes (leases, heartbeats
//! and the reaper keep them honest; see docs/SCALING.md); on a SQLite file
//! they share one host. Prints `health listening on ADDR` on stdout once
//! `--health-listen` is bound, then `worker running`; SIGTERM or Ctrl-C
//! drains: running jobs stop at a safe point and go back to the queue.

use std::net::SocketAddr;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use culdesac::app::WorkerProcess;
use culdesac::config::Limits;
use culdesac::store::Database;

#[derive(Debug, Args)]
pub struct WorkerArgs {
    /// The database shared with the `serve` processes: a `postgres://` URL,
    /// or a SQLite file (one host).
    #[arg(long, env = "CULDESAC_DATABASE")]
    database: Database,
    /// Serve `GET /healthz` on this address for an orchestrator's probe:
    /// 200 while the workers run and the database answers, else 503 (port 0
    /// picks a free port). `culdesac healthcheck --url http://ADDR/healthz`
    /// probes it.
    #[arg(long, env = "CULDESAC_HEALTH_LISTEN")]
    health_listen: Option<SocketAddr>,
    #[command(flatten)]
    run: super::serve::RunArgs,
}

pub fn worker(args: WorkerArgs) -> Result<ExitCode> {
    super::serve::init_tracing();
    let defaults = Limits::default();
    let tuning_threads = args.run.tuning_threads.unwrap_or(defaults.tuning_threads);
    let limits = Limits {
        episode_workers: args.run.episode_workers.unwrap_or(defaults.episode_workers),
        tuning_workers: args.run.tuning_workers,
        tuning_threads,
        chunk_workers: args.run.chunk_workers(tuning_threads),
        chunk_genomes: args.run.chunk_genomes,
        comparison_workers: args.run.comparison_workers,
        lease: args.run.lease(),
        ..defaults
    };
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        let process = WorkerProcess::start(&args.database, &limits, args.health_listen).await?;
        if let Some(addr) = process.health_addr() {
            println!("health listening on {addr}");
        }
        println!("worker running");
        let stop = process.shutdown_token();
        tokio::spawn(async move {
            super::serve::terminated().await;
            tracing::info!("shutting down");
            stop.cancel();
        });
        process.wait().await
    })?;
    Ok(ExitCode::SUCCESS)
}
