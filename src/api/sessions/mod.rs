//! `/v1/sessions`: bring your own controller. A client opens a session on a
//! scenario and a seed, then sends velocity commands and gets observations
//! back, over plain HTTP (`step`, `steps`) or a WebSocket (`ws`); the
//! session runs the same stepper, limits, noise and detectors as a built-in
//! controller (`crate::sessions`), and when it ends it is stored as an
//! episode. Here: the HTTP resources and the stepping both transports
//! share; `ws.rs` the WebSocket protocol (its messages are in
//! `docs/SESSIONS.md`); `table.rs` the table of stored episodes that puts a
//! session's beside the built-ins'.

use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

mod table;
mod ws;

use super::AppState;
use super::auth::Caller;
use super::error::{ApiError, Json, Problem};
use crate::robot::RobotSpec;
use crate::scenario::ScenarioSpec;
use crate::sessions::{
    Batch, Command, Entry, Observation, OpenSession, Refusal, Session, SessionSetup,
};
use crate::sim::{DEFAULT_MAX_STEPS, Outcome};
use crate::validation::{FieldError, ValidationErrors};

/// A request to open a session. Give `scenario` or `scenario_id`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"scenario_id": "u", "seed": 1, "name": "my-wall-follower"}))]
pub struct SessionRequest {
    /// An inline scenario object.
    #[serde(default)]
    pub scenario: Option<ScenarioSpec>,
    /// A stored scenario's id or a built-in's name (e.g. `u`).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 200)]
    pub scenario_id: Option<String>,
    /// Robot overrides; given, they replace the scenario's own `robot`.
    #[serde(default)]
    pub robot: Option<RobotSpec>,
    /// Seed of the sensor noise (default 0).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Step limit, 1 to 100 000 (default 30 000); reaching it ends the
    /// episode in `timeout`.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000)]
    pub max_steps: Option<u64>,
    /// The sonars' clip, metres: ranges beyond it read as no echo (`null`).
    /// Above the robot's `min_range` and at most its `max_range` (the
    /// default: all the sonars see, 5 m on the P3-DX).
    #[serde(default)]
    pub sensing_range: Option<f64>,
    /// Your controller's name, recorded in the episode's controller (1–64
    /// characters of `A–Z a–z 0–9 _ . -`; default `external`).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 64, pattern = "^[A-Za-z0-9_.-]{1,64}$")]
    pub name: Option<String>,
}

/// Where a session is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    /// Taking commands.
    Open,
    /// Over and stored as the episode `episode_id`.
    Ended,
}

/// A session.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SessionView {
    /// Its id.
    pub id: String,
    /// Open or ended.
    pub status: SessionStatus,
    /// The stored episode, once ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_id: Option<String>,
    /// How it ended, once ended with an outcome.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<Outcome>,
    /// The controller's name (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The scenario's id, when named by id (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario_id: Option<String>,
    /// Noise seed (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Step limit (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// The sonar clip, metres (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensing_range: Option<f64>,
    /// Commands taken so far (open sessions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub commands: Option<u64>,
    /// The current observation (open sessions, and the answer that opened one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observation: Option<Observation>,
    /// Seconds without a command after which the session expires.
    pub idle_timeout_s: u64,
    /// The most commands in one batch.
    pub max_batch: u64,
    /// The session's WebSocket (`GET`, then see `docs/SESSIONS.md`).
    pub websocket: String,
}

/// The answer to one command.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StepAnswer {
    /// The observation after the command's control cycle.
    pub observation: Observation,
    /// The stored episode, when this cycle ended the session.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_id: Option<String>,
}

/// The answer to a batch.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct BatchAnswer {
    /// One observation per command run; fewer than the commands when the
    /// episode ended (the last one then carries the outcome).
    pub observations: Vec<Observation>,
    /// The stored episode, when the batch ended the session.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_id: Option<String>,
}

/// The recorded commands of an episode that ran as a session, in the shape
/// of a batch body.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RecordedCommands {
    /// Every command the session took, in order (numbers exactly as sent).
    pub commands: Vec<Command>,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_session))
        .routes(routes!(get_session, delete_session))
        .routes(routes!(step_session))
        .routes(routes!(batch_session))
        .routes(routes!(ws::session_ws))
        .routes(routes!(episode_commands))
        .routes(routes!(table::episode_table))
}

fn invalid(pointer: &str, message: impl Into<String>) -> ApiError {
    ApiError::invalid(ValidationErrors(vec![FieldError {
        pointer: pointer.to_owned(),
        message: message.into(),
    }]))
}

