//! What the three job resources (episodes, tuning jobs, comparisons) share:
//! finding a job of one kind by id, a page of them turned into their wire
//! views, cancelling one, and what their event streams share: reading a
//! reconnecting stream's `Last-Event-ID`, and the `shutdown` event that ends
//! a live stream when the server stops. Each resource keeps its own
//! handlers, because each carries its own OpenAPI annotations.

use super::AppState;
use super::auth::Caller;
use super::error::ApiError;
use super::pagination::{List, Page, stored_page};
use crate::store::{JobKind, JobRecord, Removal};

/// The job of `kind` with this id that `caller` may see; a 404 naming `noun`
/// for any other job, another principal's, or none.
pub(super) async fn find_job_of(
    state: &AppState,
    caller: &Caller,
    kind: JobKind,
    noun: &str,
    id: &str,
) -> Result<JobRecord, ApiError> {
    match state.store.get_job(id).await? {
        Some(job) if job.kind == kind && caller.may_see(&job.owner) => Ok(job),
        _ => Err(ApiError::not_found(noun, id)),
    }
}

/// One page of the jobs of `kind` that `caller` sees, newest first, each
/// through `view`.
pub(super) async fn job_page<T>(
    state: &AppState,
    caller: &Caller,
    kind: JobKind,
    list: &List,
    view: fn(&JobRecord) -> Result<T, ApiError>,
) -> Result<Page<T>, ApiError> {
    let sees = caller.sees();
    let page = stored_page(list, |req| async move {
        state.store.list_jobs(Some(kind), sees, &req).await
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
    caller: &Caller,
    kind: JobKind,
    noun: &str,
    id: &str,
) -> Result<JobRecord, ApiError> {
    find_job_of(state, caller, kind, noun, id).await?;
    state.store.request_cancel(id).await?;
    state.hub.notify_cancel(id);
    find_job_of(state, caller, kind, noun, id).await
}

/// Deletes a finished job of `kind` that `caller` may see: 204, 404 as for
/// an unknown id, 409 while it is queued or running. Its cached answers go
/// with it.
pub(super) async fn delete_job_of(
    state: &AppState,
    caller: &Caller,
    reads: &super::cache::ReadCache,
    kind: JobKind,
    noun: &str,
    id: &str,
) -> Result<axum::http::StatusCode, ApiError> {
    find_job_of(state, caller, kind, noun, id).await?;
    match state.store.delete_job(kind, id).await? {
        Removal::Removed => {
            reads.evict(id);
            tracing::info!(job_id = %id, "{noun} deleted");
            Ok(axum::http::StatusCode::NO_CONTENT)
        }
        Removal::Missing => Err(ApiError::not_found(noun, id)),
        Removal::InUse(_) => Err(ApiError::conflict(format!(
            "{noun} {id} is still queued or running; cancel it first, then delete it"
        ))),
    }
}

/// Queues a job of `kind` for `caller` if its queue has room (`capacity`,
/// else 503) and the caller's and the server's quotas allow `steps` more
/// (else 429); see [`crate::store::Store::admit`].
pub(super) async fn admit(
    state: &AppState,
    caller: &Caller,
    kind: JobKind,
    capacity: u64,
    steps: u64,
    payload: &serde_json::Value,
) -> Result<JobRecord, ApiError> {
    let limits = &state.limits;
    let admission = crate::store::Admission {
        capacity,
        owner: &caller.owner,
        owner_quotas: caller.quotas(limits),
        server_quotas: &limits.quotas.server,
        steps,
    };
    match state.store.admit(kind, payload, &admission).await? {
        crate::store::Admitted::Job(job) => Ok(*job),
        refusal => Err(refused(state, kind.as_str(), capacity, refusal)),
    }
}

/// Answers a refused admission: 503 for a full queue, 429 for a quota.
pub(super) fn refused(
    state: &AppState,
    kind_noun: &str,
    capacity: u64,
    refusal: crate::store::Admitted,
) -> ApiError {
    use crate::store::{Admitted, Quota, QuotaScope};
    match refusal {
        Admitted::Job(job) => ApiError::internal(format!("job {} was admitted", job.id)),
        Admitted::QueueFull => {
            ApiError::queue_full(kind_noun, capacity, state.limits.retry_after_secs)
        }
        Admitted::OverQuota(r) => {
            let whose = match r.scope {
                QuotaScope::Owner => "this key's",
                QuotaScope::Server => "the server's",
            };
            let name = match r.scope {
                QuotaScope::Owner => r.quota.as_str().to_owned(),
                QuotaScope::Server => format!("server_{}", r.quota.as_str()),
            };
            let detail = match r.quota {
                Quota::ActiveJobs => format!(
                    "{whose} quota of {} queued or running jobs is reached; retry when one finishes",
                    r.limit
                ),
                Quota::StepsPerDay => format!(
                    "{whose} quota of {} episode steps per 24 hours would be exceeded ({} with this request)",
                    r.limit, r.used
                ),
                Quota::StoredBytes => format!(
                    "{whose} quota of {} stored bytes is reached ({} stored); delete episodes or scenarios to make room",
                    r.limit, r.used
                ),
            };
            quota_error(
                &name,
                r.limit,
                r.limit.saturating_sub(r.used),
                r.retry_after_s,
                detail,
            )
        }
    }
}

/// A 429 for the quota `name` of `limit`, with `remaining` left.
pub(super) fn quota_error(
    name: &str,
    limit: u64,
    remaining: u64,
    retry_after_s: Option<u64>,
    detail: String,
) -> ApiError {
    // `name` is one of the quotas above (never client text): a bounded label.
    crate::metrics::admission_refused(&format!("quota_{name}"));
    let window = match name.trim_start_matches("server_") {
        "steps_per_day" => ";w=86400",
        _ => "",
    };
    let reset = retry_after_s.map(|t| format!(";t={t}")).unwrap_or_default();
    ApiError::too_many(
        "quota-exceeded",
        detail,
        format!("\"{name}\";q={limit}{window}"),
        format!("\"{name}\";r={remaining}{reset}"),
        retry_after_s,
    )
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
