//! Episode jobs: simulate one episode on a blocking thread, storing its
//! trajectory in chunks as it runs (so live streams can follow it), then its
//! outcome and metrics.
//!
//! The payload is self-contained — the full scenario and the complete
//! controller parameters, resolved when the episode was submitted — so a
//! re-run after a crash simulates exactly the same episode (the trajectory
//! depends only on scenario, controller and seed) and its chunks are the
//! same bytes.
//!
//! # The stored-samples cap
//!
//! A server stores at most `Limits::max_stored_samples` samples of one
//! episode. The stride is decided at admission ([`stored_stride`], from the
//! step limit and the cap) and kept in the payload (`stored_every`): the
//! recorder stores samples 0, k, 2k, … of the run and always its last one,
//! so the stored path ends where the robot ended. The outcome and metrics
//! are those of the full run. Chunk boundaries count stored samples, so
//! stored sample `n` is still in chunk `n / CHUNK_SAMPLES`. With a stride of
//! 1 (every episode of at most `cap − 1` steps) nothing changes: every
//! sample is stored, and the payload is serialized as before.

use std::borrow::Cow;
use std::ops::ControlFlow;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::json;
use tokio::sync::mpsc;

use super::keeper::StopReason;
use super::{Worker, finish_stopped};
use crate::nav::ControllerSpec;
use crate::scenario::ScenarioSpec;
use crate::sim::{EpisodeReport, ObserveFn, Sample};
use crate::store::{ClaimedJob, codec};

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
    /// The recorder stores every `stored_every`-th sample and the last one
    /// (see [`stored_stride`]); 1, the default, stores all of them and is
    /// not serialized, so uncapped payloads are the bytes they always were.
    #[serde(default = "every_sample", skip_serializing_if = "is_every_sample")]
    pub stored_every: u64,
    /// The planner (`crate::plan`); the map-less default is not serialized,
    /// so payloads without one are the bytes they always were.
    #[serde(default, skip_serializing_if = "crate::plan::is_none")]
    pub planner: crate::plan::PlannerSpec,
}

fn every_sample() -> u64 {
    1
}

fn is_every_sample(every: &u64) -> bool {
    *every == 1
}

/// The stride that keeps an episode of `max_steps` steps within `cap`
/// stored samples (`cap` below 2 is read as 2).
///
/// A run of `max_steps` steps makes at most `max_steps + 1` samples (one per
/// cycle, the initial state included). When they fit, the stride is 1 and
/// every sample is stored. Otherwise it is `ceil((max_steps + 1) / (cap −
/// 1))`: samples 0, k, 2k, … are then at most `cap − 1`, and with the last
/// sample at most `cap` in all.
pub fn stored_stride(max_steps: u64, cap: u64) -> u64 {
    let samples = max_steps.saturating_add(1);
    let cap = cap.max(2);
    if samples <= cap {
        1
    } else {
        samples.div_ceil(cap - 1)
    }
}

/// Picks the samples to store: indices 0, k, 2k, … as they come, and
/// remembers the latest sample it did not keep so the run's last sample can
/// be stored after it ends. A plan (`Sample::plan`, a global planner's
/// path) made on a skipped cycle rides on the next stored sample — the
/// latest plan when several were skipped — so a decimated trajectory still
/// shows every path the robot followed from then on.
#[derive(Debug)]
pub(crate) struct Decimator {
    every: u64,
    next: u64,
    unkept_last: Option<Sample>,
    unkept_plan: Option<crate::plan::PlanEvent>,
}

impl Decimator {
    pub(crate) fn new(every: u64) -> Self {
        Decimator {
            every: every.max(1),
            next: 0,
            unkept_last: None,
            unkept_plan: None,
        }
    }

