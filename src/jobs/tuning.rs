//! Tuning jobs: the GA or CMA-ES ([`Tuner`]) one generation at a time, each generation's fitness
//! evaluations fanned out as work chunks that the chunk workers of every
//! process evaluate (`chunks.rs`), each completed generation stored
//! atomically (event, checkpoint, progress, and the chunks deleted) before
//! the next starts.
//!
//! The worker that claimed the job is the generation's coordinator:
//! `Tuner::plan` gives the genomes, split into chunks of `--chunk-genomes` in
//! order; when every chunk's fitness values are in, `Tuner::reduce` completes
//! the generation — the same three parts that `Tuner::step` is in one process,
//! so the result does not depend on how many workers evaluated the chunks.
//!
//! A coordinator that dies mid-generation: the job's lease expires, the
//! reaper requeues it, the next claimer resumes from the last checkpoint,
//! plans the same genomes and publishes the same chunks again; those
//! already done (or still being evaluated by a live worker) are **reused**,
//! not recomputed (their input is the same text; a different chunk size
//! resets them). Either way the values are bit for bit the same.
//!
//! That is what makes a killed server's job resumable with the same answer:
//! the GA state after generation `g` is a plain value, a claim hands back the
//! last stored one, and the GA continued from it gives bit for bit what an
//! uninterrupted run gives (`ga`'s determinism contract). A generation cut
//! short (cancel, shutdown, kill) is discarded, never half-stored.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::keeper::StopReason;
use super::rounds::{Round, wait_round};
use super::{Worker, finish_stopped};
use crate::ga::GenerationStats;
use crate::nav::ControllerConfig;
use crate::scenario::ScenarioSpec;
use crate::store::ChunkState;
use crate::store::{ClaimedJob, NewController};
use crate::tuning::{Tuner, TunerState, Tuning, TuningConfig, from_genome_of};

/// What a tuning job runs (its stored payload).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningPayload {
    /// The training scenarios, resolved at submission.
    pub scenarios: Vec<ScenarioSpec>,
    /// The ids they were named by, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_ids: Option<Vec<String>>,
    /// The GA settings.
    pub config: TuningConfig,
}

/// The progress a tuning job stores after each generation (CMA-ES adds
/// `sigma`, the step size the generation was sampled with).
pub fn progress(stats: &GenerationStats, generations: usize) -> Value {
    with_sigma(
        json!({
            "generation": stats.generation + 1,
            "generations": generations,
            "best_fitness": stats.best_fitness,
            "mean_fitness": stats.mean_fitness,
            "diversity": stats.diversity,
            "evaluations": stats.evaluations,
        }),
        stats,
    )
}

/// `value` with `"sigma"` added when the generation has one (CMA-ES); a
/// GA's objects are unchanged.
fn with_sigma(mut value: Value, stats: &GenerationStats) -> Value {
    if let (Some(sigma), Some(object)) = (stats.sigma, value.as_object_mut()) {
        object.insert("sigma".to_owned(), json!(sigma));
    }
    value
}

/// The `generation` event of a completed generation.
///
/// Three numbers name a generation, each for its own reader: `generation`
/// is the GA's 0-based index (as `found_in_generation` in the result and the
/// GA state), `completed` counts the generations done so far (1-based: the
/// job's `progress.generation` after this event, and this event's SSE `id`,
/// since generation events come first in a job's log), of `generations`.
///
/// A CMA-ES generation's event also has `sigma`.
pub fn generation_event(stats: &GenerationStats, generations: usize) -> Value {
    with_sigma(
        json!({
            "generation": stats.generation,
            "completed": stats.generation + 1,
            "generations": generations,
            "best_fitness": stats.best_fitness,
            "mean_fitness": stats.mean_fitness,
            "diversity": stats.diversity,
            "evaluations": stats.evaluations,
            "best_genome": stats.best_genome,
        }),
        stats,
    )
}

