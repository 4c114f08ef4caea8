//! Fan-out: one job's round of work (a tuning generation's fitness
//! evaluations, a comparison's cells) as claimable work chunks that the
//! chunk workers of every process on the database evaluate together.
//!
//! * The **coordinator** is the worker that claimed the job (`tuning.rs`,
//!   `comparison.rs`). For each round it writes the chunks
//!   ([`Store::publish_chunks`](crate::store::Store::publish_chunks), under
//!   the job's lease), wakes the chunk workers ([`Hub::notify_queued`](super::Hub::notify_queued),
//!   a `NOTIFY` on PostgreSQL), waits for every chunk to be done
//!   (`rounds.rs`: woken by the hub when a chunk is stored, polling
//!   every [`POLL`](super::POLL) as a fallback), and reduces. It evaluates
//!   nothing itself: its process's chunk workers do, like everyone else's.
//! * A **chunk worker** ([`chunk_loop`], `Limits::chunk_workers` of them per
//!   process) claims any pending chunk of any job, evaluates it on the
//!   process's rayon pool while heartbeating the chunk's lease (and
//!   stopping if the lease is lost or the job is cancelled), and stores the
//!   result under the chunk's lease token.
//!
//! Why the result cannot depend on the fan-out: a chunk's result is a pure
//! function of its input and the job's payload (a genome's fitness is
//! deterministic, a comparison cell's runs are seeded), the coordinator
//! puts results back by chunk index, and the reduce is the same code as a
//! single process's `Ga::step`. A chunk evaluated twice (its first worker
//! presumed dead) gives the same bits twice, and only one result lands.
//!
//! Tuning chunk: input `{"first": i, "genomes": [[…], …]}` (the plan's
//! genomes `i..i+n`), result `{"fitness": […]}`. Comparison chunk: input
//! `{"controller": c, "scenario": s}` (one cell), result the cell's row.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde_json::{Value, json};
use tokio::sync::broadcast;

use super::keeper::next_cancel;
use super::retry::{self, LeaseClock};
use super::{IDLE_POLL, Worker};
use crate::compare::compare_planned;
use crate::ga::evaluate;
use crate::scenario::ScenarioSpec;
use crate::store::{ChunkKey, ClaimedChunk, JobKind, LeaseToken};
use crate::tuning::{NavigationFitness, Tuning};

/// What a chunk worker keeps between chunks of one job: the built fitness
/// (scenarios parsed, worlds built) or comparison, and the flag its
/// evaluations poll.
enum Evaluator {
    Tuning {
        fitness: Box<NavigationFitness>,
        stop: Arc<AtomicBool>,
    },
    Comparison(
        super::comparison::Built,
        Vec<u64>,
        u64,
        crate::plan::PlannerSpec,
    ),
}

/// Builds what evaluates chunks of a job with `payload`.
fn evaluator(kind: JobKind, payload: &Value) -> Result<Evaluator, String> {
    match kind {
        JobKind::Tuning => {
            let payload: super::TuningPayload = serde_json::from_value(payload.clone())
                .map_err(|e| format!("unreadable payload: {e}"))?;
            let scenarios = payload
                .scenarios
                .iter()
                .map(ScenarioSpec::build)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| format!("invalid scenario: {e}"))?;
            let tuning = Tuning::new(scenarios, &payload.config)
                .map_err(|e| format!("invalid configuration: {e}"))?;
            let stop = Arc::new(AtomicBool::new(false));
            Ok(Evaluator::Tuning {
                fitness: Box::new(tuning.fitness.with_cancel(Arc::clone(&stop))),
                stop,
            })
        }
        JobKind::Comparison => {
            let payload: super::ComparisonPayload = serde_json::from_value(payload.clone())
                .map_err(|e| format!("unreadable payload: {e}"))?;
            let built = super::comparison::build(&payload)?;
            Ok(Evaluator::Comparison(
                built,
                payload.seeds,
                payload.max_steps,
                payload.planner,
            ))
        }
        JobKind::Episode => Err("episodes are not fanned out".to_owned()),
    }
}

