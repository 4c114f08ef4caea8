//! What the service needs beyond the plain queue: admission control that
//! cannot overshoot, and handing a job back on a graceful shutdown.
//!
//! * [`Store::enqueue_bounded`] counts the active jobs of a kind and inserts
//!   in one `BEGIN IMMEDIATE` transaction, so concurrent requests can never
//!   push the queue past its documented capacity (a count followed by a
//!   separate insert could).
//! * [`Store::release`] puts a running job back in the queue at once, keeping
//!   its checkpoint, when its worker stops for a shutdown rather than a
//!   failure. Waiting for the lease to expire would also work (the reaper
//!   requeues it), but would delay the restart's resume by a lease. The
//!   release gives the attempt back (`max_attempts + 1`), so planned restarts
//!   never exhaust a job's retries.

use serde_json::Value;

use super::jobs::{self, JobKind, JobRecord};
use super::lease::LeaseToken;
use super::{Store, StoreError, clock};

impl Store {
    /// Queues a job of `kind` unless `capacity` jobs of that kind are already
    /// queued or running; `None` when the queue is full.
    pub async fn enqueue_bounded(
        &self,
        kind: JobKind,
        payload: &Value,
        capacity: u64,
    ) -> Result<Option<JobRecord>, StoreError> {
        let mut tx = self.begin_write("enqueue_bounded").await?;
        let active: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE kind = $1 AND status IN ('queued', 'running')",
        )
        .bind(kind.as_str())
        .fetch_one(&mut *tx)
        .await?;
        if u64::try_from(active).unwrap_or(0) >= capacity {
            return Ok(None);
        }
        let (id, now) = clock::new_row();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, kind, status, payload, priority, max_attempts,
                               created_at, updated_at)
             VALUES ($1, $2, 'queued', $3, 0, 3, $4, $4)
             RETURNING ",
            job_columns!()
        ))
        .bind(id)
        .bind(kind.as_str())
        .bind(clock::json_text(payload))
        .bind(now)
        .fetch_one(&mut *tx)
        .await?;
        let job = jobs::from_row(&row)?;
        tx.commit().await?;
        Ok(Some(job))
    }

    /// Hands a running job back to the queue (its worker is shutting down),
    /// keeping checkpoint and progress; a pending cancel request is honoured
    /// instead. `false` if the lease is lost.
    pub async fn release(&self, id: &str, token: &LeaseToken) -> Result<bool, StoreError> {
        let done = sqlx::query(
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
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }
}
