//! The one error type of the HTTP boundary and its RFC 9457 body.
//!
//! Every failure a client can see — a rejected body, an unknown id, a full
//! queue, an unknown route, a bug — leaves the server as
//! `application/problem+json` built here, so clients parse one shape. The
//! [`Json`] extractor wraps axum's so that its rejections (wrong content type,
//! malformed JSON, a body over the limit, unknown fields) become our problems
//! too, with a JSON pointer to the offending field where there is one.
//!
//! Error policy: 4xx answers say exactly what to change; 5xx answers say
//! nothing about internals (the cause goes to the log, under the request id).
//!
//! Every problem names the request it answers: `instance` is the request path
//! and `request_id` the `x-request-id` the answer carries (and the log line of
//! the request). [`problem_context`], a middleware around the whole router,
//! makes both known to [`ApiError::into_response`] and turns the few error
//! answers that axum or a library produce without a problem body (a path
//! segment that is not UTF-8, a file `/docs` does not have) into problems too.
//!
//! Request bodies are strict: besides the shape the handler wants, a body must
//! be one JSON value whose objects never repeat a key (400 naming each repeated
//! key's pointer; see `strict_json`), and it must arrive within the body read
//! timeout (408, and the connection is closed).

mod strict_json;

use std::time::Duration;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde::de::DeserializeOwned;
use utoipa::ToSchema;

use crate::store::{StoreError, Transient};
use crate::validation::ValidationErrors;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An RFC 9457 problem details document.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Problem {
    /// A URI naming the kind of problem (`urn:culdesac:problem:<slug>`).
    #[serde(rename = "type")]
    pub problem_type: String,
    /// A short summary of the kind of problem.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong in this request, as a sentence.
    pub detail: String,
    /// Everything wrong with the request body or parameters, one entry each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldProblem>,
    /// The path of the request this problem answers (RFC 9457 `instance`, a
    /// URI reference without the query), e.g. `/v1/episodes`. Sent in every
    /// problem this server answers with.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false, examples("/v1/episodes"))]
    pub instance: Option<String>,
    /// The request's id: the `x-request-id` of the answer (the client's own,
    /// when its request carried one), under which the server logged the
    /// request. Sent in every problem this server answers with; quote it when
    /// reporting one.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false, examples("1f0e6f2c-8a47-4c41-9a37-6f1f3b2d7c11"))]
    pub request_id: Option<String>,
}

/// One thing wrong with the request.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FieldProblem {
    /// JSON pointer (RFC 6901) into the request body, e.g.
    /// `/scenario/world/obstacles/0/radius` (`""` is the whole body).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pointer: Option<String>,
    /// The query or path parameter at fault, when it is not in the body.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parameter: Option<String>,
    /// A human sentence.
    pub detail: String,
}

/// An error answer: status, problem body, and the headers some statuses need.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    slug: &'static str,
    detail: String,
    errors: Vec<FieldProblem>,
    retry_after_secs: Option<u64>,
    close_connection: bool,
    /// `WWW-Authenticate`, `RateLimit-Policy`, `RateLimit`.
    headers: Vec<(header::HeaderName, HeaderValue)>,
}

/// "there is no scenario with id …", and for a scenario, which ids exist:
/// every built-in name, and where the stored ones are listed (not the ids
/// themselves: they may be many, and some belong to other principals).
fn missing(entity: &str, id: &str) -> String {
    if entity == "scenario" {
        format!(
            "there is no scenario with id {id:?}; the built-in worlds are {}, and GET /v1/scenarios lists the stored ones",
            crate::builtin::known_names()
        )
    } else {
        format!("there is no {entity} with id {id:?}")
    }
}

impl ApiError {
    fn new(status: StatusCode, slug: &'static str, detail: impl Into<String>) -> Self {
        ApiError {
            status,
            slug,
            detail: detail.into(),
            errors: Vec::new(),
            retry_after_secs: None,
            close_connection: false,
            headers: Vec::new(),
        }
    }

    fn with_header(mut self, name: header::HeaderName, value: String) -> Self {
        // Values are built from our own ASCII text; a failure drops the header.
        if let Ok(value) = HeaderValue::from_str(&value) {
            self.headers.push((name, value));
        }
        self
    }