/// Evaluates one chunk on `pool`: its result, or `None` if `stop` was
/// raised meanwhile (the partial work is discarded). Counts the steps and
/// evaluations it did.
fn evaluate_chunk(
    evaluator: &Evaluator,
    input: &Value,
    pool: &rayon::ThreadPool,
    stop: &AtomicBool,
) -> Result<Option<Value>, String> {
    match evaluator {
        Evaluator::Tuning { fitness, .. } => {
            let genomes: Vec<Vec<f64>> = serde_json::from_value(input["genomes"].clone())
                .map_err(|e| format!("unreadable chunk input: {e}"))?;
            let before = fitness.steps_simulated();
            let scores = evaluate(&genomes, &**fitness, pool, stop);
            crate::metrics::simulated_steps("tuning", fitness.steps_simulated() - before);
            Ok(scores.map(|scores| {
                crate::metrics::tuning_evaluations(scores.len() as u64);
                json!({ "fitness": scores })
            }))
        }
        Evaluator::Comparison(built, seeds, max_steps, planner) => {
            let (scenarios, controllers) = built;
            let index = |field: &str, len: usize| {
                input[field]
                    .as_u64()
                    .and_then(|i| usize::try_from(i).ok())
                    .filter(|&i| i < len)
                    .ok_or_else(|| format!("chunk input has no valid {field}: {input}"))
            };
            let c = index("controller", controllers.len())?;
            let s = index("scenario", scenarios.len())?;
            if stop.load(Ordering::Acquire) {
                return Ok(None);
            }
            let (rows, steps) = compare_planned(
                std::slice::from_ref(&scenarios[s]),
                std::slice::from_ref(&controllers[c]),
                planner,
                seeds,
                *max_steps,
                pool,
            );
            crate::metrics::simulated_steps("comparison", steps);
            let row = rows.into_iter().next().ok_or("a cell gave no row")?;
            serde_json::to_value(row)
                .map(Some)
                .map_err(|e| format!("cannot serialise the row: {e}"))
        }
    }
}

