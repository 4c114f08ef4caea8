//! `/healthz` (the process serves) and `/readyz` (the database answers and
//! the workers run) — for load balancers, orchestrators and `culdesac
//! healthcheck`.

use std::sync::atomic::Ordering;

use axum::extract::State;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::error::{ApiError, Json, Problem};

/// A health answer.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `"ok"`.
    pub status: String,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
}

/// Liveness: 200 while the process serves requests.
#[utoipa::path(
    get, path = "/healthz", tag = "health",
    responses((status = 200, description = "Serving", body = Health))
)]
async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".to_owned(),
    })
}

/// Readiness: 200 when the database answers and the workers run, else 503
/// (also while shutting down).
#[utoipa::path(
    get, path = "/readyz", tag = "health",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "Not ready", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn readyz(State(state): State<AppState>) -> Result<Json<Health>, ApiError> {
    if state.shutdown.is_cancelled() {
        return Err(ApiError::unavailable("the server is shutting down"));
    }
    if !state.workers_ready.load(Ordering::Acquire) {
        return Err(ApiError::unavailable("the workers are not running"));
    }
    state.store.ping().await.map_err(|e| {
        tracing::warn!(error = %e, "readiness: database ping failed");
        ApiError::unavailable("the database does not answer")
    })?;
    Ok(Json(Health {
        status: "ok".to_owned(),
    }))
}