fn view_open(state: &AppState, session: &Session) -> SessionView {
    let setup = session.setup();
    let limits = state.sessions.limits();
    SessionView {
        id: session.id.clone(),
        status: SessionStatus::Open,
        episode_id: None,
        outcome: None,
        name: Some(setup.name.clone()),
        scenario_id: setup.scenario_id.clone(),
        seed: Some(setup.seed),
        max_steps: Some(setup.max_steps),
        sensing_range: Some(setup.sensing_range),
        commands: Some(session.commands() as u64),
        observation: Some(session.observation()),
        idle_timeout_s: limits.idle.as_secs(),
        max_batch: limits.max_batch as u64,
        websocket: format!("/v1/sessions/{}/ws", session.id),
    }
}

fn view_ended(
    state: &AppState,
    id: &str,
    episode_id: String,
    outcome: Option<Outcome>,
) -> SessionView {
    let limits = state.sessions.limits();
    SessionView {
        id: id.to_owned(),
        status: SessionStatus::Ended,
        episode_id: Some(episode_id),
        outcome,
        name: None,
        scenario_id: None,
        seed: None,
        max_steps: None,
        sensing_range: None,
        commands: None,
        observation: None,
        idle_timeout_s: limits.idle.as_secs(),
        max_batch: limits.max_batch as u64,
        websocket: format!("/v1/sessions/{id}/ws"),
    }
}

fn ended_conflict(id: &str, episode_id: &str, outcome: Option<Outcome>) -> ApiError {
    let how = outcome.map_or("without an outcome".to_owned(), |o| {
        format!("in {}", o.as_str())
    });
    ApiError::conflict(format!(
        "session {id} has ended {how}; it is stored as episode {episode_id} (/v1/episodes/{episode_id})"
    ))
}

/// The entry `caller` may see (404 for any other).
fn entry_of(state: &AppState, caller: &Caller, id: &str) -> Result<Entry, ApiError> {
    match state.sessions.get(id) {
        Some(Entry::Open(o)) if caller.may_see(&o.owner) => Ok(Entry::Open(o)),
        Some(e @ Entry::Ended { .. }) if matches!(&e, Entry::Ended { owner, .. } if caller.may_see(owner)) => {
            Ok(e)
        }
        _ => Err(ApiError::not_found("session", id)),
    }
}

/// The open session `caller` may use: 404 unknown, 409 ended.
fn open_of(state: &AppState, caller: &Caller, id: &str) -> Result<Arc<OpenSession>, ApiError> {
    match entry_of(state, caller, id)? {
        Entry::Open(o) => Ok(o),
        Entry::Ended {
            episode_id,
            outcome,
            ..
        } => Err(ended_conflict(id, &episode_id, outcome)),
    }
}