    /// 401 with `WWW-Authenticate`: no key where one is needed, or a key
    /// that is unknown or revoked (`error = "invalid_token"`, RFC 6750).
    pub fn unauthorized(detail: impl Into<String>, error: Option<&str>) -> Self {
        let challenge = match error {
            Some(error) => format!("Bearer realm=\"culdesac\", error=\"{error}\""),
            None => "Bearer realm=\"culdesac\"".to_owned(),
        };
        Self::new(StatusCode::UNAUTHORIZED, "unauthorized", detail)
            .with_header(header::WWW_AUTHENTICATE, challenge)
    }

    /// 403 with `WWW-Authenticate` naming the scope the request needs.
    pub fn forbidden(detail: impl Into<String>, scope: &str) -> Self {
        Self::new(StatusCode::FORBIDDEN, "forbidden", detail).with_header(
            header::WWW_AUTHENTICATE,
            format!("Bearer realm=\"culdesac\", error=\"insufficient_scope\", scope=\"{scope}\""),
        )
    }

    /// 429: a quota or a request-rate limit. `policy` and `limit` are the
    /// IETF `RateLimit-Policy` and `RateLimit` field values; `retry_after`
    /// is set when waiting alone will help.
    pub fn too_many(
        slug: &'static str,
        detail: impl Into<String>,
        policy: String,
        limit: String,
        retry_after: Option<u64>,
    ) -> Self {
        let mut e = Self::new(StatusCode::TOO_MANY_REQUESTS, slug, detail)
            .with_header(header::HeaderName::from_static("ratelimit-policy"), policy)
            .with_header(header::HeaderName::from_static("ratelimit"), limit);
        e.retry_after_secs = retry_after;
        e
    }

