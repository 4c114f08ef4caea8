//! Work chunks: the claimable pieces of one round of a job's work (a tuning
//! generation's fitness evaluations, a comparison's cells), so that workers
//! in every process evaluate one job together.
//!
//! The life of a round (table `work_chunks`, migration 0003):
//!
//! 1. The job's **coordinator** — the worker holding the job's lease —
//!    writes the round's chunks with [`Store::publish_chunks`], guarded by
//!    the job's lease token. A chunk's `input` is what must be evaluated
//!    beside the job's payload (genomes, cells).
//! 2. **Any worker** (the coordinator's own process included) takes a
//!    `pending` chunk with [`Store::claim_chunk`]: one `UPDATE … WHERE key =
//!    (SELECT … FOR UPDATE OF c SKIP LOCKED) RETURNING` (on SQLite the
//!    statement runs under `BEGIN IMMEDIATE`, the write lock), which gives it
//!    a lease of its own (a random token and an expiry). It heartbeats the
//!    chunk ([`Store::heartbeat_chunk`]) and stores the result with
//!    [`Store::complete_chunk`]; both match the chunk's token and `status =
//!    'running'`, so the result of a worker presumed dead (its chunk reaped
//!    and claimed again) can never land. Only chunks of a job that is queued
//!    or running without a cancel request are claimed or kept alive, so a
//!    cancel stops the evaluators at their next heartbeat.
//! 3. The coordinator reads the round ([`Store::round_chunks`]) until every
//!    chunk is `done`, reduces, and stores the round's outcome in the
//!    transaction that deletes its chunks ([`Store::checkpoint_generation`],
//!    [`Store::complete_round`]).
//!
//! [`Store::reap_expired_chunks`] (run by every process's reaper) puts a
//! chunk whose lease ran out back to `pending`, fails the job of a chunk
//! that [`MAX_CHUNK_ATTEMPTS`] claims lost (its lease ran out) or failed to
//! evaluate (a chunk that kills, or defeats, every worker that takes it),
//! and deletes the chunks of finished jobs.
//!
//! A coordinator that takes a job over (the previous one died) publishes
//! the same round again: a chunk whose input is the same text is **kept**,
//! done or still running, and one whose input differs (another chunk size)
//! is reset. The input is a pure function of the checkpoint and the chunk
//! size, so kept results are exactly what a recomputation would give.

use std::time::Duration;

use serde_json::Value;

use super::begin_write;
use super::jobs::JobKind;
use super::lease::LeaseToken;
use super::{DbPool, RowExt, Store, StoreError, clock};

/// Claims of one chunk whose lease ran out before its job is failed (the
/// chunk presumably kills the workers that evaluate it).
pub const MAX_CHUNK_ATTEMPTS: u32 = 3;

/// Names one chunk: its job, the round (a tuning job's generation; 0 for a
/// comparison) and its index in the round.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ChunkKey {
    /// The job.
    pub job_id: String,
    /// The round.
    pub round: u64,
    /// The index within the round, from 0.
    pub index: u32,
}

/// A chunk a worker now holds, with what it needs to evaluate it.
#[derive(Clone, Debug)]
pub struct ClaimedChunk {
    /// Which chunk.
    pub key: ChunkKey,
    /// Its job's kind.
    pub job_kind: JobKind,
    /// Its job's payload.
    pub payload: Value,
    /// What to evaluate, as the coordinator wrote it.
    pub input: Value,
    /// This claim's attempt number (1 for the first).
    pub attempt: u32,
    /// Names the chunk's lease in every later write.
    pub lease_token: LeaseToken,
}

/// One chunk of a round as the coordinator sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct ChunkState {
    /// The index within the round.
    pub index: u32,
    /// The stored result once done.
    pub result: Option<Value>,
    /// The worker that stored it.
    pub done_by: Option<String>,
}

/// What one [`Store::reap_expired_chunks`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChunkReap {
    /// Chunks whose lease ran out, put back to `pending`.
    pub reclaimed: u64,
    /// Jobs failed because one of their chunks ran out of attempts.
    pub failed_jobs: u64,
    /// Chunks of finished jobs deleted.
    pub dropped: u64,
}

/// The chunk key columns in `WHERE`, binds `$1..$3`.
const KEY: &str = "job_id = $1 AND round = $2 AND chunk_index = $3";

