//! `/v1/comparisons`: controllers × scenarios × seeds as one table, run as a
//! queued job, and a picture of its first seed.
//!
//! Submission resolves every scenario and controller (inline or by id, with
//! complete parameters) into the job's payload and gives each its table
//! label, so the job is self-contained and the table depends on the request
//! alone. The picture is not stored: it re-runs the first seed of each cell
//! (deterministic, so it shows exactly the runs the table counted) on a
//! blocking thread.

use std::collections::BTreeMap;

use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::compare::ComparisonRow;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Caller;
use super::episodes::location;
use super::error::{ApiError, Json, Problem};
use super::pagination::{List, ListParams, Page};
use super::{AppState, Status, controllers, scenarios};
use crate::jobs::{ComparedController, ComparedScenario, ComparisonPayload};
use crate::nav::{ControllerKind, ControllerSpec};
use crate::scenario::ScenarioSpec;
use crate::sim::{DEFAULT_MAX_STEPS, MAX_STEPS};
use crate::store::{JobKind, JobRecord, JobStatus};
use crate::validation::{FieldError, ValidationErrors};

/// Scenarios per comparison, at most.
pub const MAX_SCENARIOS: usize = 32;
/// Controllers per comparison, at most.
pub const MAX_CONTROLLERS: usize = 16;
/// Seeds per comparison, at most.
pub const MAX_SEEDS: usize = 16;
/// Episodes (scenarios × controllers × seeds) per comparison, at most.
pub const MAX_RUNS: usize = 2000;
/// The seeds used when none are given.
pub const DEFAULT_SEEDS: [u64; 3] = [1, 2, 3];

/// One controller of a comparison: `{"kind", "params"?}` as in episodes, or
/// `{"controller_id"}` for a stored (tuned) or built-in controller.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ComparisonControllerRequest {
    /// The controller family, e.g. `genetic_fuzzy` or `bug2`.
    #[serde(default)]
    pub kind: Option<ControllerKind>,
    /// Overrides of that kind's defaults (unknown fields are rejected).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub params: Option<Value>,
    /// A stored controller's id, or a kind for its defaults (instead of `kind`).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 200)]
    pub controller_id: Option<String>,
}

/// A request to compare controllers. Give `scenario_ids` or `scenarios`
/// (1 to 32), `controllers` (1 to 16) and optionally `seeds` (1 to 16,
/// default `[1, 2, 3]`); scenarios × controllers × seeds ≤ 2000 runs.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "scenario_ids": ["u"],
    "controllers": [{"kind": "genetic_fuzzy"}, {"kind": "bug2"}],
    "seeds": [1]
}))]
pub struct ComparisonRequest {
    /// Stored scenario ids or built-in names, e.g. `["u", "snail"]` (1 to 32).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 32)]
    pub scenario_ids: Option<Vec<String>>,
    /// Inline scenario objects (1 to 32).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 32)]
    pub scenarios: Option<Vec<ScenarioSpec>>,
    /// The controllers, 1 to 16.
    #[schema(min_items = 1, max_items = 16)]
    pub controllers: Vec<ComparisonControllerRequest>,
    /// Noise seeds, 1 to 16 (default `[1, 2, 3]`); one run per seed per cell.
    #[serde(default)]
    #[schema(min_items = 1, max_items = 16)]
    pub seeds: Option<Vec<u64>>,
    /// Step limit of each run, 1 to 1 000 000 (default 30 000).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1_000_000)]
    pub max_steps: Option<u64>,
    /// The planner of every run: absent or `{"kind": "none"}` (the
    /// default), or `{"kind": "global", …}`.
    #[serde(default)]
    pub planner: Option<crate::plan::PlannerSpec>,
}

/// A controller as the comparison runs it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ComparisonController {
    /// Its label in `results`.
    pub label: String,
    /// Its family.
    pub kind: String,
    /// The controller id it was named by, if any.
    pub controller_id: Option<String>,
    /// Complete parameters.
    #[schema(value_type = Object)]
    pub params: Value,
}

/// A comparison job.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Comparison {
    /// Its id.
    pub id: String,
    /// Where it is in its life.
    pub status: Status,
    /// One entry per controller × scenario, controller-major; `null` until completed.
    pub results: Option<Vec<ComparisonRow>>,
    /// The scenarios' labels, in order.
    pub scenarios: Vec<String>,
    /// The ids the scenarios were named by, if any.
    pub scenario_ids: Option<Vec<String>>,
    /// The controllers, in order.
    pub controllers: Vec<ComparisonController>,
    /// Noise seeds.
    pub seeds: Vec<u64>,
    /// Step limit of each run.
    pub max_steps: u64,
    /// The planner of every run; absent for the map-less default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<crate::plan::PlannerSpec>,
    /// Episodes in the table (scenarios × controllers × seeds).
    pub runs: usize,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// Runs of the job so far (more than 1 after a restart).
    pub attempts: u32,
    /// When it was submitted (RFC 3339 UTC).
    pub created_at: String,
    /// When its latest attempt started.
    pub started_at: Option<String>,
    /// When it ended.
    pub finished_at: Option<String>,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_comparison, list_comparisons))
        .routes(routes!(get_comparison))
        .routes(routes!(comparison_plot))
}

