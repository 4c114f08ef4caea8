//! `/v1/controllers`: the built-in defaults (id = kind) and the controllers
//! completed tuning jobs created. Any of them can drive an episode through
//! `controller_id`.

use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::Caller;
use super::error::{ApiError, Json, Problem};
use super::pagination::{List, ListParams, Page, merged_page};
use crate::nav::{ControllerConfig, ControllerKind, ControllerSpec};
use crate::store::{ControllerRecord, Removal, Store};

/// A controller: a kind, its complete parameters, and where it came from.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Controller {
    /// Id for `controller_id` (a built-in's id is its kind).
    pub id: String,
    /// The controller family, e.g. `genetic_fuzzy` or `pure_fuzzy`.
    pub kind: String,
    /// Complete parameters.
    #[schema(value_type = Object)]
    pub params: Value,
    /// Where it came from.
    pub source: ControllerSource,
    /// When it was stored (`null` for built-ins).
    pub created_at: Option<String>,
}

/// Where a controller came from: `"builtin"` (a kind's defaults, part of the
/// server) or `{"tuning_job": "<id>"}` (made by that completed tuning job).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum ControllerSource {
    /// Part of the server.
    Builtin(Builtin),
    /// Made by a tuning job.
    Tuned {
        /// The tuning job's id.
        tuning_job: String,
    },
}

/// The string `"builtin"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Builtin {
    /// A built-in controller.
    Builtin,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_controllers))
        .routes(routes!(get_controller, delete_controller))
}

fn builtin(kind: ControllerKind) -> Controller {
    let defaults = ControllerSpec { kind, params: None }
        .build()
        .map(|c| c.params_json())
        .unwrap_or(Value::Null);
    Controller {
        id: kind.as_str().to_owned(),
        kind: kind.as_str().to_owned(),
        params: defaults,
        source: ControllerSource::Builtin(Builtin::Builtin),
        created_at: None,
    }
}

fn from_record(r: ControllerRecord) -> Result<Controller, ApiError> {
    let source = serde_json::from_value(r.source)
        .map_err(|e| ApiError::internal(format!("controller {} source: {e}", r.id)))?;
    Ok(Controller {
        id: r.id,
        kind: r.kind,
        params: r.params,
        source,
        created_at: Some(r.created_at),
    })
}

/// The stored controller with this id that `caller` may see.
async fn stored(store: &Store, caller: &Caller, id: &str) -> Result<Option<Controller>, ApiError> {
    store
        .get_controller(id)
        .await?
        .filter(|r| caller.may_see(&r.owner))
        .map(from_record)
        .transpose()
}

/// The controller with this id, built and validated for an episode.
pub(super) async fn resolve(
    store: &Store,
    caller: &Caller,
    id: &str,
) -> Result<Option<(Controller, ControllerConfig)>, ApiError> {
    let controller = match ControllerKind::from_name(id) {
        Some(kind) => builtin(kind),
        None => match stored(store, caller, id).await? {
            Some(c) => c,
            None => return Ok(None),
        },
    };
    let kind = ControllerKind::from_name(&controller.kind).ok_or_else(|| {
        ApiError::internal(format!(
            "controller {id} has unknown kind {}",
            controller.kind
        ))
    })?;
    let config = ControllerSpec {
        kind,
        params: Some(controller.params.clone()),
    }
    .build()
    .map_err(|e| ApiError::internal(format!("controller {id} is invalid: {e}")))?;
    Ok(Some((controller, config)))
}

/// List controllers: the built-in defaults first, then tuned ones, newest first.
#[utoipa::path(
    get, path = "/v1/controllers", tag = "controllers",
    params(ListParams),
    responses(
        (status = 200, description = "A page of controllers", body = Page<Controller>),
        (status = 400, description = "Bad limit or cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn list_controllers(
    State(state): State<AppState>,
    caller: Caller,
    list: List,
) -> Result<Json<Page<Controller>>, ApiError> {
    let builtins = ControllerKind::ALL.iter().map(|k| builtin(*k)).collect();
    let store = state.store.clone();
    let sees = caller.sees();
    let page = merged_page(builtins, &list, |req| async move {
        let page = store.list_controllers(sees, &req).await?;
        Ok(crate::store::Page {
            items: page
                .items
                .into_iter()
                .map(from_record)
                .collect::<Result<_, _>>()?,
            next_cursor: page.next_cursor,
        })
    })
    .await?;
    Ok(Json(page))
}

/// One controller, by id (a built-in's id is its kind).
#[utoipa::path(
    get, path = "/v1/controllers/{id}", tag = "controllers",
    params(("id" = String, Path, description = "Controller id, or a kind for its defaults")),
    responses(
        (status = 200, description = "The controller", body = Controller),
        (status = 404, description = "No such controller", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_controller(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<Controller>, ApiError> {
    let found = match ControllerKind::from_name(&id) {
        Some(kind) => Some(builtin(kind)),
        None => stored(&state.store, &caller, &id).await?,
    };
    found
        .map(Json)
        .ok_or_else(|| ApiError::not_found("controller", &id))
}

/// Delete a stored controller (an administrator may delete anyone's). 409
/// while a queued or running job names it, and for a built-in kind. The
/// tuning job that produced it keeps its result, without `controller_id`.
#[utoipa::path(
    delete, path = "/v1/controllers/{id}", tag = "controllers",
    params(("id" = String, Path, description = "Stored controller id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such controller", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A built-in kind, or a queued or running job names it", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn delete_controller(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    if ControllerKind::from_name(&id).is_some() {
        return Err(ApiError::conflict(format!(
            "{id} is a built-in kind; only stored controllers can be deleted"
        )));
    }
    stored(&state.store, &caller, &id)
        .await?
        .ok_or_else(|| ApiError::not_found("controller", &id))?;
    match state.store.delete_controller(&id).await? {
        Removal::Removed => Ok(StatusCode::NO_CONTENT),
        Removal::Missing => Err(ApiError::not_found("controller", &id)),
        Removal::InUse(job) => Err(ApiError::conflict(format!(
            "controller {id} is named by job {job}, which is queued or running; delete it once that job has finished"
        ))),
    }
}
