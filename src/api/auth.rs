//! Who is calling: API keys, scopes, the open mode, and request-rate limits.
//!
//! [`authenticate`] runs on every request under `/v1/` and on `/metrics`:
//!
//! * `Authorization: Bearer cds_…` is looked up by its hash; an unknown or
//!   revoked key is 401 (`WWW-Authenticate: Bearer …, error="invalid_token"`).
//! * Without a key: while no key was ever created the service runs **open**
//!   — the caller is the anonymous administrator, as before keys existed
//!   (the command line refuses to start open on a non-loopback address
//!   unless `--allow-anonymous`). Once a key has existed, a request without
//!   one is 401, or with `--allow-anonymous` the **anonymous principal** with
//!   write scope, which sees only what was made without a key. This holds
//!   after every key is revoked too: the service **fails closed** (keys are
//!   revoked, never deleted, so "a key has existed" cannot become false), and
//!   [`KeyWatch`] logs the change at WARN when a request first sees it.
//! * The scope a request needs: `read` for GET and HEAD, `write` for the
//!   rest, `admin` for `/metrics`; less is 403 naming the scope.
//! * Then the per-key and per-address request-rate limits ([`super::rate`]).
//!
//! The [`Caller`] goes into the request's extensions; handlers take it as an
//! extractor and pass it to what they read and write. Ownership is checked
//! there: another principal's id answers exactly as an unknown id (404).

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use axum::extract::{ConnectInfo, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::AppState;
use super::error::ApiError;
use super::rate::Buckets;
use crate::config::Limits;
use crate::store::{KeyState, Owner, Quotas, Scope, Sees};

/// The caller of a request, as the `authenticate` middleware found it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Caller {
    /// Whose resources these are; empty for the anonymous caller.
    pub owner: Owner,
    /// What it may do.
    pub scope: Scope,
    /// Whether the service is running open (no key exists): one user, and
    /// only the server's quotas apply.
    pub open: bool,
}

impl Caller {
    /// Whose rows its lists show: every row for an administrator.
    pub fn sees(&self) -> Sees<'_> {
        if self.scope == Scope::Admin {
            Sees::Everything
        } else {
            Sees::Owner(self.owner.name.as_deref())
        }
    }

    /// Whether it may see a row owned by `owner`.
    pub fn may_see(&self, owner: &Owner) -> bool {
        self.sees().includes(owner.name.as_deref())
    }

    /// The per-principal quotas that apply to it (none when running open).
    pub fn quotas<'a>(&self, limits: &'a Limits) -> Option<&'a Quotas> {
        (!self.open).then_some(&limits.quotas.per_key)
    }

    /// The caller of a service that runs open.
    fn open_admin() -> Caller {
        Caller {
            owner: Owner::default(),
            scope: Scope::Admin,
            open: true,
        }
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        parts
            .extensions
            .get::<Caller>()
            .cloned()
            .ok_or_else(|| ApiError::internal("no caller: the route is outside authenticate"))
    }
}

/// The last [`KeyState`] this process saw, so that the change into "every
/// key revoked" is logged once, at WARN, by the first request that sees it
/// (and the way back at INFO).
#[derive(Debug)]
pub struct KeyWatch {
    last: std::sync::Mutex<Option<KeyState>>,
    allow_anonymous: bool,
}

impl KeyWatch {
    /// A watch that has seen nothing yet; `allow_anonymous` says what a
    /// request without a key gets once keys exist.
    pub fn new(allow_anonymous: bool) -> Self {
        KeyWatch {
            last: std::sync::Mutex::new(None),
            allow_anonymous,
        }
    }

    /// Records the key state a request (or the start-up) found, logging a
    /// change.
    pub fn saw(&self, now: KeyState) {
        let before = {
            let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
            last.replace(now)
        };
        if before == Some(now) {
            return;
        }
        match now {
            KeyState::AllRevoked if self.allow_anonymous => tracing::warn!(
                "every API key is revoked: requests without a key act as the anonymous \
                 principal (--allow-anonymous); requests with a key are refused (401)"
            ),
            KeyState::AllRevoked => tracing::warn!(
                "every API key is revoked: the service fails closed and answers every \
                 authenticated request 401 until `culdesac keys create` makes a key"
            ),
            KeyState::Active if before == Some(KeyState::AllRevoked) => {
                tracing::info!("an API key is active again: requests with it are served")
            }
            KeyState::Active | KeyState::Never => {}
        }
    }
}

/// The request-rate buckets of a service.
#[derive(Debug)]
pub struct RateBuckets {
    per_key: Option<Buckets>,
    per_address: Option<Buckets>,
    exempt_loopback: bool,
}

impl RateBuckets {
    /// Buckets for these limits.
    pub fn new(limits: &Limits) -> Self {
        let rate = &limits.rate;
        let buckets = |per_second: Option<f64>| {
            per_second
                .filter(|r| *r > 0.0)
                .map(|r| Buckets::new(r, rate.burst))
        };
        RateBuckets {
            per_key: buckets(rate.per_key),
            per_address: buckets(rate.per_address),
            exempt_loopback: rate.exempt_loopback,
        }
    }
}

/// The scope a request needs.
fn needed_scope(method: &Method, path: &str) -> Scope {
    if path == "/metrics" {
        Scope::Admin
    } else if method == Method::GET || method == Method::HEAD {
        Scope::Read
    } else {
        Scope::Write
    }
}

