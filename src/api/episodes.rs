//! `/v1/episodes`: submit an episode, read it, list them, cancel one.
//!
//! Submission resolves everything up front — the scenario (inline or by id)
//! and the controller (inline or by id) with complete parameters — and stores
//! that as the job's payload, so the queued job is self-contained and
//! deterministic. The trajectory endpoints are in `trajectory.rs`.

use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Caller;
use super::error::{ApiError, Json, Problem};
use super::pagination::{List, ListParams, Page};
use super::{AppState, Status, controllers, scenarios};
use crate::jobs::{EpisodePayload, EpisodeResult};
use crate::nav::ControllerSpec;
use crate::scenario::ScenarioSpec;
use crate::sim::{DEFAULT_MAX_STEPS, MAX_STEPS, Metrics, Outcome};
use crate::store::{JobKind, JobRecord};
use crate::validation::{FieldError, ValidationErrors};

/// A request to simulate one episode. Give `scenario` or `scenario_id`, and
/// optionally `controller` or `controller_id` (default: `genetic_fuzzy` with
/// its default parameters).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"scenario_id": "snail", "seed": 1}))]
pub struct EpisodeRequest {
    /// An inline scenario object.
    #[serde(default)]
    pub scenario: Option<ScenarioSpec>,
    /// A stored scenario's id or a built-in's name (e.g. `u`).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 200)]
    pub scenario_id: Option<String>,
    /// An inline controller: a kind and optional parameter overrides.
    #[serde(default)]
    pub controller: Option<ControllerSpec>,
    /// A stored controller's id, or a kind for its defaults.
    #[serde(default)]
    #[schema(min_length = 1, max_length = 200)]
    pub controller_id: Option<String>,
    /// Seed of the sensor noise (default 0). The same scenario, controller
    /// and seed give the same trajectory, byte for byte.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Step limit, 1 to 1 000 000 (default 30 000, i.e. 3000 s simulated).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1_000_000)]
    pub max_steps: Option<u64>,
    /// The planner: absent or `{"kind": "none"}` for the paper's map-less
    /// navigator (the default), `{"kind": "global", …}` for a path on the
    /// scenario's known map with the controller steering to a carrot on it.
    #[serde(default)]
    pub planner: Option<crate::plan::PlannerSpec>,
}

/// The controller an episode runs.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EpisodeController {
    /// Its family.
    pub kind: String,
    /// Complete parameters (for `external`: the session's `name` and
    /// `sensing_range`).
    #[schema(value_type = Object)]
    pub params: serde_json::Value,
    /// For `external` (an episode that ran as a session): the name its
    /// client gave the controller. Absent for built-in controllers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}

/// An episode job.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Episode {
    /// Its id.
    pub id: String,
    /// Where it is in its life.
    pub status: Status,
    /// How it ended; `null` until completed.
    pub outcome: Option<Outcome>,
    /// Summary numbers; `null` until completed.
    pub metrics: Option<Metrics>,
    /// Samples stored in the trajectory (every `stored_every`-th of the
    /// run, and its last); `null` until completed.
    pub samples: Option<u64>,
    /// 1 when the trajectory holds every sample of the run. Above 1, the
    /// server's cap on stored samples (`serve --max-stored-samples`) applied:
    /// the trajectory holds samples 0, k, 2k, … of the run (k =
    /// `stored_every`) and always its last one, and trajectory indices
    /// (`every`, SSE ids) count stored samples. `outcome` and `metrics` are
    /// those of the whole run.
    #[schema(minimum = 1)]
    pub stored_every: u64,
    /// The scenario's id, when it was named by id.
    pub scenario_id: Option<String>,
    /// The scenario's name, if it has one.
    pub scenario_name: Option<String>,
    /// The controller's id, when it was named by id.
    pub controller_id: Option<String>,
    /// The controller with complete parameters.
    pub controller: EpisodeController,
    /// Noise seed.
    pub seed: u64,
    /// Step limit.
    pub max_steps: u64,
    /// The planner with complete parameters; absent for the map-less default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<crate::plan::PlannerSpec>,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// Runs so far (more than 1 after a crash and restart).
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
        .routes(routes!(create_episode, list_episodes))
        .routes(routes!(get_episode, delete_episode))
        .routes(routes!(cancel_episode))
        .routes(routes!(get_episode_scenario))
}

