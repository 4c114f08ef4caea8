//! The job queue, seen from the HTTP side: enqueue, read, list, cancel.
//!
//! Every kind of background work is a row of the one `jobs` table; the worker
//! side (claim, heartbeat, completion, the reaper) is in `lease.rs`.
//!
//! Status moves only forward, except for the reaper's requeue:
//!
//! ```text
//! queued ──claim──▶ running ──complete──▶ completed
//!   │                 │ ├────fail──────▶ failed
//!   │                 │ └──ack cancel──▶ cancelled
//!   │                 └──lease expired (reaper)──▶ queued, or failed after max_attempts,
//!   │                                              or cancelled if cancel was requested
//!   └──cancel──▶ cancelled
//! ```

use std::fmt;

use serde_json::Value;

use super::begin_write;
use super::page::Keyset;
use super::{DbPool, Owner, Page, PageRequest, RowExt, Sees, Store, StoreError, clock};

/// What a job does. Stored as plain text so a new kind needs no migration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobKind {
    /// Simulate one episode and store its trajectory.
    Episode,
    /// Tune a controller with the genetic algorithm.
    Tuning,
    /// Compare controllers over a set of episodes.
    Comparison,
}

impl JobKind {
    /// Every kind, for workers that take any job.
    pub const ALL: [JobKind; 3] = [JobKind::Episode, JobKind::Tuning, JobKind::Comparison];

    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Episode => "episode",
            JobKind::Tuning => "tuning",
            JobKind::Comparison => "comparison",
        }
    }

    /// The kind with this stored name.
    pub fn from_name(name: &str) -> Option<JobKind> {
        JobKind::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

impl fmt::Display for JobKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobStatus {
    /// Waiting for a worker.
    Queued,
    /// Held by a worker under a lease.
    Running,
    /// Finished with a result.
    Completed,
    /// Finished with an error.
    Failed,
    /// Stopped on request.
    Cancelled,
}

impl JobStatus {
    /// Every status.
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Completed,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    /// The status with this stored name.
    pub fn from_name(name: &str) -> Option<JobStatus> {
        JobStatus::ALL.into_iter().find(|s| s.as_str() == name)
    }

    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Completed => "completed",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// Whether the job is finished for good.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStatus::Completed | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

impl fmt::Display for JobStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How to enqueue a job.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnqueueOptions {
    /// Higher runs first; equal priorities run oldest first.
    pub priority: i32,
    /// A client-chosen key, unique across all jobs: enqueueing again with the
    /// same key returns the existing job instead of a new one.
    pub idempotency_key: Option<String>,
    /// Claims allowed before a job whose lease keeps expiring is failed
    /// (clamped to at least 1).
    pub max_attempts: u32,
    /// Who is enqueueing it.
    pub owner: Owner,
}

impl Default for EnqueueOptions {
    fn default() -> Self {
        EnqueueOptions {
            priority: 0,
            idempotency_key: None,
            max_attempts: 3,
            owner: Owner::default(),
        }
    }
}

/// The outcome of [`Store::enqueue`].
#[derive(Clone, Debug, PartialEq)]
pub struct Enqueued {
    /// The job: new, or the one stored earlier under the same idempotency key.
    pub job: JobRecord,
    /// `false` when an earlier job with the same idempotency key was returned.
    pub created: bool,
}

/// A job as stored (the lease token is never part of it).
#[derive(Clone, Debug, PartialEq)]
pub struct JobRecord {
    /// Generated id (UUIDv7; UUIDv4 in rows stored by earlier versions).
    pub id: String,
    /// What the job does.
    pub kind: JobKind,
    /// Where it is in its life.
    pub status: JobStatus,
    /// The request, as enqueued.
    pub payload: Value,
    /// The result, once completed.
    pub result: Option<Value>,
    /// Why it failed (or what the reaper concluded).
    pub error: Option<String>,
    /// Last progress a worker reported.
    pub progress: Option<Value>,
    /// Higher runs first.
    pub priority: i32,
    /// Claims so far; the current (or last) claim is attempt number `attempts`.
    pub attempts: u32,
    /// Claims allowed before a job whose lease keeps expiring is failed.
    pub max_attempts: u32,
    /// A cancel was requested while it ran.
    pub cancel_requested: bool,
    /// The idempotency key it was enqueued with.
    pub idempotency_key: Option<String>,
    /// The worker that holds (or last held) the lease.
    pub worker: Option<String>,
    /// When the current lease runs out, while running.
    pub lease_expires_at: Option<String>,
    /// The controller a completed tuning job produced.
    pub controller_id: Option<String>,
    /// When it was enqueued.
    pub created_at: String,
    /// When its latest attempt was claimed.
    pub started_at: Option<String>,
    /// When it reached a terminal status.
    pub finished_at: Option<String>,
    /// When the row last changed.
    pub updated_at: String,
    /// Who made it.
    pub owner: Owner,
}

fn parse_status(name: &str) -> Result<JobStatus, StoreError> {
    JobStatus::from_name(name)
        .ok_or_else(|| StoreError::Corrupt(format!("unknown job status {name:?}")))
}

pub(crate) fn from_row(row: &impl RowExt) -> Result<JobRecord, StoreError> {
    let kind = row.text("kind")?;
    let status = row.text("status")?;
    let payload = row.text("payload")?;
    let attempts = row.int("attempts")?;
    let max_attempts = row.int("max_attempts")?;
    let priority = row.int("priority")?;
    let corrupt = |what: &str| StoreError::Corrupt(format!("jobs.{what} out of range"));
    Ok(JobRecord {
        id: row.text("id")?,
        kind: JobKind::from_name(&kind)
            .ok_or_else(|| StoreError::Corrupt(format!("unknown job kind {kind:?}")))?,
        status: parse_status(&status)?,
        payload: clock::parse_json("jobs.payload", &payload)?,
        result: clock::parse_json_opt("jobs.result", row.text_opt("result")?)?,
        error: row.text_opt("error")?,
        progress: clock::parse_json_opt("jobs.progress", row.text_opt("progress")?)?,
        priority: i32::try_from(priority).map_err(|_| corrupt("priority"))?,
        attempts: u32::try_from(attempts).map_err(|_| corrupt("attempts"))?,
        max_attempts: u32::try_from(max_attempts).map_err(|_| corrupt("max_attempts"))?,
        cancel_requested: row.int("cancel_requested")? != 0,
        idempotency_key: row.text_opt("idempotency_key")?,
        worker: row.text_opt("lease_owner")?,
        lease_expires_at: row.text_opt("lease_expires_at")?,
        controller_id: row.text_opt("controller_id")?,
        created_at: row.text("created_at")?,
        started_at: row.text_opt("started_at")?,
        finished_at: row.text_opt("finished_at")?,
        updated_at: row.text("updated_at")?,
        owner: Owner {
            name: row.text_opt("owner")?,
            key_id: row.text_opt("owner_key")?,
        },
    })
}

impl Store {
    /// Queues a job. With an idempotency key already used by a job of the same
    /// kind and payload, returns that job (`created == false`); with the key
    /// used for a different request, fails with [`StoreError::Conflict`].
    pub async fn enqueue(
        &self,
        kind: JobKind,
        payload: &Value,
        opts: &EnqueueOptions,
    ) -> Result<Enqueued, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "enqueue").await?;
        // Also makes two enqueues with one key see each other's row.
        lock_inserts!(pool, tx);
        if let Some(key) = &opts.idempotency_key {
            let existing = sqlx::query(concat!(
                "SELECT ",
                job_columns!(),
                " FROM jobs WHERE idempotency_key = $1"
            ))
            .bind(key)
            .fetch_optional(&mut *tx)
            .await?;
            if let Some(row) = existing {
                let job = from_row(&row)?;
                if job.kind != kind || &job.payload != payload {
                    return Err(StoreError::Conflict(format!(
                        "idempotency key {key:?} was used for a different request (job {})",
                        job.id
                    )));
                }
                return Ok(Enqueued {
                    job,
                    created: false,
                });
            }
        }
        let (id, now) = clock::new_row();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, kind, status, payload, priority, max_attempts, idempotency_key,
                               created_at, updated_at, owner, owner_key)
             VALUES ($1, $2, 'queued', $3, $4, $5, $6, $7, $7, $8, $9)
             RETURNING ",
            job_columns!(),
            ""
        ))
        .bind(id)
        .bind(kind.as_str())
        .bind(clock::json_text(payload))
        .bind(i64::from(opts.priority))
        .bind(i64::from(opts.max_attempts.max(1)))
        .bind(opts.idempotency_key.as_deref())
        .bind(now)
        .bind(opts.owner.name.as_deref())
        .bind(opts.owner.key_id.as_deref())
        .fetch_one(&mut *tx)
        .await?;
        let job = from_row(&row)?;
        tx.commit().await?;
        Ok(Enqueued { job, created: true })
        })
    }

    /// The job with this id, if stored.
    pub async fn get_job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query(concat!(
                "SELECT ",
                job_columns!(),
                " FROM jobs WHERE id = $1"
            ))
            .bind(id)
            .fetch_optional(pool)
            .await?;
            row.as_ref().map(from_row).transpose()
        })
    }

    /// Jobs of one kind (or all kinds) that `sees` includes, newest first.
    pub async fn list_jobs(
        &self,
        kind: Option<JobKind>,
        sees: Sees<'_>,
        page: &PageRequest,
    ) -> Result<Page<JobRecord>, StoreError> {
        let keyset = Keyset::from_request(page)?;
        // `$1 IS NULL OR kind = $1` keeps one statement for both filters; the
        // cursor gets its own statement so a deep page starts at its key.
        let kind = kind.map(JobKind::as_str);
        let items = with_pool!(self, pool => {
            let rows = match &keyset.after {
                None => {
                    sqlx::query(concat!(
                        "SELECT ",
                        job_columns!(),
                        " FROM jobs WHERE ($1 IS NULL OR kind = $1)
                         AND ($2 OR owner IS NOT DISTINCT FROM $3)
                         ORDER BY created_at DESC, id DESC LIMIT $4"
                    ))
                    .bind(kind)
                    .bind(sees.all())
                    .bind(sees.owner())
                    .bind(keyset.fetch_limit())
                    .fetch_all(pool)
                    .await?
                }
                Some((created_at, id)) => {
                    sqlx::query(concat!(
                        "SELECT ",
                        job_columns!(),
                        " FROM jobs WHERE ($1 IS NULL OR kind = $1)
                         AND ($2 OR owner IS NOT DISTINCT FROM $3)
                         AND (created_at, id) < ($4, $5)
                         ORDER BY created_at DESC, id DESC LIMIT $6"
                    ))
                    .bind(kind)
                    .bind(sees.all())
                    .bind(sees.owner())
                    .bind(created_at)
                    .bind(id)
                    .bind(keyset.fetch_limit())
                    .fetch_all(pool)
                    .await?
                }
            };
            rows.iter().map(from_row).collect::<Result<Vec<_>, _>>()?
        });
        Ok(keyset.finish(items, |j| (&j.created_at, &j.id)))
    }

    /// Jobs of this kind that are queued or running (for admission control).
    pub async fn count_active(&self, kind: JobKind) -> Result<u64, StoreError> {
        let count: i64 = with_pool!(self, pool => {
            sqlx::query_scalar(
                "SELECT COUNT(*) FROM jobs WHERE kind = $1 AND status IN ('queued', 'running')",
            )
            .bind(kind.as_str())
            .fetch_one(pool)
            .await?
        });
        Ok(u64::try_from(count).unwrap_or(0))
    }

    /// Asks a job to stop. A queued job is cancelled at once; a running one
    /// gets `cancel_requested`, which its worker sees on its next heartbeat and
    /// acknowledges with [`Store::acknowledge_cancel`]; a finished job is left
    /// alone. Returns the status after the request, or `None` for an unknown id.
    pub async fn request_cancel(&self, id: &str) -> Result<Option<JobStatus>, StoreError> {
        // One statement, so no claim can slip between reading the status and
        // writing it. SET expressions all see the row as it was.
        let status: Option<String> = with_pool!(self, pool => sqlx::query_scalar(
            "UPDATE jobs SET
                 status = CASE status WHEN 'queued' THEN 'cancelled' ELSE status END,
                 cancel_requested = CASE WHEN status IN ('queued', 'running') THEN 1
                                         ELSE cancel_requested END,
                 finished_at = CASE status WHEN 'queued' THEN $2 ELSE finished_at END,
                 updated_at = CASE WHEN status IN ('queued', 'running') THEN $2
                                   ELSE updated_at END
             WHERE id = $1
             RETURNING status",
        )
        .bind(id)
        .bind(clock::now())
        .fetch_optional(pool)
        .await?);
        status.as_deref().map(parse_status).transpose()
    }
}