    /// 400: the body is not JSON, or a parameter is malformed.
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad-request", detail)
    }

    /// 400 naming a query parameter.
    pub fn bad_parameter(parameter: &str, detail: impl Into<String>) -> Self {
        let detail = detail.into();
        let mut e = Self::bad_request(format!("invalid query parameter {parameter:?}: {detail}"));
        e.errors.push(FieldProblem {
            pointer: None,
            parameter: Some(parameter.to_owned()),
            detail,
        });
        e
    }

    /// 404 for an id nobody stored.
    pub fn not_found(entity: &str, id: &str) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not-found", missing(entity, id))
    }

    /// 404 for an id a request body refers to, with its pointer.
    pub fn unknown_reference(entity: &str, id: &str, pointer: &str) -> Self {
        let mut e = Self::not_found(entity, id);
        e.errors.push(FieldProblem {
            pointer: Some(pointer.to_owned()),
            parameter: None,
            detail: missing(entity, id),
        });
        e
    }

    /// 404 for a path no route serves.
    pub fn no_route(path: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "not-found",
            format!("no resource at {path}; see /openapi.json for the routes"),
        )
    }

    /// 405 for a route that does not take this method.
    pub fn method_not_allowed(method: &str, path: &str) -> Self {
        Self::new(
            StatusCode::METHOD_NOT_ALLOWED,
            "method-not-allowed",
            format!("{path} does not accept {method}; see /openapi.json for the routes"),
        )
    }

    /// 400: objects in the body repeat keys (`found` of them in all; the
    /// first [`strict_json::MAX_REPORTED`] are listed with their pointers).
    fn duplicate_keys(duplicates: Vec<strict_json::Duplicate>, found: usize) -> Self {
        let sentence = |key: &str| {
            format!("the key {key:?} appears twice in the same object; a key may appear only once")
        };
        let detail = match duplicates.as_slice() {
            [one] if found == 1 => format!("{}: {}", one.pointer, sentence(&one.key)),
            listed if listed.len() == found => {
                format!("the body repeats {found} keys, listed in `errors`")
            }
            listed => format!(
                "the body repeats {found} keys; the first {} are listed in `errors`",
                listed.len()
            ),
        };
        let mut e = Self::new(StatusCode::BAD_REQUEST, "duplicate-key", detail);
        e.errors = duplicates
            .into_iter()
            .map(|d| FieldProblem {
                detail: sentence(&d.key),
                pointer: Some(d.pointer),
                parameter: None,
            })
            .collect();
        e
    }

    /// 408 with `Connection: close`: the body did not arrive within `limit`.
    pub fn body_timeout(limit: Duration) -> Self {
        let mut e = Self::new(
            StatusCode::REQUEST_TIMEOUT,
            "request-timeout",
            format!(
                "the request body did not arrive within {}; send it at once, or in faster pieces",
                seconds(limit)
            ),
        );
        e.close_connection = true;
        e
    }

    /// 409: the resource is not in a state that allows this (yet).
    pub fn conflict(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "conflict", detail)
    }

    /// 410: the resource existed and its client removed it.
    pub fn gone(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::GONE, "gone", detail)
    }

    /// 413: the body is larger than the documented limit.
    pub fn payload_too_large(limit: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "payload-too-large",
            format!("request bodies are limited to {limit} bytes"),
        )
    }

    /// 415: the body is not declared as JSON.
    pub fn unsupported_media_type() -> Self {
        Self::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "the request body must be JSON, sent with Content-Type: application/json",
        )
    }

    /// 422 with every field error, pointers relative to the request body.
    pub fn invalid(errors: ValidationErrors) -> Self {
        let detail = match errors.0.as_slice() {
            [one] => format!(
                "{}: {}",
                if one.pointer.is_empty() {
                    "(body)"
                } else {
                    &one.pointer
                },
                one.message
            ),
            many => format!(
                "the request has {} problems, listed in `errors`",
                many.len()
            ),
        };
        let mut e = Self::new(StatusCode::UNPROCESSABLE_ENTITY, "validation", detail);
        e.errors = errors
            .0
            .into_iter()
            .map(|f| FieldProblem {
                pointer: Some(f.pointer),
                parameter: None,
                detail: f.message,
            })
            .collect();
        e
    }

    /// 503 with `Retry-After`: a queue is at its capacity. Counted in
    /// `culdesac_admissions_refused_total{reason="<what>_queue_full"}`.
    pub fn queue_full(what: &str, capacity: u64, retry_after_secs: u64) -> Self {
        crate::metrics::admission_refused(match what {
            "episode" => "episode_queue_full",
            "tuning" => "tuning_queue_full",
            "comparison" => "comparison_queue_full",
            _ => "queue_full",
        });
        let mut e = Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "queue-full",
            format!(
                "the {what} queue holds its maximum of {capacity} queued or running jobs; retry later"
            ),
        );
        e.retry_after_secs = Some(retry_after_secs);
        e
    }

    /// 503: this process holds its cap of open sessions.
    pub fn sessions_full(cap: usize) -> Self {
        crate::metrics::admission_refused("sessions_full");
        let mut e = Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "sessions-full",
            format!("this server holds its maximum of {cap} open sessions; end one or retry later"),
        );
        e.retry_after_secs = Some(5);
        e
    }

    /// 503 while the service is not ready (or shutting down).
    pub fn unavailable(detail: impl Into<String>) -> Self {
        let mut e = Self::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", detail);
        e.retry_after_secs = Some(1);
        e
    }

    /// 500: a stored trajectory chunk this version cannot read (a format it
    /// does not know, a damaged frame; `store::codec`). Names the chunk; the
    /// cause is logged, not sent.
    pub fn unreadable_chunk(episode_id: &str, seq: i64, cause: impl std::fmt::Display) -> Self {
        tracing::error!(job_id = %episode_id, seq, error = %cause, "a stored trajectory chunk cannot be read");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "unreadable-trajectory",
            format!(
                "chunk {seq} of the stored trajectory of episode {episode_id} cannot be read; the cause is in the server's log"
            ),
        )
    }

    /// 500: something that is not the client's fault. The cause is logged,
    /// not sent.
    pub fn internal(cause: impl std::fmt::Display) -> Self {
        tracing::error!(error = %cause, "internal error");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "the server failed to handle the request; the cause is in its log",
        )
    }

    /// The status code.
    pub fn status(&self) -> StatusCode {
        self.status
    }

    /// The problem document, naming the request being answered when there is
    /// one (see `problem_context`).
    pub fn problem(&self) -> Problem {
        let (instance, request_id) = REQUEST
            .try_with(|r| (Some(r.instance.clone()), r.request_id.clone()))
            .unwrap_or_default();
        Problem {
            problem_type: format!("urn:culdesac:problem:{}", self.slug),
            title: self.status.canonical_reason().unwrap_or("Error").to_owned(),
            status: self.status.as_u16(),
            detail: self.detail.clone(),
            errors: self.errors.clone(),
            instance,
            request_id,
        }
    }

    /// A problem for an error answer that came without one (`body` is what it
    /// said, as text): 4xx keep the sentence, 5xx log it and say nothing.
    fn from_bare(status: StatusCode, body: &[u8]) -> Self {
        let text = String::from_utf8_lossy(body);
        let text = text.trim();
        if status.is_server_error() {
            tracing::error!(%status, body = %text, "error answer without a problem body");
            let mut e = Self::new(
                status,
                "internal",
                "the server failed to handle the request; the cause is in its log",
            );
            if status == StatusCode::SERVICE_UNAVAILABLE {
                e.slug = "unavailable";
                e.retry_after_secs = Some(1);
            }
            return e;
        }
        let detail = if text.is_empty() {
            status.canonical_reason().unwrap_or("error").to_owned()
        } else {
            text.to_owned()
        };
        let slug = match status {
            StatusCode::NOT_FOUND => "not-found",
            StatusCode::METHOD_NOT_ALLOWED => "method-not-allowed",
            StatusCode::PAYLOAD_TOO_LARGE => "payload-too-large",
            StatusCode::UNSUPPORTED_MEDIA_TYPE => "unsupported-media-type",
            _ => "bad-request",
        };
        Self::new(status, slug, detail)
    }
}