/// The episode view of a job row.
pub(super) fn from_job(job: &JobRecord) -> Result<Episode, ApiError> {
    let payload: EpisodePayload = serde_json::from_value(job.payload.clone())
        .map_err(|e| ApiError::internal(format!("episode {} payload: {e}", job.id)))?;
    let result: Option<EpisodeResult> = job
        .result
        .clone()
        .map(serde_json::from_value)
        .transpose()
        .map_err(|e| ApiError::internal(format!("episode {} result: {e}", job.id)))?;
    Ok(Episode {
        id: job.id.clone(),
        status: job.status.into(),
        outcome: result.as_ref().and_then(|r| r.outcome),
        metrics: result.as_ref().map(|r| r.metrics),
        samples: result.as_ref().map(|r| r.samples),
        stored_every: payload.stored_every,
        scenario_id: payload.scenario_id,
        scenario_name: payload.scenario.name,
        controller_id: payload.controller_id,
        controller: EpisodeController {
            kind: payload.controller.kind.as_str().to_owned(),
            name: payload.controller.external_name().map(str::to_owned),
            params: payload.controller.params.unwrap_or_default(),
        },
        seed: payload.seed,
        max_steps: payload.max_steps,
        planner: (!payload.planner.is_none()).then_some(payload.planner),
        error: job.error.clone(),
        attempts: job.attempts,
        created_at: job.created_at.clone(),
        started_at: job.started_at.clone(),
        finished_at: job.finished_at.clone(),
    })
}

/// The episode job with this id that `caller` may see (404 for any other
/// job, another principal's, or none).
pub(super) async fn find_job(
    state: &AppState,
    caller: &Caller,
    id: &str,
) -> Result<JobRecord, ApiError> {
    super::job_views::find_job_of(state, caller, JobKind::Episode, "episode", id).await
}

fn either_or<'a, T>(
    inline: &'a Option<T>,
    by_id: &'a Option<String>,
    inline_name: &str,
    id_name: &str,
) -> Result<(), ApiError> {
    if inline.is_some() && by_id.is_some() {
        return Err(ApiError::invalid(ValidationErrors(vec![FieldError {
            pointer: format!("/{id_name}"),
            message: format!("give either {inline_name} or {id_name}, not both"),
        }])));
    }
    Ok(())
}

