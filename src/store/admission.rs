//! What the service needs beyond the plain queue: admission control that
//! cannot overshoot, and handing a job back on a graceful shutdown.
//!
//! * [`Store::admit`] checks the queue's capacity and the caller's quotas and
//!   inserts in one transaction (`BEGIN IMMEDIATE` on SQLite; on PostgreSQL
//!   one that first takes the advisory lock serialising admissions, see the
//!   [store docs](super)), so concurrent requests can
//!   never push the queue or a quota past its documented limit (a count
//!   followed by a separate insert could), and a refused request writes
//!   nothing.
//! * [`Store::release`] puts a running job back in the queue at once, keeping
//!   its checkpoint, when its worker stops for a shutdown rather than a
//!   failure. Waiting for the lease to expire would also work (the reaper
//!   requeues it), but would delay the restart's resume by a lease. The
//!   release gives the attempt back (`max_attempts + 1`), so planned restarts
//!   never exhaust a job's retries.
//!
//! # How usage is counted
//!
//! * **Active jobs**: the owner's queued plus running jobs of every kind.
//! * **Steps per day**: over the last 24 hours (by submission time), the
//!   owner's episodes count their `max_steps` while queued or running (a
//!   reservation: they may use all of it), the steps they simulated once
//!   completed, and the samples they stored times their `stored_every` once
//!   failed or cancelled (close to the steps simulated before they
//!   stopped). Tuning jobs are bounded by evaluations per job instead,
//!   comparisons by their run limit.
//! * **Stored bytes**: the owner's trajectory chunks plus scenario documents.
//!   Admission refuses once usage has reached the quota; an episode admitted
//!   just below it can go over by its own trajectory, which the server's
//!   stored-samples cap bounds.

use serde_json::Value;

use super::begin_write;
use super::jobs::{self, JobKind, JobRecord};
use super::lease::LeaseToken;
use super::{DbPool, Owner, Sees, Store, StoreError, clock};

/// One set of quotas; `None` is unlimited.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Quotas {
    /// Queued plus running jobs, of every kind.
    pub active_jobs: Option<u64>,
    /// Episode steps per rolling 24 hours.
    pub steps_per_day: Option<u64>,
    /// Bytes of trajectories and scenario documents stored.
    pub stored_bytes: Option<u64>,
}

/// What one request asks of admission.
#[derive(Clone, Debug)]
pub struct Admission<'a> {
    /// Queued plus running jobs of this kind the server takes (beyond: 503).
    pub capacity: u64,
    /// Who submits it.
    pub owner: &'a Owner,
    /// The owner's quotas; `None` when the caller has none (the open,
    /// single-user mode).
    pub owner_quotas: Option<&'a Quotas>,
    /// The server's quotas, over every owner.
    pub server_quotas: &'a Quotas,
    /// Steps the job may simulate, counted against steps per day (an
    /// episode's `max_steps`; 0 for other kinds).
    pub steps: u64,
}

/// The answer of [`Store::admit`].
#[derive(Clone, Debug, PartialEq)]
pub enum Admitted {
    /// Queued.
    Job(Box<JobRecord>),
    /// The queue of this kind is at its capacity.
    QueueFull,
    /// A quota would be exceeded.
    OverQuota(QuotaRefusal),
}

/// Which quota refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quota {
    /// Queued plus running jobs.
    ActiveJobs,
    /// Episode steps per 24 hours.
    StepsPerDay,
    /// Stored bytes.
    StoredBytes,
}

impl Quota {
    /// Its name in problems, metrics and `RateLimit` headers.
    pub fn as_str(self) -> &'static str {
        match self {
            Quota::ActiveJobs => "active_jobs",
            Quota::StepsPerDay => "steps_per_day",
            Quota::StoredBytes => "stored_bytes",
        }
    }
}

/// Whose quota refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QuotaScope {
    /// The caller's principal.
    Owner,
    /// The whole server.
    Server,
}

/// Why a request was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct QuotaRefusal {
    /// The quota.
    pub quota: Quota,
    /// The caller's or the server's.
    pub scope: QuotaScope,
    /// Its limit.
    pub limit: u64,
    /// The usage it was checked against (with the request, for steps).
    pub used: u64,
    /// When usage will next fall, seconds, if time alone frees it.
    pub retry_after_s: Option<u64>,
}

/// Usage against each quota.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Usage {
    /// Queued plus running jobs.
    pub active_jobs: u64,
    /// Episode steps over the last 24 hours.
    pub steps_today: u64,
    /// Stored bytes.
    pub stored_bytes: u64,
}

const DAY: time::Duration = time::Duration::DAY;

// The usage queries are macros, not functions, so that one text serves a
// connection of either backend (see `with_pool!`): `$conn` is `&mut *tx` or a
// pooled connection.