/// `3 s`, `1.5 s`, `250 ms`.
fn seconds(d: Duration) -> String {
    if d.subsec_millis() == 0 {
        format!("{} s", d.as_secs())
    } else if d.as_secs() == 0 {
        format!("{} ms", d.as_millis())
    } else {
        format!("{} s", d.as_secs_f64())
    }
}

/// The request a problem answers, for [`Problem::instance`] and
/// [`Problem::request_id`].
#[derive(Debug, Clone)]
struct RequestContext {
    instance: String,
    request_id: Option<String>,
}

tokio::task_local! {
    static REQUEST: RequestContext;
}

/// Problem bodies larger than this are not rewritten by [`problem_context`]
/// (no bare error answer comes near it).
const BARE_ERROR_BODY_LIMIT: usize = 64 * 1024;

/// Middleware: runs the request with its path and id known to
/// [`ApiError::into_response`], and gives error answers that have no problem
/// body one. Install it inside the layer that sets `x-request-id`.
pub async fn problem_context(request: Request, next: Next) -> Response {
    let context = RequestContext {
        instance: request.uri().path().to_owned(),
        request_id: request
            .headers()
            .get("x-request-id")
            .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned()),
    };
    REQUEST
        .scope(context, async move {
            let response = next.run(request).await;
            let status = response.status();
            if !(status.is_client_error() || status.is_server_error())
                || is_problem(response.headers().get(header::CONTENT_TYPE))
            {
                return response;
            }
            let (parts, body) = response.into_parts();
            let bytes = axum::body::to_bytes(body, BARE_ERROR_BODY_LIMIT)
                .await
                .unwrap_or_default();
            let mut problem = ApiError::from_bare(status, &bytes);
            problem.close_connection = parts
                .headers
                .get(header::CONNECTION)
                .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"close"));
            let mut answer = problem.into_response();
            for name in [header::ALLOW, header::RETRY_AFTER] {
                if let Some(value) = parts.headers.get(&name) {
                    answer.headers_mut().insert(name, value.clone());
                }
            }
            answer
        })
        .await
}