/// Middleware: finds the [`Caller`], checks its scope and its request rate.
pub async fn authenticate(
    State(state): State<AppState>,
    mut request: Request,
    next: Next,
) -> Response {
    let path = request.uri().path();
    if !(path.starts_with("/v1/") || path == "/metrics") {
        return next.run(request).await;
    }
    let needed = needed_scope(request.method(), path);
    let authorization = request.headers().get(header::AUTHORIZATION).cloned();
    let caller = match identify(&state, authorization).await {
        Ok(caller) => caller,
        Err(e) => return e.into_response(),
    };
    if caller.scope < needed {
        return ApiError::forbidden(
            format!(
                "this key has {} scope; the request needs {}",
                caller.scope.as_str(),
                needed.as_str()
            ),
            needed.as_str(),
        )
        .into_response();
    }
    let address = request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|ConnectInfo(a)| a.ip());
    if let Err(e) = check_rate(&state.rate, &caller, address) {
        return e.into_response();
    }
    request.extensions_mut().insert(caller);
    next.run(request).await
}

async fn identify(
    state: &AppState,
    authorization: Option<axum::http::HeaderValue>,
) -> Result<Caller, ApiError> {
    let Some(value) = authorization else {
        let keys = state.store.key_state().await?;
        state.key_watch.saw(keys);
        if keys == KeyState::Never {
            return Ok(Caller::open_admin());
        }
        if state.limits.allow_anonymous {
            return Ok(Caller {
                owner: Owner::default(),
                scope: Scope::Write,
                open: false,
            });
        }
        return Err(match keys {
            KeyState::AllRevoked => ApiError::unauthorized(
                "every API key of this service is revoked, and it does not run open once it has \
                 had a key: create one with `culdesac keys create` and send it as \
                 Authorization: Bearer <token>",
                None,
            ),
            _ => ApiError::unauthorized(
                "this service needs an API key: send Authorization: Bearer <token> \
                 (`culdesac keys create` makes one)",
                None,
            ),
        });
    };
    let token = value
        .to_str()
        .ok()
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, token)| token.trim())
        .ok_or_else(|| {
            ApiError::unauthorized(
                "the Authorization header must be `Bearer <token>`",
                Some("invalid_request"),
            )
        })?;
    let invalid = || ApiError::unauthorized("unknown or revoked API key", Some("invalid_token"));
    if !crate::keys::looks_like_token(token) {
        return Err(invalid());
    }
    let Some(key) = state.store.key_by_hash(&crate::keys::hash(token)).await? else {
        return Err(invalid());
    };
    if key.revoked_at.is_some() {
        // Someone still uses a revoked key: the moment to notice that it
        // may have been the last one.
        state.key_watch.saw(state.store.key_state().await?);
        return Err(invalid());
    }
    Ok(Caller {
        owner: Owner {
            name: Some(key.name),
            key_id: Some(key.id),
        },
        scope: key.scope,
        open: false,
    })
}

fn check_rate(
    rate: &Arc<RateBuckets>,
    caller: &Caller,
    address: Option<std::net::IpAddr>,
) -> Result<(), ApiError> {
    let now = Instant::now();
    if let (Some(buckets), Some(name)) = (&rate.per_key, &caller.owner.name) {
        buckets.take(name, now).map_err(|r| {
            crate::metrics::admission_refused("rate_limit_key");
            ApiError::too_many(
                "rate-limited",
                format!(
                    "too many requests from key {name:?}; retry in {} s",
                    r.retry_after_s
                ),
                buckets.policy("key"),
                format!("\"key\";r=0;t={}", r.retry_after_s),
                Some(r.retry_after_s),
            )
        })?;
    }
    if let (Some(buckets), Some(ip)) = (&rate.per_address, address) {
        if ip.is_loopback() && rate.exempt_loopback {
            return Ok(());
        }
        buckets.take(&ip.to_string(), now).map_err(|r| {
            crate::metrics::admission_refused("rate_limit_address");
            ApiError::too_many(
                "rate-limited",
                format!(
                    "too many requests from {ip}; retry in {} s",
                    r.retry_after_s
                ),
                buckets.policy("address"),
                format!("\"address\";r=0;t={}", r.retry_after_s),
                Some(r.retry_after_s),
            )
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scopes_follow_the_method_and_metrics_is_admin() {
        assert_eq!(needed_scope(&Method::GET, "/v1/episodes"), Scope::Read);
        assert_eq!(needed_scope(&Method::POST, "/v1/episodes"), Scope::Write);
        assert_eq!(
            needed_scope(&Method::DELETE, "/v1/scenarios/x"),
            Scope::Write
        );
        assert_eq!(needed_scope(&Method::GET, "/metrics"), Scope::Admin);
        assert!(Scope::Read < Scope::Write && Scope::Write < Scope::Admin);
    }

    #[test]
    fn an_admin_sees_everything_and_others_their_own() {
        let alice = Caller {
            owner: Owner {
                name: Some("alice".into()),
                key_id: Some("k1".into()),
            },
            scope: Scope::Write,
            open: false,
        };
        let bob = Owner {
            name: Some("bob".into()),
            key_id: None,
        };
        assert!(alice.may_see(&alice.owner));
        assert!(!alice.may_see(&bob));
        assert!(!alice.may_see(&Owner::default()));
        assert!(Caller::open_admin().may_see(&bob));
    }
}