/// Queued plus running jobs `$sees` includes.
macro_rules! active_jobs {
    ($conn:expr, $pool:expr, $sees:expr) => {{
        let sees: Sees<'_> = $sees;
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE ($1 OR owner IS NOT DISTINCT FROM $2)
             AND status IN ('queued', 'running')",
        )
        .bind(sees.all())
        .bind(sees.owner())
        .fetch_one($conn)
        .await?;
        u64::try_from(n).unwrap_or(0)
    }};
}

/// The steps-per-day query around a backend's JSON field access: an
/// episode's `max_steps`, its result's `metrics.steps`, its `stored_every`.
macro_rules! steps_sql {
    ($max_steps:literal, $steps:literal, $stored_every:literal) => {
        concat!(
            "SELECT CAST(COALESCE(SUM(CASE
                    WHEN j.status IN ('queued', 'running') THEN ",
            $max_steps,
            "
                    WHEN j.status = 'completed' THEN COALESCE(",
            $steps,
            ", 0)
                    ELSE COALESCE(t.sample_count, 0) * COALESCE(",
            $stored_every,
            ", 1) END), 0) AS BIGINT),
                MIN(j.created_at)
             FROM jobs j LEFT JOIN trajectories t ON t.job_id = j.id
             WHERE j.kind = 'episode' AND ($1 OR j.owner IS NOT DISTINCT FROM $2)
               AND j.created_at > $3"
        )
    };
}

/// Steps over the 24 hours before `$now`, and the oldest counted episode's
/// submission time.
macro_rules! steps_today {
    ($conn:expr, $pool:expr, $sees:expr, $now:expr) => {{
        let sees: Sees<'_> = $sees;
        let now: time::OffsetDateTime = $now;
        let (steps, oldest): (i64, Option<String>) = sqlx::query_as($pool.pick(
            steps_sql!(
                "json_extract(j.payload, '$.max_steps')",
                "json_extract(j.result, '$.metrics.steps')",
                "json_extract(j.payload, '$.stored_every')"
            ),
            steps_sql!(
                "(j.payload::jsonb->>'max_steps')::bigint",
                "(j.result::jsonb->'metrics'->>'steps')::bigint",
                "(j.payload::jsonb->>'stored_every')::bigint"
            ),
        ))
        .bind(sees.all())
        .bind(sees.owner())
        .bind(clock::format(now - DAY))
        .fetch_one($conn)
        .await?;
        (u64::try_from(steps).unwrap_or(0), oldest)
    }};
}

/// Bytes of trajectories and scenario documents `$sees` includes.
macro_rules! stored_bytes {
    ($conn:expr, $pool:expr, $sees:expr) => {{
        let sees: Sees<'_> = $sees;
        let n: i64 = sqlx::query_scalar(
            "SELECT CAST((SELECT COALESCE(SUM(t.byte_count), 0) FROM trajectories t
                     JOIN jobs j ON j.id = t.job_id
                     WHERE ($1 OR j.owner IS NOT DISTINCT FROM $2))
                  + (SELECT COALESCE(SUM(length(document)), 0) FROM scenarios
                     WHERE ($1 OR owner IS NOT DISTINCT FROM $2)) AS BIGINT)",
        )
        .bind(sees.all())
        .bind(sees.owner())
        .fetch_one($conn)
        .await?;
        u64::try_from(n).unwrap_or(0)
    }};
}

/// The first quota of `$quotas` that the request would exceed.
macro_rules! check_quotas {
    ($conn:expr, $pool:expr, $scope:expr, $quotas:expr, $sees:expr, $steps:expr, $now:expr) => {{
        let scope: QuotaScope = $scope;
        let quotas: &Quotas = $quotas;
        let sees: Sees<'_> = $sees;
        let steps: u64 = $steps;
        let now: time::OffsetDateTime = $now;
        let refuse = |quota, limit, used, retry_after_s| {
            Some(QuotaRefusal {
                quota,
                scope,
                limit,
                used,
                retry_after_s,
            })
        };
        let mut refusal = None;
        if let Some(limit) = quotas.active_jobs {
            let used = active_jobs!(&mut *$conn, $pool, sees);
            if used >= limit {
                // A job finishing frees a slot; no time is known, so the
                // queue's usual hint.
                refusal = refuse(Quota::ActiveJobs, limit, used, Some(2));
            }
        }
        if let (None, Some(limit), true) = (&refusal, quotas.steps_per_day, steps > 0) {
            let (used, oldest) = steps_today!(&mut *$conn, $pool, sees, now);
            if used.saturating_add(steps) > limit {
                // The oldest counted episode leaves the window first.
                let retry = oldest
                    .and_then(|t| clock::parse(&t))
                    .map(|t| (t + DAY - now).whole_seconds().max(1))
                    .and_then(|s| u64::try_from(s).ok());
                refusal = refuse(Quota::StepsPerDay, limit, used + steps, retry);
            }
        }
        if let (None, Some(limit)) = (&refusal, quotas.stored_bytes) {
            let used = stored_bytes!(&mut *$conn, $pool, sees);
            if used >= limit {
                refusal = refuse(Quota::StoredBytes, limit, used, None);
            }
        }
        refusal
    }};
}