fn is_problem(content_type: Option<&HeaderValue>) -> bool {
    content_type
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|essence| essence.trim().eq_ignore_ascii_case(PROBLEM_JSON))
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound { entity, id } => ApiError::not_found(entity, &id),
            StoreError::Conflict(detail) => ApiError::conflict(detail),
            StoreError::InvalidCursor => {
                ApiError::bad_parameter("cursor", "not a cursor this server handed out")
            }
            other => match other.transient() {
                Some(Transient::Busy) => {
                    tracing::warn!(error = %other, "database busy: answered 503");
                    let mut e = Self::new(
                        StatusCode::SERVICE_UNAVAILABLE,
                        "database-busy",
                        "the database stayed locked by other writers past its timeout; nothing was written, retry",
                    );
                    e.retry_after_secs = Some(1);
                    e
                }
                Some(Transient::DiskFull) => {
                    tracing::error!(error = %other, "database disk full: answered 507");
                    let mut e = Self::new(
                        StatusCode::INSUFFICIENT_STORAGE,
                        "insufficient-storage",
                        "the database's disk is full: nothing was written, and what is stored is intact; \
                         retry once space is freed",
                    );
                    e.retry_after_secs = Some(30);
                    e
                }
                Some(reason) => {
                    tracing::warn!(error = %other, reason = reason.as_str(), "database unavailable: answered 503");
                    let mut e = Self::new(
                        StatusCode::SERVICE_UNAVAILABLE,
                        "database-unavailable",
                        "the database is unreachable or restarting; retry in a moment (a submission cut \
                         off mid-commit may have landed: look in its list before sending it again)",
                    );
                    e.retry_after_secs = Some(1);
                    e
                }
                None => ApiError::internal(other),
            },
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut response = (self.status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if let Some(secs) = self.retry_after_secs {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        if self.close_connection {
            headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        for (name, value) in self.headers {
            headers.insert(name, value);
        }
        response
    }
}

/// The body size limit, in bytes (8 MiB: a 2048 × 2048 occupancy grid fits).
pub const MAX_BODY_BYTES: usize = 8 * 1024 * 1024;

/// How long a request body may take to arrive, unless the router sets
/// another ([`BodyReadTimeout`]); configuration's constant.
pub use crate::config::DEFAULT_BODY_READ_TIMEOUT;

/// The body read timeout in force, as a request extension (the router inserts
/// the configured one).
#[derive(Debug, Clone, Copy)]
pub struct BodyReadTimeout(pub Duration);

/// A JSON body deserialised into `T`, with our problem answers on failure:
/// 415 unless the content type is JSON, 408 (closing the connection) if the
/// body does not arrive within the [`BodyReadTimeout`], 413 over
/// [`MAX_BODY_BYTES`], 400 for malformed JSON or an object that repeats a
/// key, 422 with a pointer for a wrong shape or an unknown field.
/// As a response, plain `application/json`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Json<T>(pub T);

fn is_json(content_type: Option<&HeaderValue>) -> bool {
    let Some(mime) = content_type.and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let essence = mime
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

impl<T, S> FromRequest<S> for Json<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        if !is_json(req.headers().get(header::CONTENT_TYPE)) {
            return Err(ApiError::unsupported_media_type());
        }
        let timeout = req
            .extensions()
            .get::<BodyReadTimeout>()
            .map_or(DEFAULT_BODY_READ_TIMEOUT, |t| t.0);
        let bytes = tokio::time::timeout(timeout, Bytes::from_request(req, state))
            .await
            .map_err(|_elapsed| ApiError::body_timeout(timeout))?
            .map_err(|rejection| match rejection {
                BytesRejection::FailedToBufferBody(_)
                    if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE =>
                {
                    ApiError::payload_too_large(MAX_BODY_BYTES)
                }
                other => ApiError::bad_request(format!("cannot read the body: {other}")),
            })?;
        let value = strict_json::parse(&bytes).map_err(|e| match e {
            strict_json::StrictError::Malformed(e) => {
                ApiError::bad_request(format!("the body is not valid JSON: {e}"))
            }
            strict_json::StrictError::Duplicates(listed, found) => {
                ApiError::duplicate_keys(listed, found)
            }
        })?;
        let parsed = crate::validation::from_json_value(value).map_err(ApiError::invalid)?;
        Ok(Json(parsed))
    }
}

impl<T: Serialize> IntoResponse for Json<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

impl ApiError {
    /// 406: no representation the client accepts.
    pub fn not_acceptable(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_ACCEPTABLE, "not-acceptable", detail)
    }
}
