//! Per-job event logs: what the events endpoint replays before going live.
//!
//! Events are numbered 1, 2, 3 … per job, in commit order, and never change,
//! so a client resumes with the last number it saw (`Last-Event-ID`). A reader
//! that sees a job in a terminal status and then reads the log has every event:
//! all writes to the log happen before or in the transaction that ends the job.

use serde_json::Value;
use sqlx::Row;
use sqlx::sqlite::SqliteRow;

use super::{Store, StoreError, clock};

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

fn from_row(row: &SqliteRow) -> Result<EventRecord, StoreError> {
    let data: String = row.try_get("data")?;
    Ok(EventRecord {
        seq: row.try_get("seq")?,
        event_type: row.try_get("event_type")?,
        data: clock::parse_json("job_events.data", &data)?,
        created_at: row.try_get("created_at")?,
    })
}

/// The statement that appends an event with the next number of its job.
/// Safe against concurrent appends because a write statement holds SQLite's
/// write lock from its start (and callers in a transaction used `BEGIN
/// IMMEDIATE`); PostgreSQL would lock the job row first.
const INSERT: &str = "INSERT INTO job_events (job_id, seq, event_type, data, created_at)
     SELECT $1, COALESCE(MAX(seq), 0) + 1, $2, $3, $4 FROM job_events WHERE job_id = $1
     RETURNING seq";

/// Appends an event inside a caller's transaction; returns its number.
pub(crate) async fn insert_event(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    job_id: &str,
    event_type: &str,
    data: &Value,
    now: &str,
) -> Result<i64, StoreError> {
    let seq = sqlx::query_scalar(INSERT)
        .bind(job_id)
        .bind(event_type)
        .bind(clock::json_text(data))
        .bind(now)
        .fetch_one(&mut **tx)
        .await?;
    Ok(seq)
}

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
        let seq = sqlx::query_scalar(INSERT)
            .bind(job_id)
            .bind(event_type)
            .bind(clock::json_text(data))
            .bind(clock::now())
            .fetch_one(&self.pool)
            .await
            .map_err(|e| match &e {
                sqlx::Error::Database(db) if db.is_foreign_key_violation() => {
                    StoreError::not_found("job", job_id)
                }
                _ => StoreError::Database(e),
            })?;
        Ok(seq)
    }

    /// The job's events numbered after `after_seq` (all with `None`), in order.
    /// An unknown job has no events.
    pub async fn list_events(
        &self,
        job_id: &str,
        after_seq: Option<i64>,
    ) -> Result<Vec<EventRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT seq, event_type, data, created_at FROM job_events
             WHERE job_id = $1 AND seq > $2 ORDER BY seq",
        )
        .bind(job_id)
        .bind(after_seq.unwrap_or(0))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(from_row).collect()
    }
}