fn payload_of(job: &JobRecord) -> Result<ComparisonPayload, ApiError> {
    serde_json::from_value(job.payload.clone())
        .map_err(|e| ApiError::internal(format!("comparison {} payload: {e}", job.id)))
}

fn from_job(job: &JobRecord) -> Result<Comparison, ApiError> {
    let payload = payload_of(job)?;
    let results = job
        .result
        .as_ref()
        .and_then(|r| r.get("results"))
        .cloned()
        .map(serde_json::from_value::<Vec<ComparisonRow>>)
        .transpose()
        .map_err(|e| ApiError::internal(format!("comparison {} result: {e}", job.id)))?;
    let ids: Vec<String> = payload
        .scenarios
        .iter()
        .filter_map(|s| s.scenario_id.clone())
        .collect();
    Ok(Comparison {
        id: job.id.clone(),
        status: job.status.into(),
        results,
        scenarios: payload.scenarios.iter().map(|s| s.label.clone()).collect(),
        scenario_ids: (!ids.is_empty()).then_some(ids),
        controllers: payload
            .controllers
            .iter()
            .map(|c| ComparisonController {
                label: c.label.clone(),
                kind: c.controller.kind.as_str().to_owned(),
                controller_id: c.controller_id.clone(),
                params: c.controller.params.clone().unwrap_or_default(),
            })
            .collect(),
        runs: payload.scenarios.len() * payload.controllers.len() * payload.seeds.len(),
        seeds: payload.seeds,
        max_steps: payload.max_steps,
        planner: (!payload.planner.is_none()).then_some(payload.planner),
        error: job.error.clone(),
        attempts: job.attempts,
        created_at: job.created_at.clone(),
        started_at: job.started_at.clone(),
        finished_at: job.finished_at.clone(),
    })
}

async fn find_job(state: &AppState, caller: &Caller, id: &str) -> Result<JobRecord, ApiError> {
    super::job_views::find_job_of(state, caller, JobKind::Comparison, "comparison", id).await
}

/// `label`, or `label#2`, `label#3`… if an earlier entry took it.
fn unique_labels(labels: Vec<String>) -> Vec<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    labels
        .into_iter()
        .map(|label| {
            let n = seen.entry(label.clone()).or_insert(0);
            *n += 1;
            if *n == 1 {
                label
            } else {
                format!("{label}#{n}")
            }
        })
        .collect()
}

fn count_error(errors: &mut Vec<FieldError>, pointer: &str, what: &str, n: usize, max: usize) {
    if !(1..=max).contains(&n) {
        errors.push(FieldError {
            pointer: pointer.to_owned(),
            message: format!("a comparison uses 1 to {max} {what}, got {n}"),
        });
    }
}