/// Submit an episode.
///
/// Answers 202 with the queued episode; it runs on a bounded worker pool.
/// When the queue holds its capacity of queued plus running episodes
/// (default 256), answers 503 with `Retry-After`. Body limit 8 MiB;
/// `max_steps` at most 1 000 000.
#[utoipa::path(
    post, path = "/v1/episodes", tag = "episodes",
    request_body = EpisodeRequest,
    responses(
        (status = 202, description = "Queued", body = Episode,
            headers(("Location" = String, description = "The episode's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown scenario_id or controller_id", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, scenario or controller", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The episode queue is full; see Retry-After", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn create_episode(
    State(state): State<AppState>,
    caller: Caller,
    Json(request): Json<EpisodeRequest>,
) -> Result<impl IntoResponse, ApiError> {
    either_or(
        &request.scenario,
        &request.scenario_id,
        "scenario",
        "scenario_id",
    )?;
    either_or(
        &request.controller,
        &request.controller_id,
        "controller",
        "controller_id",
    )?;
    let max_steps = request.max_steps.unwrap_or(DEFAULT_MAX_STEPS);
    if !(1..=MAX_STEPS).contains(&max_steps) {
        return Err(ApiError::invalid(ValidationErrors::one(
            "/max_steps",
            format!("max_steps must be between 1 and {MAX_STEPS}, got {max_steps}"),
        )));
    }
    let per_episode = state.limits.quotas.steps_per_episode;
    if caller.quotas(&state.limits).is_some() && max_steps > per_episode {
        return Err(super::job_views::quota_error(
            "steps_per_episode",
            per_episode,
            0,
            None,
            format!(
                "this key may ask for at most {per_episode} steps per episode; lower max_steps"
            ),
        ));
    }
    let scenario = match (request.scenario, &request.scenario_id) {
        (Some(spec), _) => {
            spec.build()
                .map_err(|e| ApiError::invalid(e.under("/scenario")))?;
            spec
        }
        (None, Some(id)) => {
            scenarios::find(&state.store, &caller, id)
                .await?
                .ok_or_else(|| ApiError::unknown_reference("scenario", id, "/scenario_id"))?
                .spec
        }
        (None, None) => {
            return Err(ApiError::invalid(ValidationErrors::one(
                "/scenario",
                "give a scenario object or a scenario_id",
            )));
        }
    };
    let controller = match (request.controller, &request.controller_id) {
        (Some(spec), _) => spec
            .build()
            .map_err(|e| ApiError::invalid(e.under("/controller")))?
            .to_spec(),
        (None, Some(id)) => controllers::resolve(&state.store, &caller, id)
            .await?
            .ok_or_else(|| ApiError::unknown_reference("controller", id, "/controller_id"))?
            .1
            .to_spec(),
        (None, None) => crate::nav::ControllerConfig::default().to_spec(),
    };
    let planner = request.planner.unwrap_or_default();
    planner
        .validate()
        .map_err(|e| ApiError::invalid(e.under("/planner")))?;
    let payload = EpisodePayload {
        planner,
        scenario,
        scenario_id: request.scenario_id,
        controller,
        controller_id: request.controller_id,
        seed: request.seed.unwrap_or(0),
        max_steps,
        stored_every: crate::jobs::stored_stride(max_steps, state.limits.max_stored_samples),
    };
    let payload = serde_json::to_value(&payload).map_err(ApiError::internal)?;
    let limits = &state.limits;
    let job = super::job_views::admit(
        &state,
        &caller,
        JobKind::Episode,
        limits.episode_queue,
        max_steps,
        &payload,
    )
    .await?;
    state.hub.notify_queued();
    tracing::info!(job_id = %job.id, "episode queued");
    let episode = from_job(&job)?;
    Ok((
        StatusCode::ACCEPTED,
        location(&format!("/v1/episodes/{}", episode.id))?,
        Json(episode),
    ))
}

pub(super) fn location(path: &str) -> Result<HeaderMap, ApiError> {
    let mut headers = HeaderMap::new();
    headers.insert(
        header::LOCATION,
        HeaderValue::from_str(path).map_err(ApiError::internal)?,
    );
    Ok(headers)
}

/// List episodes, newest first.
#[utoipa::path(
    get, path = "/v1/episodes", tag = "episodes",
    params(ListParams),
    responses(
        (status = 200, description = "A page of episodes", body = Page<Episode>),
        (status = 400, description = "Bad limit or cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn list_episodes(
    State(state): State<AppState>,
    caller: Caller,
    list: List,
) -> Result<Json<Page<Episode>>, ApiError> {
    Ok(Json(
        super::job_views::job_page(&state, &caller, JobKind::Episode, &list, from_job).await?,
    ))
}

/// One episode.
///
/// A completed episode never changes: it has a strong `ETag` and
/// `Cache-Control: private, max-age=31536000, immutable`, `If-None-Match`
/// answers 304, and the server answers it from memory. Queued, running,
/// failed and cancelled episodes are `Cache-Control: no-cache`, without an
/// `ETag`.
#[utoipa::path(
    get, path = "/v1/episodes/{id}", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 200, description = "The episode", body = Episode, headers(
            ("ETag" = String, description = "Completed episodes only: the strong validator of this representation"),
            ("Cache-Control" = String, description = "`private, max-age=31536000, immutable` for a completed episode, else `no-cache`"),
            ("Vary" = String, description = "`Accept-Encoding`"),
            ("Content-Encoding" = String, description = "`gzip`, `br` or `zstd` when asked for by Accept-Encoding"),
        )),
        (status = 304, description = "Not modified: If-None-Match matches the completed episode's ETag", headers(
            ("ETag" = String, description = "The validator that matched"),
            ("Cache-Control" = String, description = "`private, max-age=31536000, immutable`"),
            ("Vary" = String, description = "`Accept-Encoding`"),
        )),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_episode(
    State(state): State<AppState>,
    caller: Caller,
    axum::Extension(reads): axum::Extension<std::sync::Arc<super::cache::ReadCache>>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<axum::response::Response, ApiError> {
    use super::cache::{self, Cached, Kind};
    const JSON: &str = "application/json";
    const VARY: &str = "Accept-Encoding";
    if let Some(hit) = reads
        .get(Kind::Episode, &id)
        .filter(|hit| caller.may_see(&hit.owner))
    {
        return Ok(cache::respond(hit, &headers, JSON, VARY));
    }
    let job = find_job(&state, &caller, &id).await?;
    let body = serde_json::to_vec(&from_job(&job)?).map_err(ApiError::internal)?;
    let body = axum::body::Bytes::from(body);
    let Some(completion) = cache::completion(&job) else {
        let mut response = axum::body::Body::from(body).into_response();
        let out = response.headers_mut();
        out.insert(header::CONTENT_TYPE, HeaderValue::from_static(JSON));
        cache::set_headers(out, None, VARY);
        return Ok(response);
    };
    let etag = cache::strong_etag(&[b"episode", id.as_bytes(), completion.as_bytes(), &body]);
    let hit = Cached {
        body,
        etag,
        completion,
        owner: job.owner.clone(),
    };
    reads.insert(Kind::Episode, &id, hit.clone());
    Ok(cache::respond(hit, &headers, JSON, VARY))
}

/// The scenario an episode runs, as resolved when it was submitted: an
/// inline scenario, or the stored or built-in one it named by
/// `scenario_id` (as it was then, even if that scenario has since been
/// deleted). The shape of a scenario request body, so it can be edited and
/// submitted again. Another principal's episode is 404, like an unknown one.
#[utoipa::path(
    get, path = "/v1/episodes/{id}/scenario", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 200, description = "The episode's scenario", body = ScenarioSpec),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_episode_scenario(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<ScenarioSpec>, ApiError> {
    let job = find_job(&state, &caller, &id).await?;
    let payload: EpisodePayload = serde_json::from_value(job.payload)
        .map_err(|e| ApiError::internal(format!("episode {id} payload: {e}")))?;
    Ok(Json(payload.scenario))
}

/// Cancel an episode: a queued one at once, a running one at its next sample.
/// A finished episode is left as it is.
#[utoipa::path(
    post, path = "/v1/episodes/{id}/cancel", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 202, description = "Cancellation requested", body = Episode),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn cancel_episode(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let job =
        super::job_views::cancel_job_of(&state, &caller, JobKind::Episode, "episode", &id).await?;
    Ok((StatusCode::ACCEPTED, Json(from_job(&job)?)))
}

/// Delete a finished episode with its trajectory (an administrator may
/// delete anyone's). A queued or running episode is 409: cancel it first.
#[utoipa::path(
    delete, path = "/v1/episodes/{id}", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Still queued or running", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn delete_episode(
    State(state): State<AppState>,
    caller: Caller,
    axum::Extension(reads): axum::Extension<std::sync::Arc<super::cache::ReadCache>>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    super::job_views::delete_job_of(&state, &caller, &reads, JobKind::Episode, "episode", &id).await
}