/// Runs a claimed tuning job to one of its ends.
pub(super) async fn run(worker: &Worker, job: ClaimedJob) {
    let id = job.record.id.clone();
    let keeper = worker.keep_lease(&job);
    let flags = keeper.flags();
    let payload: TuningPayload = match serde_json::from_value(job.record.payload.clone()) {
        Ok(p) => p,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("unreadable payload: {e}"))
                .await;
        }
    };
    let mut scenarios = Vec::with_capacity(payload.scenarios.len());
    for (i, spec) in payload.scenarios.iter().enumerate() {
        match spec.build() {
            Ok(s) => scenarios.push(s),
            Err(e) => {
                return worker
                    .fail(&job, &flags, &format!("invalid scenario {i}: {e}"))
                    .await;
            }
        }
    }
    let tuning = match Tuning::new(scenarios, &payload.config) {
        Ok(t) => t,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("invalid configuration: {e}"))
                .await;
        }
    };
    let fresh = tuning.initial_state();
    let mut state: TunerState = match &job.checkpoint {
        None => fresh,
        Some(saved) => match tuning.tuner.state_from_json(saved.clone()) {
            Ok(s) => s,
            Err(e) => {
                return worker
                    .fail(&job, &flags, &format!("unusable checkpoint: {e}"))
                    .await;
            }
        },
    };
    tracing::info!(
        job_id = %id, attempt = job.attempt, from_generation = state.generation(),
        "tuning started"
    );
    let Tuning { tuner, fitness } = tuning;
    let generations = payload.config.generations;
    let chunk_genomes = worker.chunk_genomes.max(1);

    while !tuner.is_finished(&state) {
        if flags.should_stop() {
            break;
        }
        let plan = match tuner.plan(&state) {
            Ok(plan) => plan,
            Err(e) => {
                return worker.fail(&job, &flags, &failed(&tuner, &e)).await;
            }
        };
        let generation = plan.generation();
        let inputs: Vec<Value> = plan
            .genomes()
            .chunks(chunk_genomes)
            .enumerate()
            .map(|(i, genomes)| json!({ "first": i * chunk_genomes, "genomes": genomes }))
            .collect();
        let published = worker
            .write("storing work chunks", &job, &flags, || {
                worker
                    .store
                    .publish_chunks(&id, &job.lease_token, generation as u64, &inputs)
            })
            .await;
        match published {
            Ok(Some(reused)) => {
                if reused > 0 {
                    tracing::info!(job_id = %id, generation, chunks = reused, "reusing chunks already evaluated");
                }
                worker.hub.notify_queued();
            }
            Ok(None) => {
                flags.lease_lost();
                break;
            }
            Err(gave) => {
                return worker
                    .gave_up(&job, &flags, "storing work chunks", gave)
                    .await;
            }
        }
        let chunks = match wait_round(worker, &job, generation as u64, inputs.len(), &flags).await {
            Ok(Round::Done(chunks)) => chunks,
            Ok(Round::Stopped) => break,
            Err(gave) => {
                return worker
                    .gave_up(&job, &flags, "reading work chunks", gave)
                    .await;
            }
        };
        let scores = match scores_of(&chunks, &inputs) {
            Ok(scores) => scores,
            Err(e) => {
                return worker.fail(&job, &flags, &e).await;
            }
        };
        let stats = match tuner.reduce(&mut state, plan, &scores) {
            Ok(stats) => stats,
            Err(e) => {
                return worker.fail(&job, &flags, &failed(&tuner, &e)).await;
            }
        };
        let saved = match serde_json::to_value(&state) {
            Ok(v) => v,
            Err(e) => {
                return worker
                    .fail(
                        &job,
                        &flags,
                        &format!("cannot serialise the tuning state: {e}"),
                    )
                    .await;
            }
        };
        let (event, progress) = (
            generation_event(&stats, generations),
            progress(&stats, generations),
        );
        let stored = worker
            .write("storing the generation", &job, &flags, || {
                worker
                    .store
                    .checkpoint_generation(&id, &job.lease_token, &event, &saved, &progress)
            })
            .await;
        match stored {
            Ok(Some(_)) => {
                worker.hub.notify_changed();
                tracing::info!(
                    job_id = %id, generation = stats.generation, best = stats.best_fitness,
                    "generation stored"
                );
            }
            Ok(None) => flags.lease_lost(),
            Err(gave) => {
                return worker
                    .gave_up(&job, &flags, "storing the generation", gave)
                    .await;
            }
        }
    }

    if !tuner.is_finished(&state) || flags.reason() == Some(StopReason::LeaseLost) {
        return finish_stopped(worker, &job, &flags).await;
    }
    let Some(outcome) = state.outcome() else {
        return worker
            .fail(&job, &flags, "the GA finished without a generation")
            .await;
    };
    let params = match from_genome_of(&outcome.best_genome, fitness.base(), fitness.genes()) {
        Ok(p) => ControllerConfig::GeneticFuzzy(p).params_json(),
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("invalid best genome: {e}"))
                .await;
        }
    };
    let mut result = json!({
        "best_fitness": outcome.best_fitness,
        "found_in_generation": outcome.found_in_generation,
        "generations": outcome.generations,
        "evaluations": outcome.evaluations,
        "best_genome": outcome.best_genome,
    });
    if let (Some(sigma), Some(object)) = (state.sigma(), result.as_object_mut()) {
        // CMA-ES: which algorithm, and the step size it ended with.
        object.insert("algorithm".to_owned(), json!("cmaes"));
        object.insert("sigma".to_owned(), json!(sigma));
    }
    let controller = NewController {
        kind: "genetic_fuzzy".to_owned(),
        params,
        source: json!({ "tuning_job": id }),
        owner: job.record.owner.clone(),
    };
    let completed = worker
        .write("storing the tuning result", &job, &flags, || {
            worker
                .store
                .complete_tuning(&id, &job.lease_token, &result, &controller)
        })
        .await;
    match completed {
        Ok(Some(c)) => tracing::info!(job_id = %id, controller_id = %c.id, "tuning completed"),
        Ok(None) => tracing::warn!(job_id = %id, "tuning lease lost at completion"),
        Err(gave) => {
            worker
                .gave_up(&job, &flags, "storing the tuning result", gave)
                .await
        }
    }
    worker.hub.notify_changed();
}

/// The job's error when the optimiser refuses a state or plan (the GA's
/// message is what it always was).
fn failed(tuner: &Tuner, e: &crate::ga::StepError) -> String {
    match tuner {
        Tuner::Ga(_) => format!("the GA failed: {e}"),
        Tuner::Cmaes(_) => format!("CMA-ES failed: {e}"),
    }
}

/// The fitness of every planned genome, from the chunks' results in index
/// order (each `{"fitness": [...]}` as long as its input's genomes).
fn scores_of(chunks: &[ChunkState], inputs: &[Value]) -> Result<Vec<f64>, String> {
    let mut scores = Vec::new();
    for (chunk, input) in chunks.iter().zip(inputs) {
        let wanted = input["genomes"].as_array().map_or(0, Vec::len);
        let part: Vec<f64> = chunk
            .result
            .as_ref()
            .map(|r| serde_json::from_value(r["fitness"].clone()))
            .transpose()
            .map_err(|e| format!("unreadable result of chunk {}: {e}", chunk.index))?
            .unwrap_or_default();
        if part.len() != wanted {
            return Err(format!(
                "chunk {} holds {} fitness values for {wanted} genomes",
                chunk.index,
                part.len()
            ));
        }
        scores.extend(part);
    }
    Ok(scores)
}