/// Submit a comparison.
///
/// Answers 202; the job runs every controller on every scenario with every
/// seed (on the tuning jobs' thread pool) and stores one row per controller
/// × scenario. Deterministic: the same request gives the same table.
/// Limits: 1 to 32 scenarios, 1 to 16 controllers, 1 to 16 seeds (default
/// `[1, 2, 3]`), scenarios × controllers × seeds ≤ 2000 runs, `max_steps`
/// 1–1 000 000 (default 30 000). When 16 comparisons are queued or running
/// (the default capacity), 503 with `Retry-After`.
#[utoipa::path(
    post, path = "/v1/comparisons", tag = "comparisons",
    request_body = ComparisonRequest,
    responses(
        (status = 202, description = "Queued", body = Comparison,
            headers(("Location" = String, description = "The comparison's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown scenario or controller id", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, scenario or controller", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The comparison queue is full; see Retry-After", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn create_comparison(
    State(state): State<AppState>,
    caller: Caller,
    Json(request): Json<ComparisonRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let mut errors = Vec::new();
    let (scenario_field, scenario_count) = match (&request.scenarios, &request.scenario_ids) {
        (Some(_), Some(_)) => {
            return Err(ApiError::invalid(ValidationErrors::one(
                "/scenario_ids",
                "give either scenarios or scenario_ids, not both",
            )));
        }
        (Some(specs), None) => ("/scenarios", specs.len()),
        (None, Some(ids)) => ("/scenario_ids", ids.len()),
        (None, None) => {
            return Err(ApiError::invalid(ValidationErrors::one(
                "/scenario_ids",
                "give scenario_ids or scenarios",
            )));
        }
    };
    let seeds = request
        .seeds
        .clone()
        .unwrap_or_else(|| DEFAULT_SEEDS.to_vec());
    count_error(
        &mut errors,
        scenario_field,
        "scenarios",
        scenario_count,
        MAX_SCENARIOS,
    );
    count_error(
        &mut errors,
        "/controllers",
        "controllers",
        request.controllers.len(),
        MAX_CONTROLLERS,
    );
    count_error(&mut errors, "/seeds", "seeds", seeds.len(), MAX_SEEDS);
    let runs = scenario_count * request.controllers.len() * seeds.len();
    if errors.is_empty() && runs > MAX_RUNS {
        errors.push(FieldError {
            pointer: String::new(),
            message: format!(
                "scenarios × controllers × seeds = {scenario_count} × {} × {} = {runs} runs; a comparison runs at most {MAX_RUNS}",
                request.controllers.len(),
                seeds.len()
            ),
        });
    }
    let planner = request.planner.unwrap_or_default();
    if let Err(e) = planner.validate() {
        errors.extend(e.under("/planner").0);
    }
    let max_steps = request.max_steps.unwrap_or(DEFAULT_MAX_STEPS);
    if !(1..=MAX_STEPS).contains(&max_steps) {
        errors.push(FieldError {
            pointer: "/max_steps".into(),
            message: format!("max_steps must be between 1 and {MAX_STEPS}, got {max_steps}"),
        });
    }
    // Inline parts are checked here, all at once; ids are looked up below.
    if let Some(specs) = &request.scenarios {
        for (i, spec) in specs.iter().enumerate().take(MAX_SCENARIOS) {
            if let Err(e) = spec.build() {
                errors.extend(e.under(&format!("/scenarios/{i}")).0);
            }
        }
    }
    let mut inline = vec![None; request.controllers.len()];
    for (i, entry) in request.controllers.iter().enumerate().take(MAX_CONTROLLERS) {
        let at = format!("/controllers/{i}");
        match (entry.kind, &entry.controller_id) {
            (Some(_), Some(_)) => errors.push(FieldError {
                pointer: format!("{at}/controller_id"),
                message: "give either kind (and params) or controller_id, not both".into(),
            }),
            (None, Some(_)) if entry.params.is_some() => errors.push(FieldError {
                pointer: format!("{at}/params"),
                message: "params go with kind; a controller_id names complete parameters".into(),
            }),
            (None, None) => errors.push(FieldError {
                pointer: at.clone(),
                message: "give a kind (e.g. \"genetic_fuzzy\") or a controller_id".into(),
            }),
            (Some(kind), None) => {
                let spec = ControllerSpec {
                    kind,
                    params: entry.params.clone(),
                };
                match spec.build() {
                    Ok(config) => inline[i] = Some(config.to_spec()),
                    Err(e) => errors.extend(e.under(&at).0),
                }
            }
            (None, Some(_)) => {}
        }
    }
    if !errors.is_empty() {
        return Err(ApiError::invalid(ValidationErrors(errors)));
    }

    let mut scenarios = Vec::with_capacity(scenario_count);
    match (request.scenarios, &request.scenario_ids) {
        (Some(specs), _) => {
            for (i, spec) in specs.into_iter().enumerate() {
                scenarios.push(ComparedScenario {
                    label: spec.name.clone().unwrap_or_else(|| format!("scenario-{i}")),
                    scenario_id: None,
                    spec,
                });
            }
        }
        (None, Some(ids)) => {
            for (i, id) in ids.iter().enumerate() {
                let found = scenarios::find(&state.store, &caller, id)
                    .await?
                    .ok_or_else(|| {
                        ApiError::unknown_reference("scenario", id, &format!("/scenario_ids/{i}"))
                    })?;
                scenarios.push(ComparedScenario {
                    label: id.clone(),
                    scenario_id: Some(id.clone()),
                    spec: found.spec,
                });
            }
        }
        (None, None) => {}
    }
    let labels = unique_labels(scenarios.iter().map(|s| s.label.clone()).collect());
    for (s, label) in scenarios.iter_mut().zip(labels) {
        s.label = label;
    }

    let mut resolved = Vec::with_capacity(request.controllers.len());
    for (i, (entry, spec)) in request.controllers.iter().zip(inline).enumerate() {
        let (label, controller) = match (spec, &entry.controller_id) {
            (Some(spec), _) => (spec.kind.as_str().to_owned(), spec),
            (None, Some(id)) => {
                let (_, config) = controllers::resolve(&state.store, &caller, id)
                    .await?
                    .ok_or_else(|| {
                        ApiError::unknown_reference(
                            "controller",
                            id,
                            &format!("/controllers/{i}/controller_id"),
                        )
                    })?;
                (id.clone(), config.to_spec())
            }
            (None, None) => return Err(ApiError::internal("an unchecked controller entry")),
        };
        resolved.push((label, entry.controller_id.clone(), controller));
    }
    let labels = unique_labels(resolved.iter().map(|(l, _, _)| l.clone()).collect());
    let controllers = resolved
        .into_iter()
        .zip(labels)
        .map(
            |((_, controller_id, controller), label)| ComparedController {
                label,
                controller_id,
                controller,
            },
        )
        .collect();

    let payload = ComparisonPayload {
        scenarios,
        controllers,
        seeds,
        max_steps,
        planner,
    };
    let payload = serde_json::to_value(&payload).map_err(ApiError::internal)?;
    let limits = &state.limits;
    let job = super::job_views::admit(
        &state,
        &caller,
        JobKind::Comparison,
        limits.comparison_queue,
        0,
        &payload,
    )
    .await?;
    state.hub.notify_queued();
    tracing::info!(job_id = %job.id, runs, "comparison queued");
    let view = from_job(&job)?;
    Ok((
        StatusCode::ACCEPTED,
        location(&format!("/v1/comparisons/{}", view.id))?,
        Json(view),
    ))
}

/// List comparisons, newest first.
#[utoipa::path(
    get, path = "/v1/comparisons", tag = "comparisons",
    params(ListParams),
    responses(
        (status = 200, description = "A page of comparisons", body = Page<Comparison>),
        (status = 400, description = "Bad limit or cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn list_comparisons(
    State(state): State<AppState>,
    caller: Caller,
    list: List,
) -> Result<Json<Page<Comparison>>, ApiError> {
    Ok(Json(
        super::job_views::job_page(&state, &caller, JobKind::Comparison, &list, from_job).await?,
    ))
}

/// One comparison; `results` is filled once it has completed.
#[utoipa::path(
    get, path = "/v1/comparisons/{id}", tag = "comparisons",
    params(("id" = String, Path, description = "Comparison id")),
    responses(
        (status = 200, description = "The comparison", body = Comparison),
        (status = 404, description = "No such comparison", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_comparison(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<Comparison>, ApiError> {
    Ok(Json(from_job(&find_job(&state, &caller, &id).await?)?))
}

/// A grid of trajectories of a completed comparison: rows are scenarios,
/// columns controllers, each panel the run with the first seed. 409 until
/// the comparison has completed.
#[utoipa::path(
    get, path = "/v1/comparisons/{id}/plot.svg", tag = "comparisons",
    params(("id" = String, Path, description = "Comparison id")),
    responses(
        (status = 200, description = "The picture", content_type = "image/svg+xml", body = String),
        (status = 404, description = "No such comparison", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The comparison has not completed", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn comparison_plot(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = find_job(&state, &caller, &id).await?;
    if job.status != JobStatus::Completed {
        return Err(ApiError::conflict(format!(
            "comparison {id} is {}; its picture exists once it has completed",
            job.status.as_str()
        )));
    }
    let payload = payload_of(&job)?;
    let svg = tokio::task::spawn_blocking(move || render(&payload))
        .await
        .map_err(ApiError::internal)??;
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("image/svg+xml"),
        )],
        svg,
    )
        .into_response())
}

/// Re-runs the first seed of every cell (in parallel) and draws the grid.
fn render(payload: &ComparisonPayload) -> Result<String, ApiError> {
    use crate::render::{GridCell, caption, render_grid};
    use crate::sim::{Sample, run_planned_episode};
    use rayon::prelude::*;

    let (scenarios, controllers) =
        crate::jobs::build_comparison(payload).map_err(ApiError::internal)?;
    let seed = payload.seeds.first().copied().unwrap_or(0);
    let cells: Vec<(usize, usize)> = (0..scenarios.len())
        .flat_map(|s| (0..controllers.len()).map(move |c| (s, c)))
        .collect();
    let runs: Vec<_> = cells
        .par_iter()
        .map(|&(s, c)| {
            let mut samples: Vec<Sample> = Vec::new();
            let mut controller = controllers[c].1.instantiate();
            let report = run_planned_episode(
                &scenarios[s].1,
                controller.as_mut(),
                &payload.planner,
                seed,
                payload.max_steps,
                &mut samples,
            );
            (s, c, samples, report)
        })
        .collect();
    let grid: Vec<GridCell<'_>> = runs
        .iter()
        .map(|(s, c, samples, report)| GridCell {
            spec: &payload.scenarios[*s].spec,
            scenario: &scenarios[*s].1,
            samples,
            outcome: report.outcome,
            seed,
            caption: caption(
                &format!("{} · {}", scenarios[*s].0, controllers[*c].0),
                report.outcome,
                &report.metrics,
            ),
        })
        .collect();
    Ok(render_grid(&grid, controllers.len()))
}
