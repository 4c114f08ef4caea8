//! Comparison jobs: every controller on every scenario with every seed,
//! stored as one table when all runs are done. Each (controller, scenario)
//! cell is a work chunk (`chunks.rs`) that any process's chunk workers
//! evaluate on their rayon pool — the cell's runs and its row, with
//! [`crate::compare::compare_counted`] on that one cell — and the
//! coordinator (the worker holding the job) stores the rows in chunk order,
//! which is `compare`'s controller-major order.
//!
//! The payload is self-contained (scenarios and complete controller
//! parameters resolved at submission), and a cell's row depends only on the
//! cell (its runs are seeded, its shortest path is the scenario's), so the
//! table depends only on the request, not on which workers computed which
//! cells: a job handed back on shutdown, or taken over after a crash, ends
//! with the same rows, reusing the cells already done. A cancel or a
//! shutdown is noticed between cells (a cell is not cut short).

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::keeper::StopReason;
use super::rounds::{Round, wait_round};
use super::{Worker, finish_stopped};
use crate::nav::{ControllerConfig, ControllerSpec};
use crate::scenario::{Scenario, ScenarioSpec};
use crate::store::ClaimedJob;

/// One scenario of a comparison, with the label its rows carry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparedScenario {
    /// The label in the table (its id, its name or `scenario-<i>`).
    pub label: String,
    /// The stored or built-in scenario it came from, if named by id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_id: Option<String>,
    /// The scenario itself.
    pub spec: ScenarioSpec,
}

/// One controller of a comparison, with the label its rows carry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparedController {
    /// The label in the table (its kind or id, `#2`… for repeats).
    pub label: String,
    /// The stored or built-in controller it came from, if named by id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_id: Option<String>,
    /// The controller with complete parameters.
    pub controller: ControllerSpec,
}

/// What a comparison job runs (its stored payload).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonPayload {
    /// The scenarios (table rows within each controller).
    pub scenarios: Vec<ComparedScenario>,
    /// The controllers.
    pub controllers: Vec<ComparedController>,
    /// Noise seeds, one run per seed per cell.
    pub seeds: Vec<u64>,
    /// Step limit of each run.
    pub max_steps: u64,
    /// The planner of every run (absent: the map-less default).
    #[serde(default, skip_serializing_if = "crate::plan::is_none")]
    pub planner: crate::plan::PlannerSpec,
}

/// A payload's labelled scenarios and controllers, built.
pub type Built = (Vec<(String, Scenario)>, Vec<(String, ControllerConfig)>);

/// Builds every scenario and controller of a payload.
pub fn build(payload: &ComparisonPayload) -> Result<Built, String> {
    let scenarios = payload
        .scenarios
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.spec
                .build()
                .map(|b| (s.label.clone(), b))
                .map_err(|e| format!("invalid scenario {i}: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let controllers = payload
        .controllers
        .iter()
        .enumerate()
        .map(|(i, c)| {
            c.controller
                .build()
                .map(|b| (c.label.clone(), b))
                .map_err(|e| format!("invalid controller {i}: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((scenarios, controllers))
}

/// Runs a claimed comparison job to one of its ends: publishes one work
/// chunk per (controller, scenario) cell, controller-major (the table's row
/// order), waits for every cell's row and stores the table.
pub(super) async fn run(worker: &Worker, job: ClaimedJob) {
    let id = job.record.id.clone();
    let keeper = worker.keep_lease(&job);
    let flags = keeper.flags();
    let payload: ComparisonPayload = match serde_json::from_value(job.record.payload.clone()) {
        Ok(p) => p,
        Err(e) => {
            return worker
                .fail(&job, &flags, &format!("unreadable payload: {e}"))
                .await;
        }
    };
    // Built here only to refuse a bad payload before any chunk is written.
    if let Err(e) = build(&payload) {
        return worker.fail(&job, &flags, &e).await;
    }
    tracing::info!(job_id = %id, attempt = job.attempt, "comparison started");
    let inputs: Vec<serde_json::Value> = (0..payload.controllers.len())
        .flat_map(|c| {
            (0..payload.scenarios.len()).map(move |s| json!({ "controller": c, "scenario": s }))
        })
        .collect();
    let published = worker
        .write("storing work chunks", &job, &flags, || {
            worker
                .store
                .publish_chunks(&id, &job.lease_token, 0, &inputs)
        })
        .await;
    match published {
        Ok(Some(_)) => worker.hub.notify_queued(),
        Ok(None) => flags.lease_lost(),
        Err(gave) => {
            return worker
                .gave_up(&job, &flags, "storing work chunks", gave)
                .await;
        }
    }
    let waited = if flags.should_stop() {
        Ok(Round::Stopped)
    } else {
        wait_round(worker, &job, 0, inputs.len(), &flags).await
    };
    let rows: Vec<serde_json::Value> = match waited {
        Ok(Round::Done(chunks)) if flags.reason() != Some(StopReason::LeaseLost) => chunks
            .into_iter()
            .map(|chunk| chunk.result.unwrap_or_default())
            .collect(),
        Ok(_) => return finish_stopped(worker, &job, &flags).await,
        Err(gave) => {
            return worker
                .gave_up(&job, &flags, "reading work chunks", gave)
                .await;
        }
    };
    // The table as stored: `{"results": [row, …]}`, controller-major, each
    // row a `ComparisonRow` as its chunk stored it (a non-finite number, an
    // open world's infinite clearance, as null).
    let table = json!({ "results": rows });
    let completed = worker
        .write("storing the comparison", &job, &flags, || {
            worker.store.complete_round(&id, &job.lease_token, &table)
        })
        .await;
    match completed {
        Ok(true) => tracing::info!(job_id = %id, rows = rows_len(&table), "comparison completed"),
        Ok(false) => tracing::warn!(job_id = %id, "comparison lease lost at completion"),
        Err(gave) => {
            worker
                .gave_up(&job, &flags, "storing the comparison", gave)
                .await
        }
    }
    worker.hub.notify_changed();
}

fn rows_len(table: &serde_json::Value) -> usize {
    table["results"].as_array().map_or(0, Vec::len)
}
