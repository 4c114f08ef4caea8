//! Comparison jobs: every controller on every scenario with every seed, on
//! the shared rayon pool, stored as one table when all runs are done.
//!
//! The payload is self-contained (scenarios and complete controller
//! parameters resolved at submission), and [`crate::compare::compare`] is
//! deterministic on any thread count, so the table depends only on the
//! request: a job handed back on shutdown, or re-run after a crash, ends
//! with the same rows. Nothing is checkpointed; the work is split by
//! scenario only so that a cancel or a shutdown is noticed between
//! scenarios instead of after the whole table.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::keeper::StopReason;
use super::{Worker, finish_stopped};
use crate::compare::{ComparisonRow, compare_planned};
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

/// The table as stored: `{"results": [row, …]}`, controller-major. A
/// non-finite number (an open world's infinite clearance) is stored as null.
pub fn result_json(rows: &[ComparisonRow]) -> serde_json::Value {
    json!({ "results": rows })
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

/// Runs a claimed comparison job to one of its ends.
pub(super) async fn run(worker: &Worker, job: ClaimedJob) {
    let id = job.record.id.clone();
    let payload: ComparisonPayload = match serde_json::from_value(job.record.payload.clone()) {
        Ok(p) => p,
        Err(e) => return worker.fail(&job, &format!("unreadable payload: {e}")).await,
    };
    let (scenarios, controllers) = match build(&payload) {
        Ok(built) => built,
        Err(e) => return worker.fail(&job, &e).await,
    };
    tracing::info!(job_id = %id, attempt = job.attempt, "comparison started");
    let keeper = worker.keep_lease(&job);
    let flags = keeper.flags();
    let (pool, stop) = (Arc::clone(&worker.pool), Arc::clone(&flags.stop));
    let (seeds, max_steps, planner) = (payload.seeds.clone(), payload.max_steps, payload.planner);
    let computed = tokio::task::spawn_blocking(move || {
        let mut by_scenario = Vec::with_capacity(scenarios.len());
        for scenario in &scenarios {
            if stop.load(Ordering::Acquire) {
                return None;
            }
            let (cells, steps) = compare_planned(
                std::slice::from_ref(scenario),
                &controllers,
                &planner,
                &seeds,
                max_steps,
                &pool,
            );
            crate::metrics::simulated_steps("comparison", steps);
            by_scenario.push(cells);
        }
        // `compare` orders rows controller-major; keep that order overall.
        let mut rows = Vec::with_capacity(scenarios.len() * controllers.len());
        for c in 0..controllers.len() {
            for cells in &by_scenario {
                rows.push(cells[c].clone());
            }
        }
        Some(rows)
    })
    .await;
    keeper.stop();
    let rows = match computed {
        Ok(Some(rows)) if flags.reason() != Some(StopReason::LeaseLost) => rows,
        Ok(_) => return finish_stopped(worker, &job, flags.reason()).await,
        Err(e) => {
            return worker
                .fail(&job, &format!("the comparison panicked: {e}"))
                .await;
        }
    };
    match worker
        .store
        .complete(&id, &job.lease_token, &result_json(&rows))
        .await
    {
        Ok(true) => tracing::info!(job_id = %id, rows = rows.len(), "comparison completed"),
        Ok(false) => tracing::warn!(job_id = %id, "comparison lease lost at completion"),
        Err(e) => tracing::error!(job_id = %id, error = %e, "storing the comparison failed"),
    }
    worker.hub.notify_changed();
}
