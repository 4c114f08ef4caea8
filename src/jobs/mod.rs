//! Background work: worker loops that claim jobs from the store's queue, run
//! them off the async threads, and report through the store.
//!
//! * **Episodes** run one per worker on a blocking thread (`spawn_blocking`);
//!   the number of episode workers bounds how many simulate at once, and the
//!   queue capacity (checked in the same transaction as the insert) bounds
//!   how many wait.
//! * **Tuning jobs** run generation by generation; the worker holding the
//!   job coordinates, and each generation's fitness evaluations are work
//!   chunks (`chunks.rs`) that the **chunk workers** of every process on the
//!   database claim and evaluate on their process's rayon pool.
//! * **Comparisons** fan out the same way, one chunk per (controller,
//!   scenario) cell.
//! * A **reaper** requeues jobs whose lease expired (a killed server's) and
//!   puts chunks whose lease expired back to pending, every half lease once
//!   the database has answered promptly for a whole lease (also after this
//!   process starts: it may be starting right after an outage).
//! * The [`Hub`] wakes streams and idle workers; the store stays the source
//!   of truth.
//!
//! On shutdown the loops stop claiming, running jobs stop at their next safe
//! point and are handed back to the queue (resumable), and
//! [`Workers::join`] returns once all of them have.

mod chunks;
mod comparison;
mod episode;
mod hub;
mod keeper;
pub mod retry;
mod rounds;
mod tuning;

pub use comparison::{
    ComparedController, ComparedScenario, ComparisonPayload, build as build_comparison,
};
pub(crate) use episode::Decimator;
pub use episode::{CHUNK_SAMPLES, EpisodePayload, EpisodeResult, stored_stride};
pub use hub::{Hub, POLL};
pub use keeper::{LeaseKeeper, StopFlags, StopReason};
pub use tuning::TuningPayload;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;

use crate::config::Limits;
use crate::store::{ClaimedJob, JobKind, Store, StoreError};
use retry::GaveUp;

/// How long an idle worker waits before polling the queue again (a queued
/// job in this process wakes it at once).
const IDLE_POLL: Duration = Duration::from_millis(500);

/// What every worker loop shares.
#[derive(Clone)]
pub(crate) struct Worker {
    pub(crate) store: Store,
    pub(crate) hub: Hub,
    pub(crate) pool: Arc<rayon::ThreadPool>,
    pub(crate) lease: Duration,
    pub(crate) shutdown: CancellationToken,
    pub(crate) name: String,
    /// Genomes per work chunk of the generations this process coordinates.
    pub(crate) chunk_genomes: usize,
}

impl Worker {
    fn keep_lease(&self, job: &ClaimedJob) -> LeaseKeeper {
        LeaseKeeper::start(
            self.store.clone(),
            &self.hub,
            job.record.id.clone(),
            job.lease_token.clone(),
            self.lease,
            self.shutdown.clone(),
        )
    }

    /// A write of the lease-holder of `job`, retried through transient
    /// database errors while its lease is held ([`retry::write`]).
    async fn write<T, F>(
        &self,
        what: &'static str,
        job: &ClaimedJob,
        flags: &StopFlags,
        op: impl FnMut() -> F,
    ) -> Result<T, GaveUp>
    where
        F: Future<Output = Result<T, StoreError>>,
    {
        let lost = || flags.lease_is_lost();
        let budget = retry::RETRY_BUDGET;
        retry::write(
            what,
            &job.record.id,
            &flags.lease,
            &lost,
            budget,
            &self.shutdown,
            op,
        )
        .await
    }

    /// Ends `job` failed with `error` (the write retried like any other).
    async fn fail(&self, job: &ClaimedJob, flags: &StopFlags, error: &str) {
        let id = &job.record.id;
        tracing::error!(job_id = %id, error, "job failed");
        let stored = self
            .write("storing the failure", job, flags, || {
                self.store.fail(id, &job.lease_token, error)
            })
            .await;
        match stored {
            Ok(true) => {}
            Ok(false) => tracing::warn!(job_id = %id, "lease lost before the failure was stored"),
            Err(e) => tracing::error!(job_id = %id, error = ?e, "storing the failure failed"),
        }
        self.hub.notify_changed();
    }

