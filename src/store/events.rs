//! Per-job event logs: what the events endpoint replays before going live.
//!
//! Events are numbered 1, 2, 3 … per job, in commit order, and never change,
//! so a client resumes with the last number it saw (`Last-Event-ID`). A reader
//! that sees a job in a terminal status and then reads the log has every event:
//! all writes to the log happen before or in the transaction that ends the job.

use serde_json::Value;

use super::begin_write;
use super::{DbPool, RowExt, Store, StoreError, clock};

/// One stored event.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRecord {
    /// Position in the job's log, from 1.
    pub seq: i64,
    /// `"generation"` for GA generations; other types as the worker chooses.
    pub event_type: String,
    /// The event body.
    pub data: Value,
    /// When it was stored.
    pub created_at: String,
}

fn from_row(row: &impl RowExt) -> Result<EventRecord, StoreError> {
    let data = row.text("data")?;
    Ok(EventRecord {
        seq: row.int("seq")?,
        event_type: row.text("event_type")?,
        data: clock::parse_json("job_events.data", &data)?,
        created_at: row.text("created_at")?,
    })
}

/// The statement that appends an event with the next number of its job.
/// Safe against concurrent appends because on SQLite a write statement holds
/// the write lock from its start (and callers in a transaction used `BEGIN
/// IMMEDIATE`), and on PostgreSQL callers lock the job row first (an `UPDATE`
/// of it, or `SELECT … FOR UPDATE`).
pub(crate) const INSERT: &str = "INSERT INTO job_events (job_id, seq, event_type, data, created_at)
     SELECT $1, COALESCE(MAX(seq), 0) + 1, $2, $3, $4 FROM job_events WHERE job_id = $1
     RETURNING seq";

impl Store {
    /// Appends an event of any type to a job's log and returns its number.
    /// Not lease-guarded: for events outside a worker's lease (GA generations
    /// go through [`Store::checkpoint_generation`] instead).
    pub async fn append_event(
        &self,
        job_id: &str,
        event_type: &str,
        data: &Value,
    ) -> Result<i64, StoreError> {
        let now = clock::now();
        let data = clock::json_text(data);
        let appended: Result<i64, sqlx::Error> = with_pool!(self, pool => async {
            let mut tx = begin_write(pool, "append_event").await?;
            let job: Option<String> = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
                "SELECT id FROM jobs WHERE id = $1{}",
                pool.for_update()
            )))
            .bind(job_id)
            .fetch_optional(&mut *tx)
            .await?;
            if job.is_none() {
                tx.rollback().await?;
                return Err(sqlx::Error::RowNotFound);
            }
            let seq = sqlx::query_scalar(INSERT)
                .bind(job_id)
                .bind(event_type)
                .bind(&data)
                .bind(&now)
                .fetch_one(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(seq)
        }
        .await);
        appended.map_err(|e| match &e {
            sqlx::Error::RowNotFound => StoreError::not_found("job", job_id),
            sqlx::Error::Database(db) if db.is_foreign_key_violation() => {
                StoreError::not_found("job", job_id)
            }
            _ => StoreError::Database(e),
        })
    }

    /// The job's events numbered after `after_seq` (all with `None`), in order.
    /// An unknown job has no events.
    pub async fn list_events(
        &self,
        job_id: &str,
        after_seq: Option<i64>,
    ) -> Result<Vec<EventRecord>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(
                "SELECT seq, event_type, data, created_at FROM job_events
                 WHERE job_id = $1 AND seq > $2 ORDER BY seq",
            )
            .bind(job_id)
            .bind(after_seq.unwrap_or(0))
            .fetch_all(pool)
            .await?;
            rows.iter().map(from_row).collect()
        })
    }
}