impl Store {
    /// Queues a job if the queue of its kind has room and the owner's and the
    /// server's quotas allow it, all in one transaction (see the module docs
    /// for how usage is counted). A refusal stores nothing.
    pub async fn admit(
        &self,
        kind: JobKind,
        payload: &Value,
        admission: &Admission<'_>,
    ) -> Result<Admitted, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "admit").await?;
        // Serialise admissions (see the store docs): the counts below stay
        // true until this transaction's insert commits.
        lock_inserts!(pool, tx);
        let active: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE kind = $1 AND status IN ('queued', 'running')",
        )
        .bind(kind.as_str())
        .fetch_one(&mut *tx)
        .await?;
        if u64::try_from(active).unwrap_or(0) >= admission.capacity {
            tx.rollback().await?;
            return Ok(Admitted::QueueFull);
        }
        let now = time::OffsetDateTime::now_utc();
        let checks = [
            (QuotaScope::Owner, admission.owner_quotas),
            (QuotaScope::Server, Some(admission.server_quotas)),
        ];
        for (scope, quotas) in checks {
            let Some(quotas) = quotas else { continue };
            let owner = match scope {
                QuotaScope::Owner => Sees::Owner(admission.owner.name.as_deref()),
                QuotaScope::Server => Sees::Everything,
            };
            if let Some(refusal) =
                check_quotas!(&mut *tx, pool, scope, quotas, owner, admission.steps, now)
            {
                tx.rollback().await?;
                return Ok(Admitted::OverQuota(refusal));
            }
        }
        let (id, now) = clock::new_row();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, kind, status, payload, priority, max_attempts,
                               created_at, updated_at, owner, owner_key)
             VALUES ($1, $2, 'queued', $3, 0, 3, $4, $4, $5, $6)
             RETURNING ",
            job_columns!()
        ))
        .bind(id)
        .bind(kind.as_str())
        .bind(clock::json_text(payload))
        .bind(now)
        .bind(admission.owner.name.as_deref())
        .bind(admission.owner.key_id.as_deref())
        .fetch_one(&mut *tx)
        .await?;
        let job = jobs::from_row(&row)?;
        tx.commit().await?;
        Ok(Admitted::Job(Box::new(job)))
        })
    }

    /// The stored bytes quota alone, for storing scenarios (which are not
    /// jobs): `Some` refusal when the owner's or the server's usage has
    /// reached its quota.
    pub async fn check_storage(
        &self,
        owner: &Owner,
        owner_quotas: Option<&Quotas>,
        server_quotas: &Quotas,
    ) -> Result<Option<QuotaRefusal>, StoreError> {
        with_pool!(self, pool => {
        let mut conn = pool.acquire().await?;
        let checks = [
            (
                QuotaScope::Owner,
                owner_quotas,
                Sees::Owner(owner.name.as_deref()),
            ),
            (QuotaScope::Server, Some(server_quotas), Sees::Everything),
        ];
        for (scope, quotas, sees) in checks {
            let Some(limit) = quotas.and_then(|q| q.stored_bytes) else {
                continue;
            };
            let used = stored_bytes!(&mut *conn, pool, sees);
            if used >= limit {
                return Ok(Some(QuotaRefusal {
                    quota: Quota::StoredBytes,
                    scope,
                    limit,
                    used,
                    retry_after_s: None,
                }));
            }
        }
        Ok(None)
        })
    }

    /// What `owner` uses now, against each quota.
    pub async fn usage(&self, sees: Sees<'_>) -> Result<Usage, StoreError> {
        let now = time::OffsetDateTime::now_utc();
        with_pool!(self, pool => {
            let mut conn = pool.acquire().await?;
            Ok(Usage {
                active_jobs: active_jobs!(&mut *conn, pool, sees),
                steps_today: steps_today!(&mut *conn, pool, sees, now).0,
                stored_bytes: stored_bytes!(&mut *conn, pool, sees),
            })
        })
    }

    /// Hands a running job back to the queue (its worker is shutting down),
    /// keeping checkpoint and progress; a pending cancel request is honoured
    /// instead. `false` if the lease is lost.
    pub async fn release(&self, id: &str, token: &LeaseToken) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => sqlx::query(
            "UPDATE jobs SET
                 status = CASE cancel_requested WHEN 1 THEN 'cancelled' ELSE 'queued' END,
                 finished_at = CASE cancel_requested WHEN 1 THEN $3 ELSE finished_at END,
                 max_attempts = max_attempts + 1,
                 lease_token = NULL, lease_expires_at = NULL, updated_at = $3
             WHERE id = $1 AND lease_token = $2 AND status = 'running'",
        )
        .bind(id)
        .bind(token.as_str())
        .bind(clock::now())
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }
}
