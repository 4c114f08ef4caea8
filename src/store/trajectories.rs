//! Episode trajectories: a summary row plus ordered, opaque byte chunks.
//!
//! A trajectory of 10^5 samples as one row per sample would cost orders of
//! magnitude more than a few hundred chunks of NDJSON text. The HTTP layer
//! builds the chunks; the store keeps their order and their ownership.
//!
//! # Attempt policy
//!
//! Chunks belong to a `(job, attempt)`. The trajectory of a job is the chunks
//! of its latest attempt (`jobs.attempts`) only, and a claim deletes the chunks
//! and summary of every other attempt in its own transaction. So a re-run after
//! a crash never shows duplicated or mixed samples: readers see the dead
//! attempt's partial chunks (while the job is queued again, its status says
//! so) until the new attempt is claimed, then an empty trajectory that grows
//! again from chunk 0. Live readers compare [`Chunk::attempt`] with the one
//! they streamed so far to notice such a restart.
//!
//! Chunks of an attempt are numbered 0, 1, 2 … without gaps: an append must
//! carry the next number, so a reader that asks for everything from the last
//! number it saw plus one never misses a chunk that landed late.

use super::begin_write;
use super::lease::LeaseToken;
use super::{DbPool, RowExt, Store, StoreError, clock};

/// The most chunks one [`Store::trajectory_chunks`] call returns.
pub const MAX_CHUNKS_PER_READ: u32 = 1024;

/// One stored chunk.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chunk {
    /// The attempt that wrote it.
    pub attempt: u32,
    /// Position in the attempt's trajectory, from 0.
    pub seq: i64,
    /// Samples in the chunk.
    pub sample_count: u32,
    /// The chunk, as handed to the store.
    pub bytes: Vec<u8>,
}

/// Totals of the trajectory stored so far (for the latest attempt).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrajectorySummary {
    /// The attempt the chunks belong to.
    pub attempt: u32,
    /// Chunks stored; the next chunk's number.
    pub chunk_count: i64,
    /// Samples over all chunks.
    pub sample_count: i64,
    /// Bytes over all chunks.
    pub byte_count: i64,
    /// When the last chunk landed.
    pub updated_at: String,
}

fn to_u32(value: i64, what: &str) -> Result<u32, StoreError> {
    u32::try_from(value).map_err(|_| StoreError::Corrupt(format!("{what} out of range")))
}