    /// The sample to store for this cycle (the next one of the run), if any.
    pub(crate) fn keep<'a>(&mut self, sample: &'a Sample) -> Option<Cow<'a, Sample>> {
        let index = self.next;
        self.next += 1;
        if index.is_multiple_of(self.every) {
            self.unkept_last = None;
            Some(self.with_unkept_plan(Cow::Borrowed(sample)))
        } else {
            if sample.plan.is_some() {
                self.unkept_plan.clone_from(&sample.plan);
            }
            self.unkept_last = Some(sample.clone());
            None
        }
    }

    fn with_unkept_plan<'a>(&mut self, sample: Cow<'a, Sample>) -> Cow<'a, Sample> {
        match self.unkept_plan.take() {
            Some(plan) if sample.plan.is_none() => {
                let mut owned = sample.into_owned();
                owned.plan = Some(plan);
                Cow::Owned(owned)
            }
            _ => sample,
        }
    }

    /// The run's last sample, if [`Decimator::keep`] did not store it.
    pub(crate) fn take_unkept_last(&mut self) -> Option<Sample> {
        let last = self.unkept_last.take()?;
        Some(self.with_unkept_plan(Cow::Owned(last)).into_owned())
    }
}

/// What a completed episode stores as its result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// How it ended.
    pub outcome: Option<crate::sim::Outcome>,
    /// Its metrics.
    pub metrics: crate::sim::Metrics,
    /// Samples stored in its trajectory (fewer than simulated when the
    /// payload's `stored_every` is above 1).
    pub samples: u64,
}

/// One encoded chunk ([`codec::encode`]) on its way from the simulation to
/// the store.
struct ChunkBytes {
    bytes: Vec<u8>,
    samples: u32,
}