    /// A write of `job` gave up: the job fails if the error was permanent
    /// or outlasted the retry budget; if its lease was taken (or the
    /// database stayed away), it writes nothing more and is left for the
    /// reaper to hand on; if the process is stopping, it is handed back.
    async fn gave_up(&self, job: &ClaimedJob, flags: &StopFlags, what: &str, gave: GaveUp) {
        if let Some(error) = gave.job_error(what) {
            return self.fail(job, flags, &error).await;
        }
        tracing::warn!(
            job_id = %job.record.id, what, reason = ?gave,
            "stopped without writing: the job resumes after its lease expires"
        );
        match gave {
            // Shutting down: hand the job back if the database lets us.
            GaveUp::Shutdown(_) => finish_stopped(self, job, flags).await,
            _ => flags.lease_lost(),
        }
    }
}

/// Ends a job whose work stopped early, as its stop reason asks.
async fn finish_stopped(worker: &Worker, job: &ClaimedJob, flags: &StopFlags) {
    let id = &job.record.id;
    let token = &job.lease_token;
    let stored = match flags.reason() {
        Some(StopReason::Cancelled) => {
            tracing::info!(job_id = %id, "job cancelled");
            worker
                .write("acknowledging the cancel", job, flags, || {
                    worker.store.acknowledge_cancel(id, token)
                })
                .await
        }
        Some(StopReason::LeaseLost) => {
            tracing::warn!(job_id = %id, "lease lost; leaving the job to its new owner");
            Ok(true)
        }
        Some(StopReason::Shutdown) | None => {
            tracing::info!(job_id = %id, "job handed back to the queue for the next start");
            // One try: the process is stopping, and a job not handed back
            // is reaped once its lease expires.
            worker
                .store
                .release(id, token)
                .await
                .map_err(GaveUp::Shutdown)
        }
    };
    match stored {
        Ok(true) => {}
        // Taken while this worker could not renew it (cut off, or the
        // database away): its new owner has it.
        Ok(false) => tracing::warn!(job_id = %id, "lease lost before the job was handed back"),
        Err(e) => tracing::error!(job_id = %id, error = ?e, "ending a stopped job failed"),
    }
    worker.hub.notify_changed();
}

/// The running worker loops.
pub struct Workers {
    tasks: JoinSet<()>,
    ready: Arc<AtomicBool>,
}

impl Workers {
    /// Starts the loops: the claimers and the reaper. The reaper's first
    /// turn comes a lease after the start (`reap_once`): a restarted
    /// server's jobs, whose leases it can no longer renew, run out by then.
    pub async fn start(
        store: Store,
        hub: Hub,
        limits: &Limits,
        shutdown: CancellationToken,
    ) -> anyhow::Result<Workers> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(limits.tuning_threads.max(1))
            .thread_name(|i| format!("culdesac-ga-{i}"))
            .build()?;
        let base = Worker {
            store,
            hub,
            pool: Arc::new(pool),
            lease: limits.lease,
            shutdown,
            name: String::new(),
            chunk_genomes: limits.chunk_genomes.max(1),
        };
        let process = uuid::Uuid::new_v4().simple().to_string();
        // Its workers' names start with this: the `lease_owner` of what they hold.
        tracing::info!(process = %&process[..8], "workers started");
        let mut tasks = JoinSet::new();
        for (kind, count) in [
            (JobKind::Episode, limits.episode_workers),
            (JobKind::Tuning, limits.tuning_workers),
            (JobKind::Comparison, limits.comparison_workers),
        ] {
            for i in 0..count {
                let worker = Worker {
                    name: format!("{}-{kind}-{i}", &process[..8]),
                    ..base.clone()
                };
                tasks.spawn(claim_loop(worker, kind));
            }
        }
        if limits.chunk_workers == 0 && limits.tuning_workers + limits.comparison_workers > 0 {
            tracing::warn!(
                "this process coordinates tuning jobs and comparisons but evaluates no work \
                 chunk (--chunk-workers 0): another process on the database must"
            );
        }
        for i in 0..limits.chunk_workers {
            let worker = Worker {
                name: format!("{}-chunk-{i}", &process[..8]),
                ..base.clone()
            };
            tasks.spawn(chunks::chunk_loop(worker));
        }
        tasks.spawn(reap_loop(base));
        Ok(Workers {
            tasks,
            ready: Arc::new(AtomicBool::new(true)),
        })
    }

    /// `true` while the loops run (for `/readyz`).
    pub fn ready_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.ready)
    }

    /// Waits for every loop to end (after the shutdown token fired).
    pub async fn join(mut self) {
        self.ready.store(false, Ordering::Release);
        while let Some(done) = self.tasks.join_next().await {
            if let Err(e) = done {
                tracing::error!(error = %e, "a worker loop panicked");
            }
        }
    }
}