impl Store {
    /// Appends chunk `seq` of `attempt` to a running job's trajectory and
    /// updates the summary, in one transaction. Returns `false` (and stores
    /// nothing) if the lease is lost. The last stored chunk sent again, the
    /// same bytes (a retry after a commit whose answer was lost), is `true`
    /// and stores nothing; any other `seq` than the next number, or an
    /// `attempt` other than the lease's, is a [`StoreError::Conflict`].
    pub async fn append_trajectory_chunk(
        &self,
        job_id: &str,
        token: &LeaseToken,
        attempt: u32,
        seq: i64,
        sample_count: u32,
        bytes: &[u8],
    ) -> Result<bool, StoreError> {
        let now = clock::now();
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "append_trajectory_chunk").await?;
        // On PostgreSQL the job row is locked until commit, so chunk numbers
        // of one attempt stay gapless whoever appends.
        let held: Option<i64> = sqlx::query_scalar(pool.pick(
            "SELECT attempts FROM jobs WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            "SELECT attempts FROM jobs WHERE id = $1 AND lease_token = $2 AND status = 'running'
             FOR UPDATE",
        ))
        .bind(job_id)
        .bind(token.as_str())
        .fetch_optional(&mut *tx)
        .await?;
        let Some(current) = held else {
            return Ok(false);
        };
        if current != i64::from(attempt) {
            return Err(StoreError::Conflict(format!(
                "chunk for attempt {attempt} of job {job_id}, whose lease is for attempt {current}"
            )));
        }
        let next: i64 = sqlx::query_scalar(
            "SELECT COALESCE(MAX(chunk_count), 0) FROM trajectories
             WHERE job_id = $1 AND attempt = $2",
        )
        .bind(job_id)
        .bind(i64::from(attempt))
        .fetch_one(&mut *tx)
        .await?;
        if seq + 1 == next {
            // The same chunk again: a retry whose first try committed but
            // whose answer was lost with the connection. Stored already.
            let stored: Option<(i64, Vec<u8>)> = sqlx::query_as(
                "SELECT sample_count, bytes FROM trajectory_chunks
                 WHERE job_id = $1 AND attempt = $2 AND seq = $3",
            )
            .bind(job_id)
            .bind(i64::from(attempt))
            .bind(seq)
            .fetch_optional(&mut *tx)
            .await?;
            if stored.is_some_and(|(n, b)| n == i64::from(sample_count) && b == bytes) {
                tx.rollback().await?;
                return Ok(true);
            }
        }
        if seq != next {
            return Err(StoreError::Conflict(format!(
                "chunk {seq} of job {job_id} out of order: the next chunk is {next}"
            )));
        }
        sqlx::query(
            "INSERT INTO trajectory_chunks (job_id, attempt, seq, sample_count, bytes)
             VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(job_id)
        .bind(i64::from(attempt))
        .bind(seq)
        .bind(i64::from(sample_count))
        .bind(bytes)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO trajectories (job_id, attempt, chunk_count, sample_count, byte_count,
                                       updated_at)
             VALUES ($1, $2, 1, $3, $4, $5)
             ON CONFLICT (job_id) DO UPDATE SET
                 chunk_count = trajectories.chunk_count + 1,
                 sample_count = trajectories.sample_count + excluded.sample_count,
                 byte_count = trajectories.byte_count + excluded.byte_count,
                 updated_at = excluded.updated_at",
        )
        .bind(job_id)
        .bind(i64::from(attempt))
        .bind(i64::from(sample_count))
        .bind(i64::try_from(bytes.len()).unwrap_or(i64::MAX))
        .bind(&now)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(true)
        })
    }

    /// Up to `limit` (clamped to `1..=MAX_CHUNKS_PER_READ`) chunks of the job's
    /// latest attempt, numbered `from_seq` and up, in order. Works while the
    /// job is still running (live streaming); an unknown job has no chunks.
    pub async fn trajectory_chunks(
        &self,
        job_id: &str,
        from_seq: i64,
        limit: u32,
    ) -> Result<Vec<Chunk>, StoreError> {
        with_pool!(self, pool => {
        let rows = sqlx::query(
            "SELECT c.attempt, c.seq, c.sample_count, c.bytes
             FROM trajectory_chunks c JOIN jobs j ON j.id = c.job_id AND c.attempt = j.attempts
             WHERE c.job_id = $1 AND c.seq >= $2
             ORDER BY c.seq LIMIT $3",
        )
        .bind(job_id)
        .bind(from_seq)
        .bind(i64::from(limit.clamp(1, MAX_CHUNKS_PER_READ)))
        .fetch_all(pool)
        .await?;
        rows.iter()
            .map(|row| {
                Ok(Chunk {
                    attempt: to_u32(row.int("attempt")?, "trajectory_chunks.attempt")?,
                    seq: row.int("seq")?,
                    sample_count: to_u32(
                        row.int("sample_count")?,
                        "trajectory_chunks.sample_count",
                    )?,
                    bytes: row.bytes("bytes")?,
                })
            })
            .collect()
        })
    }

    /// Totals of the job's latest attempt's trajectory, `None` before its
    /// first chunk.
    pub async fn trajectory_summary(
        &self,
        job_id: &str,
    ) -> Result<Option<TrajectorySummary>, StoreError> {
        with_pool!(self, pool => {
        let row = sqlx::query(
            "SELECT t.attempt, t.chunk_count, t.sample_count, t.byte_count, t.updated_at
             FROM trajectories t JOIN jobs j ON j.id = t.job_id AND t.attempt = j.attempts
             WHERE t.job_id = $1",
        )
        .bind(job_id)
        .fetch_optional(pool)
        .await?;
        row.map(|row| {
            Ok(TrajectorySummary {
                attempt: to_u32(row.int("attempt")?, "trajectories.attempt")?,
                chunk_count: row.int("chunk_count")?,
                sample_count: row.int("sample_count")?,
                byte_count: row.int("byte_count")?,
                updated_at: row.text("updated_at")?,
            })
        })
        .transpose()
        })
    }
}