/// Runs a claimed episode job to one of its ends.
pub(super) async fn run(worker: &Worker, job: ClaimedJob) {
    let id = job.record.id.clone();
    let keeper = worker.keep_lease(&job);
    let flags = keeper.flags();
    let payload: EpisodePayload = match serde_json::from_value(job.record.payload.clone()) {
        Ok(p) => p,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("unreadable payload: {e}"))
                .await;
        }
    };
    let scenario = match payload.scenario.build() {
        Ok(s) => s,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("invalid scenario: {e}"))
                .await;
        }
    };
    let controller = match payload.controller.build() {
        Ok(c) => c,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("invalid controller: {e}"))
                .await;
        }
    };
    tracing::info!(job_id = %id, attempt = job.attempt, "episode started");

    let (tx, mut rx) = mpsc::channel::<ChunkBytes>(4);
    let stop = Arc::clone(&flags.stop);
    let (seed, max_steps, planner) = (payload.seed, payload.max_steps, payload.planner);
    let mut decimator = Decimator::new(payload.stored_every);
    let simulation = tokio::task::spawn_blocking(move || -> (EpisodeReport, u64) {
        let mut controller = controller.instantiate();
        // Encoded here, on the simulation's blocking thread.
        let chunk_of = |buffer: &mut Vec<Sample>| ChunkBytes {
            bytes: codec::encode(buffer),
            samples: std::mem::take(buffer).len() as u32,
        };
        let mut buffer: Vec<Sample> = Vec::with_capacity(CHUNK_SAMPLES);
        let mut total = 0u64;
        let mut observer = ObserveFn(|sample: &Sample| {
            if let Some(kept) = decimator.keep(sample) {
                buffer.push(kept.into_owned());
                total += 1;
            }
            if buffer.len() == CHUNK_SAMPLES {
                let chunk = chunk_of(&mut buffer);
                buffer.reserve(CHUNK_SAMPLES);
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
        let mut report = crate::sim::run_planned_episode(
            &scenario,
            controller.as_mut(),
            &planner,
            seed,
            max_steps,
            &mut observer,
        );
        if !planner.is_none() {
            report = report.with_path_efficiency(&scenario);
        }
        // The stored path ends where the robot ended. The buffer holds
        // fewer than CHUNK_SAMPLES here (a full one was sent), so the last
        // chunk stays within CHUNK_SAMPLES.
        if let Some(last) = decimator.take_unkept_last() {
            buffer.push(last);
            total += 1;
        }
        if !buffer.is_empty() {
            let _ = tx.blocking_send(chunk_of(&mut buffer));
        }
        (report, total)
    });

    let mut seq = 0i64;
    let mut store_failed = None;
    while let Some(chunk) = rx.recv().await {
        if store_failed.is_some() || flags.reason() == Some(StopReason::LeaseLost) {
            continue; // drain so the simulation can finish
        }
        // A dropped connection or a restart is retried while the lease
        // holds; the simulation waits meanwhile (the channel is bounded).
        let appended = worker
            .write("storing the trajectory", &job, &flags, || {
                worker.store.append_trajectory_chunk(
                    &id,
                    &job.lease_token,
                    job.attempt,
                    seq,
                    chunk.samples,
                    &chunk.bytes,
                )
            })
            .await;
        match appended {
            Ok(true) => {
                seq += 1;
                worker.hub.notify_changed();
            }
            Ok(false) => flags.lease_lost(),
            Err(gave) => {
                flags.stop.store(true, std::sync::atomic::Ordering::Release); // stop the simulation
                store_failed = Some(gave);
            }
        }
    }
    let joined = simulation.await;
    if let Some(gave) = store_failed {
        return worker
            .gave_up(&job, &flags, "storing the trajectory", gave)
            .await;
    }
    let (report, samples) = match joined {
        Ok(done) => done,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("the simulation panicked: {e}"))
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
            let completed = worker
                .write("storing the result", &job, &flags, || {
                    worker.store.complete(&id, &job.lease_token, &result)
                })
                .await;
            match completed {
                Ok(true) => {
                    tracing::info!(job_id = %id, outcome = outcome.as_str(), "episode completed")
                }
                Ok(false) => tracing::warn!(job_id = %id, "episode lease lost at completion"),
                Err(gave) => {
                    worker
                        .gave_up(&job, &flags, "storing the result", gave)
                        .await
                }
            }
            worker.hub.notify_changed();
        }
        (None, _) => finish_stopped(worker, &job, &flags).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stride_is_one_while_every_sample_fits() {
        assert_eq!(stored_stride(30_000, 100_000), 1, "the default episode");
        assert_eq!(stored_stride(99_999, 100_000), 1, "100 000 samples fit");
        assert_eq!(stored_stride(100_000, 100_000), 2, "100 001 do not");
        assert_eq!(stored_stride(0, 2), 1);
        assert_eq!(stored_stride(1, 2), 1);
        assert_eq!(stored_stride(2, 2), 3);
        assert_eq!(
            stored_stride(5, 0),
            stored_stride(5, 2),
            "caps below 2 are 2"
        );
        assert_eq!(stored_stride(1_000_000, 100_000), 11);
        assert_eq!(stored_stride(50_000, 1_000), 51);
        assert_eq!(stored_stride(u64::MAX, 2), u64::MAX);
    }

    /// The samples kept of a run of `samples` with stride `every`: 0, k,
    /// 2k, … and the last.
    fn kept(samples: u64, every: u64) -> u64 {
        let multiples = (samples - 1) / every + 1;
        multiples + u64::from(!(samples - 1).is_multiple_of(every))
    }

    #[test]
    fn the_stored_samples_never_exceed_the_cap() {
        for cap in [2, 3, 4, 7, 10, 255, 256, 257, 1_000] {
            for max_steps in (0..3_000).chain([9_999, 50_000, 999_999, 1_000_000]) {
                let every = stored_stride(max_steps, cap);
                // Any run ends at or before the step limit.
                for samples in [1, 2, max_steps / 2 + 1, max_steps, max_steps + 1] {
                    let samples = samples.max(1);
                    assert!(
                        kept(samples, every) <= cap,
                        "cap {cap}, max_steps {max_steps}, {samples} samples, stride {every}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_decimator_keeps_every_kth_sample_and_the_last() {
        let spec = crate::builtin::builtin("u").expect("built-in");
        let scenario = spec.build().expect("valid");
        let mut controller = crate::nav::ControllerConfig::default().instantiate();
        let mut all: Vec<Sample> = Vec::new();
        crate::sim::run_episode(&scenario, controller.as_mut(), 1, 2_000, &mut all);
        assert!(all.len() > 100);
        for every in [1, 2, 7, 10, all.len() as u64 - 1, all.len() as u64, 5_000] {
            let mut decimator = Decimator::new(every);
            let mut stored: Vec<Sample> = all
                .iter()
                .filter_map(|s| decimator.keep(s))
                .map(Cow::into_owned)
                .collect();
            stored.extend(decimator.take_unkept_last());
            let mut expected: Vec<Sample> = all.iter().step_by(every as usize).cloned().collect();
            if !(all.len() as u64 - 1).is_multiple_of(every) {
                expected.push(all.last().unwrap().clone());
            }
            assert_eq!(stored, expected, "stride {every}");
            assert_eq!(
                stored.last(),
                all.last(),
                "stride {every}: ends where the run ended"
            );
            assert_eq!(stored.len() as u64, kept(all.len() as u64, every));
        }
    }

    #[test]
    fn a_plan_made_on_a_skipped_cycle_rides_on_the_next_stored_sample() {
        // A wall the known map lacks: the start plan, then replans.
        let spec: ScenarioSpec = serde_json::from_value(json!({
            "world": {"obstacles": [{"type": "segment", "from": [-1.5, 2], "to": [1.5, 2]}]},
            "known_world": {"obstacles": []},
            "start": {"x": 0, "y": 0, "theta": std::f64::consts::FRAC_PI_2},
            "goal": {"x": 0, "y": 4}
        }))
        .unwrap();
        let scenario = spec.build().expect("valid");
        let mut controller = crate::nav::ControllerConfig::default().instantiate();
        let mut all: Vec<Sample> = Vec::new();
        let planner = crate::plan::PlannerSpec::from_kind("global").unwrap();
        crate::sim::run_planned_episode(
            &scenario,
            controller.as_mut(),
            &planner,
            1,
            20_000,
            &mut all,
        );
        let plans = |samples: &[Sample]| -> Vec<crate::plan::PlanEvent> {
            samples.iter().filter_map(|s| s.plan.clone()).collect()
        };
        let made = plans(&all);
        assert!(made.len() >= 2, "the unmapped wall forces a replan");
        let skipped = all
            .iter()
            .enumerate()
            .filter(|(i, s)| s.plan.is_some() && !(*i as u64).is_multiple_of(7))
            .count();
        assert!(
            skipped > 0,
            "some plan falls on a skipped cycle at stride 7"
        );
        // Plans are at least min_replan_interval (20 cycles) apart, so at a
        // stride of 7 each one rides on its own stored sample.
        let mut decimator = Decimator::new(7);
        let mut stored: Vec<Sample> = all
            .iter()
            .filter_map(|s| decimator.keep(s))
            .map(Cow::into_owned)
            .collect();
        stored.extend(decimator.take_unkept_last());
        assert_eq!(plans(&stored), made);
        assert_eq!(stored.len() as u64, kept(all.len() as u64, 7));
    }

    #[test]
    fn a_stride_of_one_is_not_serialized_and_old_payloads_read_as_one() {
        let payload = EpisodePayload {
            scenario: crate::builtin::builtin("u").expect("built-in"),
            scenario_id: Some("u".into()),
            controller: crate::nav::ControllerConfig::default().to_spec(),
            controller_id: None,
            seed: 3,
            max_steps: 30_000,
            stored_every: 1,
            planner: crate::plan::PlannerSpec::None,
        };
        let value = serde_json::to_value(&payload).unwrap();
        assert!(value.get("stored_every").is_none());
        assert!(value.get("planner").is_none(), "no planner, no field");
        let back: EpisodePayload = serde_json::from_value(value.clone()).unwrap();
        assert_eq!(back.stored_every, 1);
        let capped = EpisodePayload {
            stored_every: 11,
            ..payload
        };
        let value = serde_json::to_value(&capped).unwrap();
        assert_eq!(value["stored_every"], 11);
        let back: EpisodePayload = serde_json::from_value(value).unwrap();
        assert_eq!(back.stored_every, 11);
    }
}