async fn claim_loop(worker: Worker, kind: JobKind) {
    while !worker.shutdown.is_cancelled() {
        match worker
            .store
            .claim(&[kind], &worker.name, worker.lease)
            .await
        {
            Ok(Some(job)) => {
                worker.hub.notify_changed();
                match kind {
                    JobKind::Episode => episode::run(&worker, job).await,
                    JobKind::Tuning => tuning::run(&worker, job).await,
                    JobKind::Comparison => comparison::run(&worker, job).await,
                }
            }
            Ok(None) => {
                tokio::select! {
                    _ = worker.shutdown.cancelled() => {}
                    _ = worker.hub.wait_queued(IDLE_POLL) => {}
                }
            }
            Err(e) => {
                retry::count(&e);
                tracing::warn!(worker = %worker.name, error = %e, "claim failed");
                tokio::select! {
                    _ = worker.shutdown.cancelled() => {}
                    _ = tokio::time::sleep(IDLE_POLL) => {}
                }
            }
        }
    }
}

async fn reap_loop(worker: Worker) {
    let period = (worker.lease / 2).max(Duration::from_millis(100));
    // No reap at start: this process may be starting right after an outage,
    // while live workers elsewhere have not renewed yet (see reap_once).
    let mut healthy_since = tokio::time::Instant::now();
    loop {
        tokio::select! {
            _ = worker.shutdown.cancelled() => return,
            _ = tokio::time::sleep(period) => {}
        }
        reap_once(&worker, period, &mut healthy_since).await;
    }
}

/// One turn of the reaper. After the database was away (a restart, a cut
/// link, a full disk), every lease held across the outage has run out by
/// the stored clock, including those of live workers that could not
/// heartbeat. So the reaper takes leases only once it has reached the
/// database promptly for a whole lease (`healthy_since`): live workers
/// renew meanwhile (their writes are retried, `retry`), and only the
/// leases of workers that are really gone are taken — a blip costs no job
/// an attempt. The database counts as away when a ping fails or takes
/// longer than `period` (half a lease) — a pool waiting for a restarting
/// server answers late, not with an error — and when the reap itself fails
/// with a transient error (a full disk answers pings). The fencing does not
/// depend on this: a worker whose lease was taken writes nothing (every
/// write names its token). A process counts from its own start as from
/// the end of an outage: it may be starting right after one (its host came
/// back with the database, or it was restarted because of it), and a reap
/// at once would take the leases live workers have not renewed yet (most
/// likely how the chaos run's tuning job once lost its last attempt: a
/// worker restarted two seconds after a PostgreSQL restart). A restarted
/// server's own jobs are requeued a lease later instead, when their leases
/// have run out anyway.
async fn reap_once(worker: &Worker, period: Duration, healthy_since: &mut tokio::time::Instant) {
    let asked = tokio::time::Instant::now();
    let pinged = worker.store.ping().await;
    let now = tokio::time::Instant::now();
    if let Err(e) = &pinged {
        retry::count(e);
    }
    if pinged.is_err() || now - asked > period {
        if now - *healthy_since >= worker.lease {
            tracing::warn!(
                waited_ms = (now - asked).as_millis() as u64,
                "the database is away or slow; leases are taken again one lease after it answers promptly"
            );
        }
        *healthy_since = now;
        return;
    }
    if now - *healthy_since < worker.lease {
        return;
    }
    match worker.store.reap_expired().await {
        Ok(0) => {}
        Ok(n) => {
            tracing::info!(jobs = n, "requeued jobs whose lease expired");
            worker.hub.notify_queued();
        }
        Err(e) => {
            tracing::warn!(error = %e, "reap failed");
            // A ping can answer while writes cannot (a full disk): that is
            // an outage too, and heartbeats failed with it.
            if retry::count(&e).is_some() {
                *healthy_since = tokio::time::Instant::now();
                return;
            }
        }
    }
    if reap_chunks(&worker.store).await {
        worker.hub.notify_queued();
    }
}

/// The reaper's share for work chunks; `true` if chunks became claimable
/// again (or jobs failed), so idle workers should look.
async fn reap_chunks(store: &Store) -> bool {
    match store.reap_expired_chunks().await {
        Ok(reap) => {
            if reap.reclaimed > 0 {
                crate::metrics::work_chunks("reclaimed", reap.reclaimed);
                tracing::info!(
                    chunks = reap.reclaimed,
                    "reclaimed work chunks whose lease expired"
                );
            }
            if reap.failed_jobs > 0 {
                tracing::warn!(
                    jobs = reap.failed_jobs,
                    "failed jobs whose work chunk kept losing its workers"
                );
            }
            reap.reclaimed > 0 || reap.failed_jobs > 0
        }
        Err(e) => {
            tracing::warn!(error = %e, "chunk reap failed");
            false
        }
    }
}
