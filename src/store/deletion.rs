//! Deleting what a user stored: an episode (with its events and trajectory),
//! a scenario, a controller — each refused while a queued or running job
//! still needs it.
//!
//! A job refers to a stored scenario or controller by id inside its payload
//! (a queued job is self-contained, but its view names where it came from,
//! and a comparison's table names its rows). "Still needs it" is checked as
//! the id, quoted, appearing in an active job's payload: ids are UUIDs, so
//! the text cannot occur there by accident, and the check stays one query
//! for every kind of job.

use super::begin_write;
use super::jobs::JobKind;
use super::{DbPool, Store, StoreError, clock};

/// The answer of a deletion.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Removal {
    /// Deleted.
    Removed,
    /// Nothing with that id.
    Missing,
    /// Still in use: by the job with this id (or, for a job, because it is
    /// still queued or running).
    InUse(String),
}

impl Store {
    /// Deletes a finished job of `kind` with its events, checkpoint and
    /// trajectory. A queued or running job is [`Removal::InUse`] (cancel it
    /// first).
    pub async fn delete_job(&self, kind: JobKind, id: &str) -> Result<Removal, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "delete_job").await?;
        let status: Option<String> = sqlx::query_scalar(pool.pick(
            "SELECT status FROM jobs WHERE id = $1 AND kind = $2",
            "SELECT status FROM jobs WHERE id = $1 AND kind = $2 FOR UPDATE",
        ))
                .bind(id)
                .bind(kind.as_str())
                .fetch_optional(&mut *tx)
                .await?;
        let refusal = match status.as_deref() {
            None => Some(Removal::Missing),
            Some("queued" | "running") => Some(Removal::InUse(id.to_owned())),
            Some(_) => None,
        };
        if let Some(refusal) = refusal {
            tx.rollback().await?;
            return Ok(refusal);
        }
        // Chunks first, in their own statement: the cascade would do it, but
        // an explicit delete keeps the plan obvious for a big trajectory.
        sqlx::query("DELETE FROM trajectory_chunks WHERE job_id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM jobs WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Removal::Removed)
        })
    }

    /// Deletes a stored scenario unless an active job names it.
    pub async fn delete_scenario(&self, id: &str) -> Result<Removal, StoreError> {
        self.delete_referenced("scenarios", id).await
    }

    /// Deletes a stored controller unless an active job names it; finished
    /// tuning jobs that produced it keep their result but no longer link it.
    pub async fn delete_controller(&self, id: &str) -> Result<Removal, StoreError> {
        self.delete_referenced("controllers", id).await
    }

    async fn delete_referenced(&self, table: &str, id: &str) -> Result<Removal, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "delete_referenced").await?;
        // No admission may queue a job naming it between the check and the
        // delete (admissions take the same lock).
        lock_inserts!(pool, tx);
        let exists: bool = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
            "SELECT EXISTS (SELECT 1 FROM {table} WHERE id = $1)"
        )))
        .bind(id)
        .fetch_one(&mut *tx)
        .await?;
        if !exists {
            tx.rollback().await?;
            return Ok(Removal::Missing);
        }
        let user: Option<String> = sqlx::query_scalar(pool.pick(
            "SELECT id FROM jobs WHERE status IN ('queued', 'running')
             AND instr(payload, $1) > 0 ORDER BY created_at LIMIT 1",
            "SELECT id FROM jobs WHERE status IN ('queued', 'running')
             AND position($1 in payload) > 0 ORDER BY created_at LIMIT 1",
        ))
        .bind(format!("\"{id}\""))
        .fetch_optional(&mut *tx)
        .await?;
        if let Some(job) = user {
            tx.rollback().await?;
            return Ok(Removal::InUse(job));
        }
        if table == "controllers" {
            sqlx::query(
                "UPDATE jobs SET controller_id = NULL, updated_at = $2 WHERE controller_id = $1",
            )
            .bind(id)
            .bind(clock::now())
            .execute(&mut *tx)
            .await?;
        }
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "DELETE FROM {table} WHERE id = $1"
        )))
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Removal::Removed)
        })
    }
}
