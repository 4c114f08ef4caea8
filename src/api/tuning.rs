//! `/v1/tuning-jobs`: tune the navigator with the GA or CMA-ES, watch it,
//! cancel it.
//!
//! Submission resolves the training scenarios (inline or by id) into the
//! job's payload, so the job's result depends on its request alone. Progress
//! events are the store's per-job event log: the events stream replays it,
//! then follows new entries, then sends one final event read from the job's
//! status.

use std::convert::Infallible;

use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Caller;
use super::episodes::location;
use super::error::{ApiError, Json, Problem};
use super::pagination::{List, ListParams, Page};
use super::{AppState, Status, scenarios};
use crate::jobs::{Hub, TuningPayload};
use crate::scenario::ScenarioSpec;
use crate::store::{JobKind, JobRecord, JobStatus};
use crate::tuning::TuningConfig;
use crate::validation::ValidationErrors;

/// A request to tune the `genetic_fuzzy` navigator. Give `scenario_ids` or
/// `scenarios` (1 to 32), the algorithm (`ga`, the default, or `cmaes`) and
/// its settings. The GA-only fields (`tournament_size`, `crossover_rate`,
/// `mutation_rate`, `mutation_sigma`, `elitism`, `blx_alpha`) are refused
/// with `cmaes`, and `cmaes` with the GA.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"scenario_ids": ["u"], "population": 4, "generations": 2, "seed": 1}))]
pub struct TuningRequest {
    /// The optimiser: `ga` (default) or `cmaes`.
    #[serde(default)]
    pub algorithm: Option<crate::tuning::Algorithm>,
    /// CMA-ES settings (with `"algorithm": "cmaes"` only).
    #[serde(default)]
    pub cmaes: Option<crate::tuning::CmaesSettings>,
    /// Stored scenario ids or built-in names, e.g. `["u", "snail"]` (1 to 32).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 32)]
    pub scenario_ids: Option<Vec<String>>,
    /// Inline scenario objects (1 to 32).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 32)]
    pub scenarios: Option<Vec<ScenarioSpec>>,
    /// Genomes per generation, 4 to 512: the GA's population (default 24),
    /// CMA-ES's λ (default 4 + ⌊3 ln 16⌋ = 12).
    #[serde(default)]
    #[schema(minimum = 4, maximum = 512)]
    pub population: Option<usize>,
    /// Generations including the initial one, 1 to 1000 (default 20).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000)]
    pub generations: Option<usize>,
    /// Seed of the GA or CMA-ES (default 0). Same request, same controller.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Tournament size, 1 to `population` (default 3).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 512)]
    pub tournament_size: Option<usize>,
    /// Crossover probability, 0 to 1 (default 0.9).
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub crossover_rate: Option<f64>,
    /// Per-gene mutation probability, 0 to 1 (default 0.1).
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub mutation_rate: Option<f64>,
    /// Mutation standard deviation as a fraction of each gene's range, (0, 1] (default 0.1).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub mutation_sigma: Option<f64>,
    /// Elites kept per generation, 0 to `population − 1` (default 2).
    #[serde(default)]
    #[schema(minimum = 0, maximum = 511)]
    pub elitism: Option<usize>,
    /// BLX-α spread, 0 to 1 (default 0.5).
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub blx_alpha: Option<f64>,
    /// Step limit of each training episode, 1 to 100 000 (default 15 000).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000)]
    pub max_steps: Option<u64>,
    /// Noise seeds each genome is evaluated with per scenario, 1 to 8 of them (default [1, 2]).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 8)]
    pub episode_seeds: Option<Vec<u64>>,
    /// The planner every episode runs with: `{"kind": "none"}` (the
    /// default, the map-less navigator) or `{"kind": "global", …}`.
    #[serde(default)]
    pub planner: Option<crate::plan::PlannerSpec>,
    /// Which fields are genes: `paper` (the default, 16 genes) or
    /// `extended` (also the sonar clip `obstacle_range`, 0.30–0.80 m, and
    /// `max_turn_rate`, 30–100°/s).
    #[serde(default)]
    pub genes: Option<crate::tuning::GeneSet>,
    /// A near-contact penalty in the fitness (default none): every episode
    /// loses `weight · max(0, 1 − min_clearance / clearance)`.
    #[serde(default)]
    pub near_contact: Option<crate::tuning::NearContact>,
    /// The parameters to start from (default: `genetic_fuzzy`'s defaults).
    /// Fields that are not genes keep their values (options such as
    /// `memory` among them); the genes' values seed the first generation
    /// and must lie inside the genes' bounds (docs/TUNING.md).
    #[serde(default)]
    pub base: Option<crate::nav::NavigatorParams>,
}

