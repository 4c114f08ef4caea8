//! `GET /metrics` (Prometheus text format 0.0.4) and the middleware that
//! counts and times every request (see [`crate::metrics`] for the families).
//!
//! The middleware sits outside every other layer, so it records the status
//! the client got (the timeout's 503, a panic's 500 included). Requests are
//! labelled by their route *template* (`/v1/episodes/{id}`), from axum's
//! [`MatchedPath`]; a request no route matched is `route="unmatched"` — never
//! its raw path, which would give every probe its own series. The duration
//! is the time to the response head: a streamed body (SSE, NDJSON) goes on
//! after it and is not timed.

use std::time::Instant;

use axum::Router;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::error::{ApiError, Problem};

/// Middleware: counts and times the request under its route template.
pub(super) async fn record(request: Request, next: Next) -> Response {
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_owned());
    let method = request.method().clone();
    let start = Instant::now();
    let response = next.run(request).await;
    crate::metrics::http_request(
        route.as_deref(),
        method.as_str(),
        response.status().as_u16(),
        start.elapsed(),
    );
    response
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    // Admin scope: `auth::authenticate` requires it for this path.
    OpenApiRouter::new().routes(routes!(metrics))
}

/// The router of `serve --metrics-listen`: `/metrics` only, no auth (it is
/// meant for a private network and the scraper), and not itself counted.
pub fn metrics_only(state: AppState) -> Router {
    Router::new()
        .route("/metrics", get(metrics))
        .with_state(state)
}

/// Prometheus metrics: requests by route, method and status and their
/// durations, jobs by kind and state, simulated steps, GA evaluations,
/// refused admissions, database wait time, build and process.
#[utoipa::path(
    get, path = "/metrics", tag = "health",
    responses(
        (status = 200, description = "The metrics, Prometheus text format 0.0.4", body = String,
         content_type = "text/plain"),
        (status = 503, description = "The database does not answer", body = Problem,
         content_type = "application/problem+json"),
    )
)]
async fn metrics(State(state): State<AppState>) -> Result<Response, ApiError> {
    let counts = state.store.job_counts().await.map_err(|e| {
        tracing::warn!(error = %e, "metrics: counting jobs failed");
        ApiError::unavailable("the database does not answer")
    })?;
    let counts = counts
        .into_iter()
        .map(|(kind, status, n)| (kind.as_str(), status.as_str(), n))
        .collect();
    let text = crate::metrics::render(&counts);
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static(crate::metrics::CONTENT_TYPE),
        )],
        text,
    )
        .into_response())
}