/// The chunk claim; `$lock` ends the inner `SELECT`.
macro_rules! claim_chunk_sql {
    ($lock:literal) => {
        concat!(
            "UPDATE work_chunks SET status = 'running', lease_token = $1, lease_owner = $2,
                 lease_expires_at = $3, attempts = attempts + 1, updated_at = $4
             WHERE (job_id, round, chunk_index) = (
                 SELECT c.job_id, c.round, c.chunk_index
                 FROM work_chunks c JOIN jobs j ON j.id = c.job_id
                 WHERE c.status = 'pending' AND j.status IN ('queued', 'running')
                   AND j.cancel_requested = 0
                 ORDER BY c.created_at, c.job_id, c.round, c.chunk_index
                 LIMIT 1",
            $lock,
            ")
               AND status = 'pending'
             RETURNING job_id, round, chunk_index, input, attempts"
        )
    };
}

/// Fails the jobs whose chunk ran out of attempts: `$2` is
/// [`MAX_CHUNK_ATTEMPTS`] (compared), `$3` the same number as text (for the
/// error; PostgreSQL deduces one type per parameter).
const FAIL_CHUNK_JOBS: &str =
    "UPDATE jobs SET status = 'failed', lease_token = NULL, lease_expires_at = NULL,
         error = 'a work chunk was lost or failed on ' || $3
                 || ' claims (its workers died or could not evaluate it); giving up',
         finished_at = $1, updated_at = $1
     WHERE status IN ('queued', 'running') AND id IN (
         SELECT job_id FROM work_chunks
         WHERE attempts >= $2
           AND (status = 'pending' OR (status = 'running' AND lease_expires_at < $1)))";

fn to_u64(value: i64, column: &str) -> Result<u64, StoreError> {
    u64::try_from(value).map_err(|_| StoreError::Corrupt(format!("{column}: {value}")))
}

fn to_u32(value: i64, column: &str) -> Result<u32, StoreError> {
    u32::try_from(value).map_err(|_| StoreError::Corrupt(format!("{column}: {value}")))
}

fn round_bind(round: u64) -> i64 {
    i64::try_from(round).unwrap_or(i64::MAX)
}

impl Store {
    /// Writes round `round` of job `job_id` as one chunk per input, in
    /// order, guarded by the job's lease `token`; earlier rounds' chunks and
    /// chunks beyond `inputs` are deleted. A chunk already stored with the
    /// same input text is kept as it is (done, running or pending); one with
    /// another input is reset to `pending`. Returns how many chunks were
    /// already done, or `None` (and writes nothing) if the lease is lost.
    pub async fn publish_chunks(
        &self,
        job_id: &str,
        token: &LeaseToken,
        round: u64,
        inputs: &[Value],
    ) -> Result<Option<u64>, StoreError> {
        let now = clock::now();
        let round = round_bind(round);
        let count = i64::try_from(inputs.len()).unwrap_or(i64::MAX);
        with_pool!(self, pool => {
            let mut tx = begin_write(pool, "publish_chunks").await?;
            // Also locks the job row (PostgreSQL): two coordinators of one
            // job cannot publish at once, and only the lease holder can.
            let held = sqlx::query(
                "UPDATE jobs SET updated_at = $3
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(job_id)
            .bind(token.as_str())
            .bind(&now)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if !held {
                return Ok(None);
            }
            sqlx::query(
                "DELETE FROM work_chunks WHERE job_id = $1 AND (round <> $2 OR chunk_index >= $3)",
            )
            .bind(job_id)
            .bind(round)
            .bind(count)
            .execute(&mut *tx)
            .await?;
            for (index, input) in inputs.iter().enumerate() {
                sqlx::query(
                    "INSERT INTO work_chunks (job_id, round, chunk_index, input, status,
                         created_at, updated_at)
                     VALUES ($1, $2, $3, $4, 'pending', $5, $5)
                     ON CONFLICT (job_id, round, chunk_index) DO UPDATE SET
                         input = excluded.input, status = 'pending', lease_token = NULL,
                         lease_owner = NULL, lease_expires_at = NULL, attempts = 0,
                         result = NULL, done_by = NULL, created_at = excluded.created_at,
                         updated_at = excluded.updated_at
                     WHERE work_chunks.input <> excluded.input",
                )
                .bind(job_id)
                .bind(round)
                .bind(i64::try_from(index).unwrap_or(i64::MAX))
                .bind(clock::json_text(input))
                .bind(&now)
                .execute(&mut *tx)
                .await?;
            }
            let done: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM work_chunks WHERE job_id = $1 AND round = $2
                     AND status = 'done'",
            )
            .bind(job_id)
            .bind(round)
            .fetch_one(&mut *tx)
            .await?;
            tx.commit().await?;
            Ok(Some(to_u64(done, "work_chunks count")?))
        })
    }

    /// Claims the oldest pending chunk of a queued or running job that has
    /// no cancel request, for `worker`, holding it for `lease`. `None` when
    /// there is none (answered from a read, without the write lock).
    pub async fn claim_chunk(
        &self,
        worker: &str,
        lease: Duration,
    ) -> Result<Option<ClaimedChunk>, StoreError> {
        let token = uuid::Uuid::new_v4().to_string();
        let (now, expires) = clock::now_and_after(lease);
        with_pool!(self, pool => {
            let any: bool = sqlx::query_scalar(
                "SELECT EXISTS (SELECT 1 FROM work_chunks c JOIN jobs j ON j.id = c.job_id
                                WHERE c.status = 'pending' AND j.status IN ('queued', 'running')
                                  AND j.cancel_requested = 0)",
            )
            .fetch_one(pool)
            .await?;
            if !any {
                return Ok(None);
            }
            let mut tx = begin_write(pool, "claim_chunk").await?;
            let row = sqlx::query(pool.pick(
                claim_chunk_sql!(""),
                claim_chunk_sql!(" FOR UPDATE OF c SKIP LOCKED"),
            ))
            .bind(&token)
            .bind(worker)
            .bind(&expires)
            .bind(&now)
            .fetch_optional(&mut *tx)
            .await?;
            let Some(row) = row else {
                tx.rollback().await?;
                return Ok(None);
            };
            let key = ChunkKey {
                job_id: row.text("job_id")?,
                round: to_u64(row.int("round")?, "work_chunks.round")?,
                index: to_u32(row.int("chunk_index")?, "work_chunks.chunk_index")?,
            };
            let input = clock::parse_json("work_chunks.input", &row.text("input")?)?;
            let attempt = to_u32(row.int("attempts")?, "work_chunks.attempts")?;
            let job = sqlx::query("SELECT kind, payload FROM jobs WHERE id = $1")
                .bind(&key.job_id)
                .fetch_one(&mut *tx)
                .await?;
            let kind = job.text("kind")?;
            let job_kind = JobKind::from_name(&kind)
                .ok_or_else(|| StoreError::Corrupt(format!("jobs.kind: {kind}")))?;
            let payload = clock::parse_json("jobs.payload", &job.text("payload")?)?;
            tx.commit().await?;
            Ok(Some(ClaimedChunk {
                key,
                job_kind,
                payload,
                input,
                attempt,
                lease_token: LeaseToken::new(token),
            }))
        })
    }

    /// Extends a chunk's lease to `lease` from now. `false` if the lease is
    /// lost (reaped, or the round re-published with another input) or its
    /// job is finished or asked to cancel: stop evaluating, write nothing.
    pub async fn heartbeat_chunk(
        &self,
        key: &ChunkKey,
        token: &LeaseToken,
        lease: Duration,
    ) -> Result<bool, StoreError> {
        let (now, expires) = clock::now_and_after(lease);
        let held = with_pool!(self, pool => {
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "UPDATE work_chunks SET lease_expires_at = $5, updated_at = $6
                 WHERE {KEY} AND lease_token = $4 AND status = 'running'
                   AND EXISTS (SELECT 1 FROM jobs WHERE id = $1
                               AND status IN ('queued', 'running') AND cancel_requested = 0)"
            )))
            .bind(&key.job_id)
            .bind(round_bind(key.round))
            .bind(i64::from(key.index))
            .bind(token.as_str())
            .bind(&expires)
            .bind(&now)
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(held == 1)
    }

    /// Stores a chunk's `result` as done by `worker`. `false` (and nothing
    /// stored) if the chunk's lease is lost.
    pub async fn complete_chunk(
        &self,
        key: &ChunkKey,
        token: &LeaseToken,
        result: &Value,
        worker: &str,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "UPDATE work_chunks SET status = 'done', result = $5, done_by = $6,
                     lease_token = NULL, lease_owner = NULL, lease_expires_at = NULL,
                     updated_at = $7
                 WHERE {KEY} AND lease_token = $4 AND status = 'running'"
            )))
            .bind(&key.job_id)
            .bind(round_bind(key.round))
            .bind(i64::from(key.index))
            .bind(token.as_str())
            .bind(clock::json_text(result))
            .bind(worker)
            .bind(clock::now())
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(done == 1)
    }

    /// Hands a chunk back (`pending`) at once so another worker takes it
    /// without waiting for the lease. A chunk handed back on a graceful
    /// shutdown or a cancel is not `failed`: that claim does not count
    /// among its attempts. One whose evaluation failed is: after
    /// [`MAX_CHUNK_ATTEMPTS`] such claims (or lost leases) the reaper fails
    /// its job instead of letting workers retry it forever. `false` if the
    /// lease is lost.
    pub async fn release_chunk(
        &self,
        key: &ChunkKey,
        token: &LeaseToken,
        failed: bool,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "UPDATE work_chunks SET status = 'pending', lease_token = NULL, lease_owner = NULL,
                     lease_expires_at = NULL, attempts = attempts - $6, updated_at = $5
                 WHERE {KEY} AND lease_token = $4 AND status = 'running'"
            )))
            .bind(&key.job_id)
            .bind(round_bind(key.round))
            .bind(i64::from(key.index))
            .bind(token.as_str())
            .bind(clock::now())
            .bind(if failed { 0_i64 } else { 1_i64 })
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(done == 1)
    }

    /// Every chunk of round `round` of job `job_id`, in index order, with the
    /// result of those done.
    pub async fn round_chunks(
        &self,
        job_id: &str,
        round: u64,
    ) -> Result<Vec<ChunkState>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(
                "SELECT chunk_index, result, done_by FROM work_chunks
                 WHERE job_id = $1 AND round = $2 ORDER BY chunk_index",
            )
            .bind(job_id)
            .bind(round_bind(round))
            .fetch_all(pool)
            .await?;
            rows.iter()
                .map(|row| {
                    Ok(ChunkState {
                        index: to_u32(row.int("chunk_index")?, "work_chunks.chunk_index")?,
                        result: clock::parse_json_opt("work_chunks.result", row.text_opt("result")?)?,
                        done_by: row.text_opt("done_by")?,
                    })
                })
                .collect()
        })
    }

    /// Completes a job whose last round was fanned out, in one transaction
    /// with deleting its chunks: marks it completed with `result`. `false`
    /// (and nothing changed) if the lease is lost.
    pub async fn complete_round(
        &self,
        id: &str,
        token: &LeaseToken,
        result: &Value,
    ) -> Result<bool, StoreError> {
        let now = clock::now();
        with_pool!(self, pool => {
            let mut tx = begin_write(pool, "complete_round").await?;
            let done = sqlx::query(
                "UPDATE jobs SET status = 'completed', result = $3, lease_token = NULL,
                     lease_expires_at = NULL, finished_at = $4, updated_at = $4
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(clock::json_text(result))
            .bind(&now)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            if done != 1 {
                return Ok(false);
            }
            sqlx::query("DELETE FROM work_chunks WHERE job_id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(true)
        })
    }

    /// The reaper's share for chunks, in one transaction: fails the jobs of
    /// chunks whose [`MAX_CHUNK_ATTEMPTS`]th claim was lost (its lease ran
    /// out) or failed,
    /// puts every other chunk whose lease ran out back to `pending` (to be
    /// claimed again), and deletes the chunks of finished jobs (a cancelled
    /// job's, a failed one's). Any number of processes may run it at once.
    pub async fn reap_expired_chunks(&self) -> Result<ChunkReap, StoreError> {
        let now = clock::now();
        let mut reap = ChunkReap::default();
        with_pool!(self, pool => {
            // Nothing to do is the common case: answer it from a read.
            let any: bool = sqlx::query_scalar(
                "SELECT EXISTS (SELECT 1 FROM work_chunks c LEFT JOIN jobs j ON j.id = c.job_id
                                WHERE (c.status = 'running' AND c.lease_expires_at < $1)
                                   OR (c.status = 'pending' AND c.attempts >= $2)
                                   OR j.status NOT IN ('queued', 'running'))",
            )
            .bind(&now)
            .bind(i64::from(MAX_CHUNK_ATTEMPTS))
            .fetch_one(pool)
            .await?;
            if !any {
                return Ok(reap);
            }
            let mut tx = begin_write(pool, "reap_expired_chunks").await?;
            reap.failed_jobs = sqlx::query(FAIL_CHUNK_JOBS)
                .bind(&now)
                .bind(i64::from(MAX_CHUNK_ATTEMPTS))
                .bind(MAX_CHUNK_ATTEMPTS.to_string())
                .execute(&mut *tx)
                .await?
                .rows_affected();
            reap.dropped = sqlx::query(
                "DELETE FROM work_chunks WHERE job_id IN (
                     SELECT id FROM jobs WHERE status NOT IN ('queued', 'running'))",
            )
            .execute(&mut *tx)
            .await?
            .rows_affected();
            reap.reclaimed = sqlx::query(
                "UPDATE work_chunks SET status = 'pending', lease_token = NULL,
                     lease_owner = NULL, lease_expires_at = NULL, updated_at = $1
                 WHERE status = 'running' AND lease_expires_at < $1",
            )
            .bind(&now)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            tx.commit().await?;
            Ok(reap)
        })
    }
}