impl TuningRequest {
    fn config(&self) -> TuningConfig {
        let d = TuningConfig::default();
        let algorithm = self.algorithm.unwrap_or_default();
        TuningConfig {
            algorithm,
            cmaes: self.cmaes.clone(),
            population: self
                .population
                .unwrap_or_else(|| algorithm.default_population()),
            generations: self.generations.unwrap_or(d.generations),
            seed: self.seed.unwrap_or(d.seed),
            tournament_size: self.tournament_size,
            crossover_rate: self.crossover_rate,
            mutation_rate: self.mutation_rate,
            mutation_sigma: self.mutation_sigma,
            elitism: self.elitism,
            blx_alpha: self.blx_alpha,
            max_steps: self.max_steps,
            episode_seeds: self.episode_seeds.clone(),
            planner: self.planner.unwrap_or_default(),
            genes: self.genes.unwrap_or_default(),
            near_contact: self.near_contact,
            base: self.base,
        }
    }
}

/// Where a tuning job is.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TuningProgress {
    /// Generations completed so far.
    pub generation: usize,
    /// Generations in the run.
    pub generations: usize,
    /// Best fitness of the last completed generation (`null` before the first).
    pub best_fitness: Option<f64>,
    /// Mean fitness of the last completed generation.
    pub mean_fitness: Option<f64>,
    /// CMA-ES only: the step size σ of the last completed generation, as a
    /// fraction of each gene's range (absent for the GA).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
}

/// A tuning job.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TuningJob {
    /// Its id.
    pub id: String,
    /// Where it is in its life.
    pub status: Status,
    /// Generations done and fitness so far.
    pub progress: TuningProgress,
    /// The tuned controller, once completed.
    pub controller_id: Option<String>,
    /// The run's summary once completed: `best_fitness`, `found_in_generation`,
    /// `generations`, `evaluations`, `best_genome`.
    #[schema(value_type = Option<Object>)]
    pub result: Option<Value>,
    /// The ids the scenarios were named by, if any.
    pub scenario_ids: Option<Vec<String>>,
    /// Number of training scenarios.
    pub scenario_count: usize,
    /// The settings (`algorithm` is left out for the GA).
    #[schema(value_type = Object)]
    pub config: Value,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// Runs so far (more than 1 after a crash and restart).
    pub attempts: u32,
    /// When it was submitted.
    pub created_at: String,
    /// When its latest attempt started.
    pub started_at: Option<String>,
    /// When it ended.
    pub finished_at: Option<String>,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_tuning_job, list_tuning_jobs))
        .routes(routes!(get_tuning_job))
        .routes(routes!(cancel_tuning_job))
        .routes(routes!(tuning_events))
}

fn from_job(job: &JobRecord) -> Result<TuningJob, ApiError> {
    let payload: TuningPayload = serde_json::from_value(job.payload.clone())
        .map_err(|e| ApiError::internal(format!("tuning job {} payload: {e}", job.id)))?;
    let progress = job.progress.as_ref();
    let number = |key: &str| progress.and_then(|p| p.get(key)).and_then(Value::as_f64);
    Ok(TuningJob {
        id: job.id.clone(),
        status: job.status.into(),
        progress: TuningProgress {
            generation: progress
                .and_then(|p| p.get("generation"))
                .and_then(Value::as_u64)
                .map_or(0, |g| g as usize),
            generations: payload.config.generations,
            best_fitness: number("best_fitness"),
            mean_fitness: number("mean_fitness"),
            sigma: number("sigma"),
        },
        controller_id: job.controller_id.clone(),
        result: job.result.clone(),
        scenario_ids: payload.scenario_ids,
        scenario_count: payload.scenarios.len(),
        config: serde_json::to_value(&payload.config).unwrap_or_default(),
        error: job.error.clone(),
        attempts: job.attempts,
        created_at: job.created_at.clone(),
        started_at: job.started_at.clone(),
        finished_at: job.finished_at.clone(),
    })
}

async fn find_job(state: &AppState, caller: &Caller, id: &str) -> Result<JobRecord, ApiError> {
    super::job_views::find_job_of(state, caller, JobKind::Tuning, "tuning job", id).await
}