/// Open a session.
///
/// Answers 201 with the session and its first observation. Limits:
/// `max_steps` 1–100 000; open sessions per process 64 by default
/// (`serve --max-sessions`, beyond: 503 with `Retry-After`) and per key 8
/// (`--max-sessions-per-key`, beyond: 429); a session without a command
/// for 300 s (`--session-idle-s`) expires and is stored as a cancelled
/// episode. A session lives in the memory of the API process that created
/// it.
#[utoipa::path(
    post, path = "/v1/sessions", tag = "sessions",
    request_body = SessionRequest,
    responses(
        (status = 201, description = "Opened (or, when the start is already terminal, opened and ended)", body = SessionView,
            headers(("Location" = String, description = "The session's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown scenario_id", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, scenario or robot", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "This process holds its cap of open sessions; see Retry-After", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn create_session(
    State(state): State<AppState>,
    caller: Caller,
    Json(request): Json<SessionRequest>,
) -> Result<Response, ApiError> {
    let limits = state.sessions.limits().clone();
    if request.scenario.is_some() && request.scenario_id.is_some() {
        return Err(invalid(
            "/scenario_id",
            "give either scenario or scenario_id, not both",
        ));
    }
    let max_steps = request
        .max_steps
        .unwrap_or(DEFAULT_MAX_STEPS.min(limits.max_steps));
    if !(1..=limits.max_steps).contains(&max_steps) {
        return Err(invalid(
            "/max_steps",
            format!(
                "max_steps must be between 1 and {}, got {max_steps}",
                limits.max_steps
            ),
        ));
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
    let name = request.name.unwrap_or_else(|| "external".to_owned());
    if name.is_empty()
        || name.len() > 64
        || !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b))
    {
        return Err(invalid(
            "/name",
            "name must be 1 to 64 characters of A-Z a-z 0-9 _ . -",
        ));
    }
    let mut spec = match (request.scenario, &request.scenario_id) {
        (Some(spec), _) => spec,
        (None, Some(id)) => {
            super::scenarios::find(&state.store, &caller, id)
                .await?
                .ok_or_else(|| ApiError::unknown_reference("scenario", id, "/scenario_id"))?
                .spec
        }
        (None, None) => {
            return Err(invalid(
                "/scenario",
                "give a scenario object or a scenario_id",
            ));
        }
    };
    let robot_given = request.robot.is_some();
    if let Some(robot) = request.robot {
        spec.robot = Some(robot);
    }
    let scenario = spec.build().map_err(|e| {
        // Robot problems point at the request's own `robot` when it gave one.
        let mut errors = e.under("/scenario");
        if robot_given {
            for f in &mut errors.0 {
                if let Some(rest) = f.pointer.strip_prefix("/scenario/robot") {
                    f.pointer = format!("/robot{rest}");
                }
            }
        }
        ApiError::invalid(errors)
    })?;
    let robot = &scenario.robot;
    let sensing_range = request.sensing_range.unwrap_or(robot.max_range);
    if !(sensing_range.is_finite()
        && sensing_range > robot.min_range
        && sensing_range <= robot.max_range)
    {
        return Err(invalid(
            "/sensing_range",
            format!(
                "sensing_range must be above the robot's min_range ({} m) and at most its max_range ({} m), got {sensing_range}",
                robot.min_range, robot.max_range
            ),
        ));
    }
    super::scenarios::check_storage(&state, &caller).await?;
    let setup = SessionSetup {
        spec,
        scenario_id: request.scenario_id,
        name,
        seed: request.seed.unwrap_or(0),
        max_steps,
        sensing_range,
        stored_every: crate::jobs::stored_stride(max_steps, state.limits.max_stored_samples),
    };
    let id = uuid::Uuid::new_v4().to_string();
    let session = Session::new(id.clone(), caller.owner.clone(), setup, scenario);
    let entry = state
        .sessions
        .open(session, caller.quotas(&state.limits).is_some())
        .map_err(|refusal| match refusal {
            Refusal::Full(cap) => ApiError::sessions_full(cap),
            Refusal::PerKey(cap) => super::job_views::quota_error(
                "open_sessions",
                cap as u64,
                0,
                None,
                format!("this key holds its maximum of {cap} open sessions; end one first"),
            ),
        })?;
    let mut session = entry.session.lock().await;
    let mut view = view_open(&state, &session);
    if session.is_over() {
        // Terminal at the start (e.g. already at the goal): stored at once.
        if let Some((episode_id, outcome)) = end_session(&state, &entry, &mut session, None).await?
        {
            let observation = view.observation.take();
            view = view_ended(&state, &id, episode_id, outcome);
            view.observation = observation;
        }
    }
    drop(session);
    tracing::info!(session_id = %id, "session opened");
    let headers = super::episodes::location(&format!("/v1/sessions/{id}"))?;
    Ok((StatusCode::CREATED, headers, Json(view)).into_response())
}

async fn end_session(
    state: &AppState,
    entry: &OpenSession,
    session: &mut Session,
    why: Option<&str>,
) -> Result<Option<(String, Option<Outcome>)>, ApiError> {
    Ok(crate::sessions::end(&state.sessions, &state.store, entry, session, why).await?)
}

/// One session: an open one with its current observation, or an ended
/// one with its episode (kept for the idle period after it ended). A
/// session its client deleted is gone: 410, the problem naming its episode.
#[utoipa::path(
    get, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The session", body = SessionView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "The client deleted the session; the detail names its episode", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, ApiError> {
    match entry_of(&state, &caller, &id)? {
        Entry::Open(o) => {
            let session = o.session.lock().await;
            Ok(Json(view_open(&state, &session)))
        }
        Entry::Ended {
            episode_id,
            deleted: true,
            ..
        } => Err(ApiError::gone(format!(
            "session {id} was deleted; it is stored as episode {episode_id} (/v1/episodes/{episode_id})"
        ))),
        Entry::Ended {
            episode_id,
            outcome,
            ..
        } => Ok(Json(view_ended(&state, &id, episode_id, outcome))),
    }
}

/// End a session now: it is stored as a cancelled episode (with the
/// trajectory and commands so far). A session that had already ended (or
/// was deleted) answers with its episode, as before; after a DELETE the
/// session is gone (`GET` 410).
#[utoipa::path(
    delete, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "Ended; the view names the episode", body = SessionView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn delete_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, ApiError> {
    if let Entry::Open(o) = entry_of(&state, &caller, &id)? {
        let mut session = o.session.lock().await;
        end_session(
            &state,
            &o,
            &mut session,
            Some("the client deleted the session"),
        )
        .await?;
    }
    state.sessions.mark_deleted(&id);
    match entry_of(&state, &caller, &id)? {
        Entry::Ended {
            episode_id,
            outcome,
            ..
        } => Ok(Json(view_ended(&state, &id, episode_id, outcome))),
        Entry::Open(_) => Err(ApiError::internal("a deleted session is still open")),
    }
}

/// Runs commands on an open session: at most one batch, stopping at the
/// episode's end (which stores it). Shared by HTTP and the WebSocket.
async fn run(
    state: &AppState,
    entry: &OpenSession,
    id: &str,
    commands: &[Command],
) -> Result<(Vec<Observation>, Option<String>), ApiError> {
    let mut session = entry.session.lock().await;
    if !matches!(state.sessions.get(id), Some(Entry::Open(_))) || session.is_over() {
        drop(session);
        return Err(match state.sessions.get(id) {
            Some(Entry::Ended {
                episode_id,
                outcome,
                ..
            }) => ended_conflict(id, &episode_id, outcome),
            _ => ApiError::not_found("session", id),
        });
    }
    entry.touch();
    let mut observations = Vec::with_capacity(commands.len());
    for command in commands {
        observations.push(session.step(*command));
        if session.is_over() {
            break;
        }
    }
    let episode_id = if session.is_over() {
        end_session(state, entry, &mut session, None)
            .await?
            .map(|(episode_id, _)| episode_id)
    } else {
        None
    };
    entry.touch();
    Ok((observations, episode_id))
}

/// Send one command: one control cycle, and the observation after it.
///
/// The command passes the robot's limits like a built-in controller's
/// (clamped to the speed and turn-rate limits, then to the accelerations);
/// non-finite numbers are 422. When the cycle ends the episode, the
/// observation carries the `outcome` and the answer names the stored
/// episode. Subject to the request-rate limit (the WebSocket is not).
#[utoipa::path(
    post, path = "/v1/sessions/{id}/step", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    request_body = Command,
    responses(
        (status = 200, description = "The next observation", body = StepAnswer),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has ended; the detail names its episode", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A non-finite number", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn step_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    Json(command): Json<Command>,
) -> Result<Json<StepAnswer>, ApiError> {
    let entry = open_of(&state, &caller, &id)?;
    command.validate("").map_err(ApiError::invalid)?;
    let (mut observations, episode_id) = run(&state, &entry, &id, &[command]).await?;
    let observation = observations
        .pop()
        .ok_or_else(|| ApiError::internal("a command made no observation"))?;
    Ok(Json(StepAnswer {
        observation,
        episode_id,
    }))
}

/// Send a batch of 1–256 commands, run in order; the answer holds one
/// observation per command run (fewer when the episode ended).
#[utoipa::path(
    post, path = "/v1/sessions/{id}/steps", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    request_body = Batch,
    responses(
        (status = 200, description = "The observations", body = BatchAnswer),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has ended; the detail names its episode", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An empty or too long batch, or a non-finite number", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn batch_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    Json(batch): Json<Batch>,
) -> Result<Json<BatchAnswer>, ApiError> {
    let entry = open_of(&state, &caller, &id)?;
    batch
        .validate(state.sessions.limits().max_batch)
        .map_err(ApiError::invalid)?;
    let (observations, episode_id) = run(&state, &entry, &id, &batch.commands).await?;
    Ok(Json(BatchAnswer {
        observations,
        episode_id,
    }))
}

/// The recorded commands of an episode that ran as a session, as a batch
/// body: open a session with the episode's scenario
/// (`GET /v1/episodes/{id}/scenario`), seed, `max_steps` and
/// `controller.params.sensing_range`, send these commands (in batches of at
/// most 256) and the observations and the stored trajectory are the
/// original's, byte for byte. 409 for an episode of a built-in controller
/// (it exists, but nothing recorded its commands).
#[utoipa::path(
    get, path = "/v1/episodes/{id}/commands", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 200, description = "The commands", body = RecordedCommands),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The episode ran a built-in controller: only a session's episode has recorded commands", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn episode_commands(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<RecordedCommands>, ApiError> {
    super::episodes::find_job(&state, &caller, &id).await?;
    let (count, bytes) = state.store.session_commands(&id).await?.ok_or_else(|| {
        ApiError::conflict(format!(
            "episode {id} ran a built-in controller; only a session's episode has recorded commands"
        ))
    })?;
    let commands = crate::sessions::decode_commands(&bytes, count)
        .ok_or_else(|| ApiError::internal(format!("episode {id}: unreadable commands")))?;
    Ok(Json(RecordedCommands { commands }))
}
