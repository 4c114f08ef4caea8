//! Retention: deleting finished jobs so the database does not only grow.
//!
//! A job that reached a terminal status (completed, failed, cancelled) never
//! leaves it, so deleting one older than a cutoff races nothing but readers.
//! Its events, checkpoint, trajectory chunks and trajectory summary go with
//! it (`ON DELETE CASCADE`; foreign keys are enforced on every connection).
//! Scenarios and controllers are never deleted here: a tuning job's
//! controller outlives the job (`jobs.controller_id` points from the job to
//! the controller, so deleting the job leaves the controller as it is).
//!
//! Each call deletes one batch in one transaction (`BEGIN IMMEDIATE` on
//! SQLite), so a job
//! is gone whole or not at all — a reader never sees a completed episode with
//! part of its trajectory. The candidates are chosen by a read before the
//! write lock is taken, and the `DELETE` checks them again (terminal, and
//! finished before the cutoff). Deleting a trajectory costs about its size
//! in page reads, and the write lock is held meanwhile, so a batch also
//! stops at [`MAX_DELETE_BYTES`] of trajectory (a single job larger than
//! that is deleted alone). SQLite reuses the freed pages; the file itself
//! shrinks only with an offline `VACUUM` (PostgreSQL's autovacuum reclaims
//! the rows for reuse the same way).

use std::time::Duration;

use super::begin_write;
use super::{DbPool, RowExt, Store, StoreError, clock};

/// Trajectory bytes one [`Store::delete_finished_before`] batch deletes at
/// most, unless its first job alone has more.
pub const MAX_DELETE_BYTES: i64 = 64 * 1024 * 1024;

/// The stored timestamp `age` before now: the cutoff of a retention of
/// `age` (jobs that finished before it are due).
pub fn timestamp_before(age: Duration) -> String {
    let now = time::OffsetDateTime::now_utc();
    time::Duration::try_from(age)
        .ok()
        .and_then(|age| now.checked_sub(age))
        .filter(|at| at.year() >= 0)
        .map_or_else(|| "0000-01-01T00:00:00.000Z".to_owned(), clock::format)
}

impl Store {
    /// Deletes up to `batch` (at least 1) terminal jobs — completed, failed
    /// or cancelled — whose `finished_at` is before `cutoff` (a stored
    /// timestamp, e.g. from [`timestamp_before`]), oldest first, with their
    /// events, checkpoints and trajectories, in one transaction. A batch
    /// also ends before [`MAX_DELETE_BYTES`] of trajectory. Returns the
    /// deleted ids; fewer than `batch` does not mean none are left (call
    /// again until it returns none).
    pub async fn delete_finished_before(
        &self,
        cutoff: &str,
        batch: u32,
    ) -> Result<Vec<String>, StoreError> {
        with_pool!(self, pool => {
        let rows = sqlx::query(
            "SELECT j.id, COALESCE(t.byte_count, 0) AS bytes
             FROM jobs j LEFT JOIN trajectories t ON t.job_id = j.id
             WHERE j.status IN ('completed', 'failed', 'cancelled') AND j.finished_at < $1
             ORDER BY j.finished_at, j.id
             LIMIT $2",
        )
        .bind(cutoff)
        .bind(i64::from(batch.max(1)))
        .fetch_all(pool)
        .await?;
        let mut ids = Vec::with_capacity(rows.len());
        let mut bytes = 0i64;
        for row in &rows {
            let size = row.int("bytes")?;
            if !ids.is_empty() && bytes.saturating_add(size) > MAX_DELETE_BYTES {
                break;
            }
            bytes = bytes.saturating_add(size);
            ids.push(row.text("id")?);
        }
        if ids.is_empty() {
            return Ok(ids);
        }
        // The batch is bound as one JSON array of ids on both backends.
        let ids_json = serde_json::Value::from(ids).to_string();
        let mut tx = begin_write(pool, "delete_finished_before").await?;
        let deleted: Vec<String> = sqlx::query_scalar(pool.pick(
            "DELETE FROM jobs
             WHERE id IN (SELECT value FROM json_each($1))
               AND status IN ('completed', 'failed', 'cancelled') AND finished_at < $2
             RETURNING id",
            "DELETE FROM jobs
             WHERE id IN (SELECT jsonb_array_elements_text($1::jsonb))
               AND status IN ('completed', 'failed', 'cancelled') AND finished_at < $2
             RETURNING id",
        ))
        .bind(&ids_json)
        .bind(cutoff)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(deleted)
        })
    }
}