/// Submit a tuning job.
///
/// Answers 202; the job runs generation by generation and survives restarts
/// (a killed server's job resumes from its last stored generation and ends
/// with the same controller). Limits: 1 to 32 scenarios, 1 to 8 episode
/// seeds, population 4–512, generations 1–1000, `max_steps` 1–100 000, and
/// population × generations × scenarios × seeds ≤ 2 000 000 episodes
/// (CMA-ES: one more genome, its initial mean; `cmaes.initial_sigma` in
/// (0, 1], `cmaes.mu` 1 to ⌊population/2⌋). When
/// 16 tuning jobs are queued or running (the default capacity), 503 with
/// `Retry-After`.
#[utoipa::path(
    post, path = "/v1/tuning-jobs", tag = "tuning",
    request_body = TuningRequest,
    responses(
        (status = 202, description = "Queued", body = TuningJob,
            headers(("Location" = String, description = "The job's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown scenario id", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid settings or scenario", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The tuning queue is full; see Retry-After", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn create_tuning_job(
    State(state): State<AppState>,
    caller: Caller,
    Json(request): Json<TuningRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let scenarios = match (&request.scenarios, &request.scenario_ids) {
        (Some(_), Some(_)) => {
            return Err(ApiError::invalid(ValidationErrors::one(
                "/scenario_ids",
                "give either scenarios or scenario_ids, not both",
            )));
        }
        (Some(specs), None) => {
            let mut errors = Vec::new();
            for (i, spec) in specs.iter().enumerate() {
                if let Err(e) = spec.build() {
                    errors.extend(e.under(&format!("/scenarios/{i}")).0);
                }
            }
            if !errors.is_empty() {
                return Err(ApiError::invalid(ValidationErrors(errors)));
            }
            specs.clone()
        }
        (None, Some(ids)) => {
            if ids.len() > crate::tuning::MAX_SCENARIOS {
                return Err(ApiError::invalid(ValidationErrors::one(
                    "/scenario_ids",
                    format!(
                        "a tuning run uses 1 to {} scenarios, got {}",
                        crate::tuning::MAX_SCENARIOS,
                        ids.len()
                    ),
                )));
            }
            let mut specs = Vec::with_capacity(ids.len());
            for (i, id) in ids.iter().enumerate() {
                let found = scenarios::find(&state.store, &caller, id)
                    .await?
                    .ok_or_else(|| {
                        ApiError::unknown_reference("scenario", id, &format!("/scenario_ids/{i}"))
                    })?;
                specs.push(found.spec);
            }
            specs
        }
        (None, None) => {
            return Err(ApiError::invalid(ValidationErrors::one(
                "/scenario_ids",
                "give scenario_ids or scenarios",
            )));
        }
    };
    let config = request.config();
    config
        .validate(scenarios.len(), crate::tuning::MAX_SCENARIOS)
        .map_err(|e| {
            // The core names the scenario count `/scenarios`; say which field was sent.
            let field = if request.scenario_ids.is_some() {
                "/scenario_ids"
            } else {
                "/scenarios"
            };
            ValidationErrors(
                e.0.into_iter()
                    .map(|mut f| {
                        if f.pointer == "/scenarios" {
                            f.pointer = field.to_owned();
                        }
                        f
                    })
                    .collect(),
            )
        })
        .map_err(ApiError::invalid)?;
    let evaluations = config.episodes(scenarios.len());
    let per_job = state.limits.quotas.evaluations_per_job;
    if caller.quotas(&state.limits).is_some() && evaluations > per_job {
        return Err(super::job_views::quota_error(
            "evaluations_per_job",
            per_job,
            0,
            None,
            format!(
                "this key may run at most {per_job} evaluations per tuning job, and population × generations × scenarios × seeds = {evaluations}"
            ),
        ));
    }
    let payload = TuningPayload {
        scenarios,
        scenario_ids: request.scenario_ids.clone(),
        config,
    };
    let payload = serde_json::to_value(&payload).map_err(ApiError::internal)?;
    let limits = &state.limits;
    let job = super::job_views::admit(
        &state,
        &caller,
        JobKind::Tuning,
        limits.tuning_queue,
        0,
        &payload,
    )
    .await?;
    state.hub.notify_queued();
    tracing::info!(job_id = %job.id, "tuning job queued");
    let view = from_job(&job)?;
    Ok((
        StatusCode::ACCEPTED,
        location(&format!("/v1/tuning-jobs/{}", view.id))?,
        Json(view),
    ))
}

/// List tuning jobs, newest first.
#[utoipa::path(
    get, path = "/v1/tuning-jobs", tag = "tuning",
    params(ListParams),
    responses(
        (status = 200, description = "A page of tuning jobs", body = Page<TuningJob>),
        (status = 400, description = "Bad limit or cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn list_tuning_jobs(
    State(state): State<AppState>,
    caller: Caller,
    list: List,
) -> Result<Json<Page<TuningJob>>, ApiError> {
    Ok(Json(
        super::job_views::job_page(&state, &caller, JobKind::Tuning, &list, from_job).await?,
    ))
}

/// One tuning job.
#[utoipa::path(
    get, path = "/v1/tuning-jobs/{id}", tag = "tuning",
    params(("id" = String, Path, description = "Tuning job id")),
    responses(
        (status = 200, description = "The job", body = TuningJob),
        (status = 404, description = "No such tuning job", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_tuning_job(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<TuningJob>, ApiError> {
    Ok(Json(from_job(&find_job(&state, &caller, &id).await?)?))
}

/// Cancel a tuning job: a queued one at once, a running one at its next
/// safe point (the generation in progress is discarded). A finished job is
/// left as it is.
#[utoipa::path(
    post, path = "/v1/tuning-jobs/{id}/cancel", tag = "tuning",
    params(("id" = String, Path, description = "Tuning job id")),
    responses(
        (status = 202, description = "Cancellation requested", body = TuningJob),
        (status = 404, description = "No such tuning job", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn cancel_tuning_job(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let job = super::job_views::cancel_job_of(&state, &caller, JobKind::Tuning, "tuning job", &id)
        .await?;
    Ok((StatusCode::ACCEPTED, Json(from_job(&job)?)))
}

/// The job's progress as server-sent events.
///
/// First the stored `generation` events (`id` = event number, data
/// `{"generation", "completed", "generations", "best_fitness",
/// "mean_fitness", "diversity", "evaluations", "best_genome"}`, and for
/// CMA-ES `"sigma"`, the step size the generation was sampled with: `generation`
/// is the GA's 0-based index, `completed` the 1-based count that the job's
/// `progress.generation` and the event `id` show), then new ones as they are stored, then
/// exactly one final event: `completed` (`{"controller_id", "result"}`),
/// `failed` (`{"error"}`) or `cancelled` (`{}`), and the stream ends.
/// `Last-Event-ID` resumes after that event number.
///
/// When the server shuts down while the job is queued or running, the
/// stream ends instead with one `shutdown` event, `{"reason": "server
/// shutting down", "retry_after_s": 3}` (and an SSE `retry` of as long):
/// the job is not finished. Reconnect with `Last-Event-ID` (to this or
/// another server on the same database) and the stream continues with the
/// next event; the job resumes from its last generation.
#[utoipa::path(
    get, path = "/v1/tuning-jobs/{id}/events", tag = "tuning",
    params(
        ("id" = String, Path, description = "Tuning job id"),
        ("Last-Event-ID" = Option<String>, Header,
            description = "The `id` of the last event received; the stream resumes after it (a value that is not an event number starts from the first event)."),
    ),
    responses(
        (status = 200, description = "The event stream", content_type = "text/event-stream", body = String),
        (status = 404, description = "No such tuning job", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn tuning_events(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    find_job(&state, &caller, &id).await?;
    let after = super::job_views::last_event_id::<i64>(&headers);
    let (tx, rx) = mpsc::channel(64);
    tokio::spawn(stream_events(state, id, after, tx));
    Ok(Sse::new(ReceiverStream::new(rx))
        .keep_alive(KeepAlive::default())
        .into_response())
}

async fn stream_events(
    state: AppState,
    id: String,
    mut after: Option<i64>,
    tx: mpsc::Sender<Result<Event, Infallible>>,
) {
    let mut changes = state.hub.subscribe();
    loop {
        // Status first: once a job is seen finished, its log is complete.
        let job = match state.store.get_job(&id).await {
            Ok(Some(job)) => job,
            _ => return,
        };
        let events = match state.store.list_events(&id, after).await {
            Ok(events) => events,
            Err(e) => {
                tracing::error!(job_id = %id, error = %e, "reading events failed");
                return;
            }
        };
        for event in events {
            let sse = Event::default()
                .event(event.event_type.as_str())
                .id(event.seq.to_string())
                .data(event.data.to_string());
            if tx.send(Ok(sse)).await.is_err() {
                return;
            }
            after = Some(event.seq);
        }
        if job.status.is_terminal() {
            let (name, data) = match job.status {
                JobStatus::Completed => (
                    "completed",
                    json!({ "controller_id": job.controller_id, "result": job.result }),
                ),
                JobStatus::Failed => ("failed", json!({ "error": job.error })),
                _ => ("cancelled", json!({})),
            };
            let _ = tx
                .send(Ok(Event::default().event(name).data(data.to_string())))
                .await;
            return;
        }
        tokio::select! {
            _ = state.shutdown.cancelled() => {
                let _ = tx.send(Ok(super::job_views::shutdown_event())).await;
                return;
            }
            _ = tx.closed() => return,
            _ = Hub::wait_changed(&mut changes) => {}
        }
    }
}
