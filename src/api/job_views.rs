//! What the three job resources (episodes, tuning jobs, comparisons) share:
//! finding a job of one kind by id, a page of them turned into their wire
//! views, cancelling one, and what their event streams share: reading a
//! reconnecting stream's `Last-Event-ID`, and the `shutdown` event that ends
//! a live stream when the server stops. Each resource keeps its own
//! handlers, because each carries its own OpenAPI annotations.

use super::AppState;
use super::error::ApiError;
use super::pagination::{List, Page, stored_page};
use crate::store::{JobKind, JobRecord};

/// The job of `kind` with this id; a 404 naming `noun` for any other job or none.
pub(super) async fn find_job_of(
    state: &AppState,
    kind: JobKind,
    noun: &str,
    id: &str,
) -> Result<JobRecord, ApiError> {
    match state.store.get_job(id).await? {
        Some(job) if job.kind == kind => Ok(job),
        _ => Err(ApiError::not_found(noun, id)),
    }
}

/// One page of the jobs of `kind`, newest first, each through `view`.
pub(super) async fn job_page<T>(
    state: &AppState,
    kind: JobKind,
    list: &List,
    view: fn(&JobRecord) -> Result<T, ApiError>,
) -> Result<Page<T>, ApiError> {
    let page = stored_page(list, |req| async move {
        state.store.list_jobs(Some(kind), &req).await
    })
    .await?;
    Ok(Page {
        items: page.items.iter().map(view).collect::<Result<_, _>>()?,
        next_cursor: page.next_cursor,
    })
}

/// Requests cancellation of the job of `kind` (a queued one is cancelled at
/// once, a running one at its next safe point) and returns the job as it is now.
pub(super) async fn cancel_job_of(
    state: &AppState,
    kind: JobKind,
    noun: &str,
    id: &str,
) -> Result<JobRecord, ApiError> {
    find_job_of(state, kind, noun, id).await?;
    state.store.request_cancel(id).await?;
    state.hub.notify_cancel(id);
    find_job_of(state, kind, noun, id).await
}

/// The `Last-Event-ID` a reconnecting SSE client sent, if it is a number.
pub(super) fn last_event_id<N: std::str::FromStr>(headers: &axum::http::HeaderMap) -> Option<N> {
    headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<N>().ok())
}

/// How long a client should wait before reconnecting after a `shutdown`
/// event, seconds (also the event's SSE `retry`).
pub(super) const SHUTDOWN_RETRY_AFTER_SECS: u64 = 3;

/// The last event of a live stream cut by a server shutdown, so that a
/// client can tell it from the end of the job: `event: shutdown`, `retry`,
/// and `{"reason": "server shutting down", "retry_after_s": 3}`. It has no
/// `id`, so a client's `Last-Event-ID` stays that of the last event it
/// received, and reconnecting with it continues exactly there.
pub(super) fn shutdown_event() -> axum::response::sse::Event {
    axum::response::sse::Event::default()
        .event("shutdown")
        .retry(std::time::Duration::from_secs(SHUTDOWN_RETRY_AFTER_SECS))
        .data(
            serde_json::json!({
                "reason": "server shutting down",
                "retry_after_s": SHUTDOWN_RETRY_AFTER_SECS,
            })
            .to_string(),
        )
}
