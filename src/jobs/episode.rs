//! Episode jobs: simulate one episode on a blocking thread, storing its
//! trajectory in chunks as it runs (so live streams can follow it), then its
//! outcome and metrics.
//!
//! The payload is self-contained — the full scenario and the complete
//! controller parameters, resolved when the episode was submitted — so a
//! re-run after a crash simulates exactly the same episode (the trajectory
//! depends only on scenario, controller and seed) and its chunks are the
//! same bytes.

use std::ops::ControlFlow;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::json;
use tokio::sync::mpsc;

use super::keeper::StopReason;
use super::{Worker, finish_stopped};
use crate::nav::ControllerSpec;
use crate::scenario::ScenarioSpec;
use crate::sim::{EpisodeReport, ObserveFn, Sample, run_episode};
use crate::store::ClaimedJob;

/// Samples per stored trajectory chunk. Every chunk but an attempt's last
/// holds exactly this many, so sample `n` is in chunk `n / CHUNK_SAMPLES`.
pub const CHUNK_SAMPLES: usize = 256;

/// What an episode job runs (its stored payload).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodePayload {
    /// The scenario, resolved at submission.
    pub scenario: ScenarioSpec,
    /// The stored or built-in scenario it came from, if named by id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_id: Option<String>,
    /// The controller with complete parameters.
    pub controller: ControllerSpec,
    /// The stored or built-in controller it came from, if named by id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_id: Option<String>,
    /// Noise seed.
    pub seed: u64,
    /// Step limit.
    pub max_steps: u64,
}

/// What a completed episode stores as its result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// How it ended.
    pub outcome: Option<crate::sim::Outcome>,
    /// Its metrics.
    pub metrics: crate::sim::Metrics,
    /// Samples in its trajectory.
    pub samples: u64,
}

/// One NDJSON chunk on its way from the simulation to the store.
struct ChunkBytes {
    bytes: Vec<u8>,
    samples: u32,
}

/// Runs a claimed episode job to one of its ends.
pub(super) async fn run(worker: &Worker, job: ClaimedJob) {
    let id = job.record.id.clone();
    let payload: EpisodePayload = match serde_json::from_value(job.record.payload.clone()) {
        Ok(p) => p,
        Err(e) => return worker.fail(&job, &format!("unreadable payload: {e}")).await,
    };
    let scenario = match payload.scenario.build() {
        Ok(s) => s,
        Err(e) => return worker.fail(&job, &format!("invalid scenario: {e}")).await,
    };
    let controller = match payload.controller.build() {
        Ok(c) => c,
        Err(e) => return worker.fail(&job, &format!("invalid controller: {e}")).await,
    };
    tracing::info!(job_id = %id, attempt = job.attempt, "episode started");
    let keeper = worker.keep_lease(&job);
    let flags = keeper.flags();

    let (tx, mut rx) = mpsc::channel::<ChunkBytes>(4);
    let stop = Arc::clone(&flags.stop);
    let (seed, max_steps) = (payload.seed, payload.max_steps);
    let simulation = tokio::task::spawn_blocking(move || -> (EpisodeReport, u64) {
        let mut controller = controller.instantiate();
        let mut buffer = Vec::with_capacity(CHUNK_SAMPLES * 400);
        let mut in_buffer = 0u32;
        let mut total = 0u64;
        let mut observer = ObserveFn(|sample: &Sample| {
            // Serialising a Sample (numbers and enums) cannot fail.
            let _ = serde_json::to_writer(&mut buffer, sample);
            buffer.push(b'\n');
            in_buffer += 1;
            total += 1;
            if in_buffer as usize == CHUNK_SAMPLES {
                let chunk = ChunkBytes {
                    bytes: std::mem::take(&mut buffer),
                    samples: std::mem::take(&mut in_buffer),
                };
                if tx.blocking_send(chunk).is_err() {
                    return ControlFlow::Break(());
                }
            }
            if stop.load(std::sync::atomic::Ordering::Acquire) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        let report = run_episode(
            &scenario,
            controller.as_mut(),
            seed,
            max_steps,
            &mut observer,
        );
        if in_buffer > 0 {
            let _ = tx.blocking_send(ChunkBytes {
                bytes: buffer,
                samples: in_buffer,
            });
        }
        (report, total)
    });

    let mut seq = 0i64;
    let mut store_failed = None;
    while let Some(chunk) = rx.recv().await {
        if store_failed.is_some() || flags.reason() == Some(StopReason::LeaseLost) {
            continue; // drain so the simulation can finish
        }
        match worker
            .store
            .append_trajectory_chunk(
                &id,
                &job.lease_token,
                job.attempt,
                seq,
                chunk.samples,
                &chunk.bytes,
            )
            .await
        {
            Ok(true) => {
                seq += 1;
                worker.hub.notify_changed();
            }
            Ok(false) => flags.lease_lost(),
            Err(e) => {
                flags.lease_lost(); // stop the simulation; the job fails below
                store_failed = Some(e);
            }
        }
    }
    let joined = simulation.await;
    keeper.stop();
    if let Some(e) = store_failed {
        return worker
            .fail(&job, &format!("storing the trajectory failed: {e}"))
            .await;
    }
    let (report, samples) = match joined {
        Ok(done) => done,
        Err(e) => {
            return worker
                .fail(&job, &format!("the simulation panicked: {e}"))
                .await;
        }
    };
    crate::metrics::simulated_steps("episode", report.metrics.steps);
    match (report.outcome, flags.reason()) {
        (_, Some(StopReason::LeaseLost)) => {
            tracing::warn!(job_id = %id, "episode lease lost; leaving it to its new owner");
        }
        (Some(outcome), _) => {
            let result = serde_json::to_value(EpisodeResult {
                outcome: Some(outcome),
                metrics: report.metrics,
                samples,
            })
            .unwrap_or_else(|_| json!({}));
            match worker.store.complete(&id, &job.lease_token, &result).await {
                Ok(true) => {
                    tracing::info!(job_id = %id, outcome = outcome.as_str(), "episode completed")
                }
                Ok(false) => tracing::warn!(job_id = %id, "episode lease lost at completion"),
                Err(e) => tracing::error!(job_id = %id, error = %e, "storing the result failed"),
            }
            worker.hub.notify_changed();
        }
        (None, reason) => finish_stopped(worker, &job, reason).await,
    }
}