/// Claims and evaluates chunks until shutdown.
pub(super) async fn chunk_loop(worker: Worker) {
    let mut cached: Option<(String, Arc<Evaluator>)> = None;
    while !worker.shutdown.is_cancelled() {
        match worker.store.claim_chunk(&worker.name, worker.lease).await {
            Ok(Some(chunk)) => {
                crate::metrics::work_chunks("claimed", 1);
                let evaluator = match &cached {
                    Some((job, built)) if *job == chunk.key.job_id => Ok(Arc::clone(built)),
                    _ => evaluator(chunk.job_kind, &chunk.payload).map(Arc::new),
                };
                match evaluator {
                    Ok(built) => {
                        cached = Some((chunk.key.job_id.clone(), Arc::clone(&built)));
                        run_chunk(&worker, chunk, built).await;
                    }
                    Err(e) => {
                        // The coordinator builds the same payload first and
                        // fails the job; hand the chunk back meanwhile.
                        tracing::warn!(job_id = %chunk.key.job_id, error = %e, "cannot evaluate chunk");
                        release(&worker, &chunk.key, &chunk.lease_token, true).await;
                        sleep_or_shutdown(&worker, IDLE_POLL).await;
                    }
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
                tracing::warn!(worker = %worker.name, error = %e, "chunk claim failed");
                sleep_or_shutdown(&worker, IDLE_POLL).await;
            }
        }
    }
}

async fn sleep_or_shutdown(worker: &Worker, period: Duration) {
    tokio::select! {
        _ = worker.shutdown.cancelled() => {}
        _ = tokio::time::sleep(period) => {}
    }
}

/// Why a chunk's evaluation stopped early.
#[derive(Clone, Copy, PartialEq, Eq)]
enum ChunkStop {
    Shutdown,
    Lost,
}

/// Evaluates a claimed chunk while heartbeating it, and stores the result.
async fn run_chunk(worker: &Worker, chunk: ClaimedChunk, evaluator: Arc<Evaluator>) {
    let ClaimedChunk {
        key,
        lease_token,
        input,
        attempt,
        ..
    } = chunk;
    // At info, like episodes' "started"/"completed": what an operator (and
    // the multi-host test) reads to see which worker held which chunk.
    tracing::info!(job_id = %key.job_id, round = key.round, chunk = key.index, attempt, "chunk claimed");
    let stop = match &*evaluator {
        Evaluator::Tuning { stop, .. } => Arc::clone(stop),
        Evaluator::Comparison(..) => Arc::new(AtomicBool::new(false)),
    };
    stop.store(false, Ordering::Release);
    let lease = Arc::new(LeaseClock::new(worker.lease));
    let beat = tokio::spawn(keep_chunk(
        worker.clone(),
        key.clone(),
        lease_token.clone(),
        Arc::clone(&stop),
        Arc::clone(&lease),
    ));
    let (pool, flag) = (Arc::clone(&worker.pool), Arc::clone(&stop));
    let computed =
        tokio::task::spawn_blocking(move || evaluate_chunk(&evaluator, &input, &pool, &flag)).await;
    // The heartbeat task says why it raised `stop`, if it did.
    beat.abort();
    let why = match beat.await {
        Ok(why) => why,
        Err(_) if worker.shutdown.is_cancelled() => Some(ChunkStop::Shutdown),
        Err(_) => None,
    };
    match (computed, why) {
        (Ok(Ok(Some(result))), None | Some(ChunkStop::Shutdown)) => {
            // Retried through a blip; a chunk whose lease was taken
            // meanwhile matches nothing (its token), and is done by another.
            let stored = retry::write(
                "storing a chunk",
                &key.job_id,
                &lease,
                &|| false,
                retry::RETRY_BUDGET,
                &worker.shutdown,
                || {
                    worker
                        .store
                        .complete_chunk(&key, &lease_token, &result, &worker.name)
                },
            )
            .await;
            match stored {
                Ok(true) => {
                    crate::metrics::work_chunks("completed", 1);
                    tracing::info!(job_id = %key.job_id, round = key.round, chunk = key.index, "chunk completed");
                    worker.hub.notify_changed();
                }
                Ok(false) => {
                    tracing::info!(job_id = %key.job_id, round = key.round, chunk = key.index, "chunk lease lost at completion")
                }
                Err(e) => {
                    // Claimed again once its lease expires.
                    tracing::warn!(job_id = %key.job_id, error = ?e, "storing a chunk failed")
                }
            }
        }
        (Ok(Ok(_)), Some(ChunkStop::Lost)) => {
            tracing::info!(job_id = %key.job_id, round = key.round, chunk = key.index, "chunk lease lost or job stopped");
            // Still ours if the job was cancelled: hand it back (the reaper
            // drops it with the job); a reaped lease matches nothing.
            release(worker, &key, &lease_token, false).await;
        }
        (Ok(Ok(None)), _) => release(worker, &key, &lease_token, false).await,
        (Ok(Err(e)), _) => {
            tracing::error!(job_id = %key.job_id, round = key.round, chunk = key.index, error = %e, "chunk failed");
            release(worker, &key, &lease_token, true).await;
            sleep_or_shutdown(worker, IDLE_POLL).await;
        }
        (Err(e), _) => {
            tracing::error!(job_id = %key.job_id, round = key.round, chunk = key.index, error = %e, "chunk panicked");
            release(worker, &key, &lease_token, true).await;
            sleep_or_shutdown(worker, IDLE_POLL).await;
        }
    }
}

/// Hands a chunk back for another worker (a shutdown, a failure).
async fn release(worker: &Worker, key: &ChunkKey, token: &LeaseToken, failed: bool) {
    match worker.store.release_chunk(key, token, failed).await {
        Ok(true) => {
            crate::metrics::work_chunks("released", 1);
            worker.hub.notify_queued();
        }
        Ok(false) => {}
        Err(e) => tracing::warn!(job_id = %key.job_id, error = %e, "releasing a chunk failed"),
    }
}

/// Heartbeats a chunk every third of the lease (and at once when a cancel
/// for its job is announced) until aborted; raises `stop` and returns why
/// when the lease is lost, the job stops, or the process shuts down.
async fn keep_chunk(
    worker: Worker,
    key: ChunkKey,
    token: LeaseToken,
    stop: Arc<AtomicBool>,
    lease: Arc<LeaseClock>,
) -> Option<ChunkStop> {
    let period = (worker.lease / 3).max(Duration::from_millis(50));
    let mut cancels = Some(worker.hub.subscribe_cancels());
    let mut tick = tokio::time::interval(period);
    tick.tick().await;
    loop {
        tokio::select! {
            _ = worker.shutdown.cancelled() => {
                stop.store(true, Ordering::Release);
                return Some(ChunkStop::Shutdown);
            }
            _ = tick.tick() => {}
            // A cancel for this chunk's job (or missed messages): heartbeat
            // now, and the store says whether the job still wants it.
            got = next_cancel(&mut cancels) => match got {
                Ok(id) if *id != *key.job_id => continue,
                Err(broadcast::error::RecvError::Closed) => {
                    cancels = None;
                    continue;
                }
                _ => {}
            },
        }
        let sent = tokio::time::Instant::now();
        let beat = worker.store.heartbeat_chunk(&key, &token, worker.lease);
        match retry::heartbeat_within(worker.lease, beat).await {
            Ok(true) => lease.renewed(sent),
            Ok(false) => {
                stop.store(true, Ordering::Release);
                return Some(ChunkStop::Lost);
            }
            Err(e) => {
                retry::count(&e);
                tracing::warn!(job_id = %key.job_id, error = %e, "chunk heartbeat failed")
            }
        }
    }
}
