//! `/v1/scenarios`: user scenarios (stored) and the paper's worlds (built in,
//! listed first, their id is their name).

use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::Caller;
use super::error::{ApiError, Json, Problem};
use super::pagination::{List, ListParams, Page, merged_page};
use crate::scenario::ScenarioSpec;
use crate::store::{Removal, ScenarioRecord, Store};

/// Where a scenario comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioSource {
    /// One of the paper's worlds, part of the server.
    Builtin,
    /// Stored by `POST /v1/scenarios`.
    User,
}

/// A scenario with its id: the scenario object's fields plus `id`, `source`
/// and `created_at`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Scenario {
    /// The id to refer to it by (a built-in's id is its name).
    pub id: String,
    /// Built-in or stored.
    pub source: ScenarioSource,
    /// When it was stored (`null` for built-ins).
    pub created_at: Option<String>,
    /// The scenario itself.
    #[serde(flatten)]
    pub spec: ScenarioSpec,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_scenario, list_scenarios))
        .routes(routes!(get_scenario, delete_scenario))
}

fn builtin(name: &str) -> Option<Scenario> {
    crate::builtin::builtin(name).map(|spec| Scenario {
        id: name.to_owned(),
        source: ScenarioSource::Builtin,
        created_at: None,
        spec,
    })
}

fn from_record(record: ScenarioRecord) -> Result<Scenario, ApiError> {
    let spec: ScenarioSpec = crate::validation::from_json_value(record.document)
        .map_err(|e| ApiError::internal(format!("stored scenario {}: {e}", record.id)))?;
    Ok(Scenario {
        id: record.id,
        source: ScenarioSource::User,
        created_at: Some(record.created_at),
        spec,
    })
}

/// The scenario with this id that `caller` may see: a built-in's name or a
/// stored id (another principal's is `None`, as an unknown id).
pub(super) async fn find(
    store: &Store,
    caller: &Caller,
    id: &str,
) -> Result<Option<Scenario>, ApiError> {
    if let Some(s) = builtin(id) {
        return Ok(Some(s));
    }
    store
        .get_scenario(id)
        .await?
        .filter(|r| caller.may_see(&r.owner))
        .map(from_record)
        .transpose()
}

/// 429 when the caller's or the server's stored bytes quota is reached.
pub(super) async fn check_storage(state: &AppState, caller: &Caller) -> Result<(), ApiError> {
    let limits = &state.limits;
    let refusal = state
        .store
        .check_storage(&caller.owner, caller.quotas(limits), &limits.quotas.server)
        .await?;
    match refusal {
        None => Ok(()),
        Some(r) => Err(super::job_views::refused(
            state,
            "scenario",
            0,
            crate::store::Admitted::OverQuota(r),
        )),
    }
}

/// Store a scenario.
///
/// The body is a scenario object (unknown fields are rejected). It is
/// validated completely — geometry, robot overrides, start and goal clear of
/// obstacles — and every problem is reported with a JSON pointer. Limits:
/// bodies up to 8 MiB; at most 10 000 obstacles, polygons of at most 1 000
/// points; grids of at most 4 194 304 cells (2048 × 2048), sides up to 4096,
/// cells 0.005–10 m; coordinates within ±10 000 m; radii up to 1 000 m;
/// names up to 200 characters.
#[utoipa::path(
    post, path = "/v1/scenarios", tag = "scenarios",
    request_body = ScenarioSpec,
    responses(
        (status = 201, description = "Stored", body = Scenario,
            headers(("Location" = String, description = "The new scenario's URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid scenario or unknown field", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn create_scenario(
    State(state): State<AppState>,
    caller: Caller,
    Json(spec): Json<ScenarioSpec>,
) -> Result<impl IntoResponse, ApiError> {
    spec.build().map_err(ApiError::invalid)?;
    check_storage(&state, &caller).await?;
    let document = serde_json::to_value(&spec).map_err(ApiError::internal)?;
    let record = state
        .store
        .insert_scenario(&caller.owner, spec.name.as_deref(), &document)
        .await?;
    let scenario = from_record(record)?;
    let mut headers = HeaderMap::new();
    let location = format!("/v1/scenarios/{}", scenario.id);
    headers.insert(
        header::LOCATION,
        HeaderValue::from_str(&location).map_err(ApiError::internal)?,
    );
    Ok((StatusCode::CREATED, headers, Json(scenario)))
}

/// List scenarios: the built-in paper worlds first, then stored ones, newest first.
#[utoipa::path(
    get, path = "/v1/scenarios", tag = "scenarios",
    params(ListParams),
    responses(
        (status = 200, description = "A page of scenarios", body = Page<Scenario>),
        (status = 400, description = "Bad limit or cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn list_scenarios(
    State(state): State<AppState>,
    caller: Caller,
    list: List,
) -> Result<Json<Page<Scenario>>, ApiError> {
    let builtins = crate::builtin::NAMES
        .iter()
        .filter_map(|n| builtin(n))
        .collect();
    let store = state.store.clone();
    let sees = caller.sees();
    let page = merged_page(builtins, &list, |req| async move {
        let page = store.list_scenarios(sees, &req).await?;
        Ok(crate::store::Page {
            items: page
                .items
                .into_iter()
                .map(from_record)
                .collect::<Result<Vec<_>, _>>()?,
            next_cursor: page.next_cursor,
        })
    })
    .await?;
    Ok(Json(page))
}

/// One scenario, by id (a built-in's id is its name, e.g. `u`).
#[utoipa::path(
    get, path = "/v1/scenarios/{id}", tag = "scenarios",
    params(("id" = String, Path, description = "Scenario id or built-in name")),
    responses(
        (status = 200, description = "The scenario", body = Scenario),
        (status = 404, description = "No such scenario", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_scenario(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<Scenario>, ApiError> {
    find(&state.store, &caller, &id)
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("scenario", &id))
}

/// Delete a stored scenario (an administrator may delete anyone's). 409
/// while a queued or running job names it, and for a built-in world.
/// Episodes that ran on it keep their own copy.
#[utoipa::path(
    delete, path = "/v1/scenarios/{id}", tag = "scenarios",
    params(("id" = String, Path, description = "Stored scenario id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such scenario", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A built-in world, or a queued or running job names it", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn delete_scenario(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    if builtin(&id).is_some() {
        return Err(ApiError::conflict(format!(
            "{id} is a built-in world; only stored scenarios can be deleted"
        )));
    }
    find(&state.store, &caller, &id)
        .await?
        .ok_or_else(|| ApiError::not_found("scenario", &id))?;
    match state.store.delete_scenario(&id).await? {
        Removal::Removed => Ok(StatusCode::NO_CONTENT),
        Removal::Missing => Err(ApiError::not_found("scenario", &id)),
        Removal::InUse(job) => Err(ApiError::conflict(format!(
            "scenario {id} is named by job {job}, which is queued or running; delete it once that job has finished"
        ))),
    }
}
