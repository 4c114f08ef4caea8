//! The job queue, seen from the worker side: claim, heartbeat, checkpoint,
//! finish, and the reaper that recovers jobs of dead workers.
//!
//! A claim gives the worker a lease: a random token plus an expiry time. Every
//! write the worker makes afterwards names the token and succeeds only while
//! the row is `running` with that token, so at most one worker's writes land
//! for a given attempt. The worker heartbeats to push the expiry forward;
//! [`Store::reap_expired`] (run periodically) takes leases that
//! ran out away from workers presumed dead. Nobody gets exactly-once: a job may
//! run again after a crash, so jobs must be idempotent (a seeded GA resumed
//! from its checkpoint, a deterministic episode re-run from the start).

use std::time::Duration;

use serde_json::Value;

use super::begin_write;
use super::controllers::{self, ControllerRecord, NewController};
use super::jobs::{self, JobKind, JobRecord};
use super::{DbPool, Store, StoreError, clock};

/// Proof of holding a job's lease, returned by [`Store::claim`].
#[derive(Clone, PartialEq, Eq)]
pub struct LeaseToken(String);

impl LeaseToken {
    /// Wraps a token string (for workers that persisted it, and for tests).
    pub fn new(token: impl Into<String>) -> Self {
        LeaseToken(token.into())
    }

    /// The token text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for LeaseToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Tokens are capabilities: keep them out of logs.
        f.write_str("LeaseToken(..)")
    }
}

/// A job a worker now holds.
#[derive(Clone, Debug, PartialEq)]
pub struct ClaimedJob {
    /// The job as it was right after the claim (status `running`).
    pub record: JobRecord,
    /// Names the lease in every later write.
    pub lease_token: LeaseToken,
    /// This claim's attempt number (1 for the first run); trajectory chunks
    /// are written under it.
    pub attempt: u32,
    /// The state stored by the last [`Store::checkpoint_generation`], to
    /// resume from; `None` to start afresh.
    pub checkpoint: Option<Value>,
}

/// What a heartbeat found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LeaseStatus {
    /// The lease is still ours and was extended.
    Held {
        /// Someone asked the job to stop: finish at a safe point and call
        /// [`Store::acknowledge_cancel`].
        cancel_requested: bool,
    },
    /// The lease was taken away (reaped, or the job finished): stop without
    /// writing anything more.
    Lost,
}

/// The claim statement; `$lock` ends the inner `SELECT` (PostgreSQL skips
/// rows other claimers hold).
macro_rules! claim_sql {
    ($lock:literal) => {
        concat!(
            "UPDATE jobs SET status = 'running', lease_token = $1, lease_owner = $2,
                 lease_expires_at = $3, attempts = attempts + 1, started_at = $4,
                 updated_at = $4
             WHERE id = (SELECT id FROM jobs
                         WHERE status = 'queued' AND kind IN ($5, $6, $7)
                         ORDER BY priority DESC, created_at, id
                         LIMIT 1",
            $lock,
            ")
               AND status = 'queued'
             RETURNING ",
            job_columns!()
        )
    };
}

/// The kinds as three bind values for `kind IN ($a, $b, $c)`: the list
/// deduplicated and padded with its first kind (there are three kinds), so
/// one statement text serves every list on both backends.
fn kind_binds(kinds: &[JobKind]) -> [&'static str; 3] {
    let mut out = [kinds[0].as_str(); 3];
    let mut n = 0;
    for kind in JobKind::ALL {
        if kinds.contains(&kind) {
            out[n] = kind.as_str();
            n += 1;
        }
    }
    out
}

impl Store {
    /// Claims the best queued job of one of `kinds` (highest priority, then
    /// oldest) for `worker`, holding it for `lease`. Returns `None` when no
    /// such job is queued. (Age has millisecond resolution: equal-priority jobs
    /// queued in the same millisecond are taken in id order, i.e. arbitrarily.)
    ///
    /// The claim is one `UPDATE … WHERE id = (SELECT …) RETURNING`, so two
    /// claimers never get the same job (on PostgreSQL the inner `SELECT` is
    /// `FOR UPDATE SKIP LOCKED`: concurrent claimers in other processes skip
    /// the row instead of waiting for it); in the same transaction it discards
    /// trajectory chunks of earlier attempts and reads the checkpoint.
    pub async fn claim(
        &self,
        kinds: &[JobKind],
        worker: &str,
        lease: Duration,
    ) -> Result<Option<ClaimedJob>, StoreError> {
        if kinds.is_empty() {
            return Ok(None);
        }
        let [k1, k2, k3] = kind_binds(kinds);
        let token = uuid::Uuid::new_v4().to_string();
        let (now, expires) = clock::now_and_after(lease);

        let claimed = with_pool!(self, pool => {
            // Idle workers poll: answer "nothing to do" from a read, without
            // taking the write lock. A job queued right after is found next poll.
            let any_queued: bool = sqlx::query_scalar(
                "SELECT EXISTS (SELECT 1 FROM jobs WHERE status = 'queued'
                                AND kind IN ($1, $2, $3))",
            )
            .bind(k1)
            .bind(k2)
            .bind(k3)
            .fetch_one(pool)
            .await?;
            if !any_queued {
                return Ok(None);
            }

            let mut tx = begin_write(pool, "claim").await?;
            let row = sqlx::query(pool.pick(
                claim_sql!(""),
                claim_sql!(" FOR UPDATE SKIP LOCKED"),
            ))
            .bind(&token)
            .bind(worker)
            .bind(&expires)
            .bind(&now)
            .bind(k1)
            .bind(k2)
            .bind(k3)
            .fetch_optional(&mut *tx)
            .await?;
            let Some(row) = row else {
                // Another worker took it.
                tx.rollback().await?;
                return Ok(None);
            };
            let record = jobs::from_row(&row)?;
            let attempt = record.attempts;

            // Chunks belong to one attempt; a new attempt starts an empty
            // trajectory (see trajectories.rs).
            sqlx::query("DELETE FROM trajectory_chunks WHERE job_id = $1 AND attempt <> $2")
                .bind(&record.id)
                .bind(i64::from(attempt))
                .execute(&mut *tx)
                .await?;
            sqlx::query("DELETE FROM trajectories WHERE job_id = $1 AND attempt <> $2")
                .bind(&record.id)
                .bind(i64::from(attempt))
                .execute(&mut *tx)
                .await?;
            let checkpoint: Option<String> =
                sqlx::query_scalar("SELECT state FROM job_checkpoints WHERE job_id = $1")
                    .bind(&record.id)
                    .fetch_optional(&mut *tx)
                    .await?;
            tx.commit().await?;
            (record, checkpoint)
        });
        let (record, checkpoint) = claimed;
        let attempt = record.attempts;
        Ok(Some(ClaimedJob {
            checkpoint: clock::parse_json_opt("job_checkpoints.state", checkpoint)?,
            record,
            lease_token: LeaseToken(token),
            attempt,
        }))
    }

    /// Extends the lease to `lease` from now and, if given, stores `progress`.
    /// Tells the worker whether a cancel was requested, or that the lease is
    /// gone.
    pub async fn heartbeat(
        &self,
        id: &str,
        token: &LeaseToken,
        lease: Duration,
        progress: Option<&Value>,
    ) -> Result<LeaseStatus, StoreError> {
        let (now, expires) = clock::now_and_after(lease);
        let cancel: Option<i64> = with_pool!(self, pool => {
            sqlx::query_scalar(
                "UPDATE jobs SET lease_expires_at = $3, progress = COALESCE($4, progress),
                     updated_at = $5
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'
                 RETURNING cancel_requested",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(&expires)
            .bind(progress.map(clock::json_text))
            .bind(&now)
            .fetch_optional(pool)
            .await?
        });
        Ok(match cancel {
            Some(flag) => LeaseStatus::Held {
                cancel_requested: flag != 0,
            },
            None => LeaseStatus::Lost,
        })
    }

    /// Stores one finished GA generation atomically: appends `event` to the
    /// job's event log (type `"generation"`), replaces the checkpoint with
    /// `state` and the progress with `progress`, and deletes the job's work
    /// chunks (the generation's evaluations, now reduced). Returns the event's sequence
    /// number, or `None` (and stores nothing) if the lease is lost. The
    /// generation stored last sent again (the same event: a retry after a
    /// commit whose answer was lost) stores nothing and returns its number.
    pub async fn checkpoint_generation(
        &self,
        id: &str,
        token: &LeaseToken,
        event: &Value,
        state: &Value,
        progress: &Value,
    ) -> Result<Option<i64>, StoreError> {
        let now = clock::now();
        with_pool!(self, pool => {
            let mut tx = begin_write(pool, "checkpoint_generation").await?;
            // The UPDATE also locks the job row (PostgreSQL), which keeps the
            // event numbers of concurrent appends unique.
            let held = sqlx::query(
                "UPDATE jobs SET progress = $3, updated_at = $4
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(clock::json_text(progress))
            .bind(&now)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if !held {
                return Ok(None);
            }
            // The generation stored already: a retry whose first try
            // committed but whose answer was lost with the connection.
            let last: Option<(i64, String)> = sqlx::query_as(
                "SELECT e.seq, e.data FROM job_checkpoints c
                 JOIN job_events e ON e.job_id = c.job_id AND e.seq = c.event_seq
                 WHERE c.job_id = $1",
            )
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
            if let Some((seq, data)) = last
                && data == clock::json_text(event)
            {
                tx.rollback().await?;
                return Ok(Some(seq));
            }
            let seq: i64 = sqlx::query_scalar(super::events::INSERT)
                .bind(id)
                .bind("generation")
                .bind(clock::json_text(event))
                .bind(&now)
                .fetch_one(&mut *tx)
                .await?;
            sqlx::query(
                "INSERT INTO job_checkpoints (job_id, state, event_seq, updated_at)
                 VALUES ($1, $2, $3, $4)
                 ON CONFLICT (job_id) DO UPDATE SET
                     state = excluded.state, event_seq = excluded.event_seq,
                     updated_at = excluded.updated_at",
            )
            .bind(id)
            .bind(clock::json_text(state))
            .bind(seq)
            .bind(&now)
            .execute(&mut *tx)
            .await?;
            // The generation is stored: its work chunks (chunks.rs) are spent.
            sqlx::query("DELETE FROM work_chunks WHERE job_id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(Some(seq))
        })
    }

    /// Marks the job completed with `result`. `false` if the lease is lost.
    pub async fn complete(
        &self,
        id: &str,
        token: &LeaseToken,
        result: &Value,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            sqlx::query(
                "UPDATE jobs SET status = 'completed', result = $3, lease_token = NULL,
                     lease_expires_at = NULL, finished_at = $4, updated_at = $4
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(clock::json_text(result))
            .bind(clock::now())
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(done == 1)
    }

    /// Completes a tuning job in one transaction: stores `controller`, links it
    /// as the job's `controller_id` and marks the job completed with `result`.
    /// Returns the new controller, or `None` (and stores nothing) if the lease
    /// is lost.
    pub async fn complete_tuning(
        &self,
        id: &str,
        token: &LeaseToken,
        result: &Value,
        controller: &NewController,
    ) -> Result<Option<ControllerRecord>, StoreError> {
        with_pool!(self, pool => {
            let mut tx = begin_write(pool, "complete_tuning").await?;
            lock_inserts!(pool, tx);
            let row = controllers::insert_query!(controller)
                .fetch_one(&mut *tx)
                .await?;
            let created = controllers::from_row(&row)?;
            let done = sqlx::query(
                "UPDATE jobs SET status = 'completed', result = $3, controller_id = $4,
                     lease_token = NULL, lease_expires_at = NULL, finished_at = $5,
                     updated_at = $5
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(clock::json_text(result))
            .bind(&created.id)
            .bind(clock::now())
            .execute(&mut *tx)
            .await?;
            if done.rows_affected() != 1 {
                // Dropping the transaction rolls the controller back.
                return Ok(None);
            }
            tx.commit().await?;
            Ok(Some(created))
        })
    }

    /// Marks the job failed with `error` (no retry: the worker decided).
    /// `false` if the lease is lost.
    pub async fn fail(
        &self,
        id: &str,
        token: &LeaseToken,
        error: &str,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            sqlx::query(
                "UPDATE jobs SET status = 'failed', error = $3, lease_token = NULL,
                     lease_expires_at = NULL, finished_at = $4, updated_at = $4
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(error)
            .bind(clock::now())
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(done == 1)
    }

    /// The worker stopped at a safe point after a cancel request: marks the
    /// job cancelled, keeping its checkpoint and progress. `false` if the lease
    /// is lost.
    pub async fn acknowledge_cancel(
        &self,
        id: &str,
        token: &LeaseToken,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            sqlx::query(
                "UPDATE jobs SET status = 'cancelled', lease_token = NULL, lease_expires_at = NULL,
                     finished_at = $3, updated_at = $3
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            )
            .bind(id)
            .bind(token.as_str())
            .bind(clock::now())
            .execute(pool)
            .await?
            .rows_affected()
        });
        Ok(done == 1)
    }

    /// Takes expired leases away from their (presumed dead) workers and
    /// returns how many jobs it changed. A running job whose lease ran out is
    ///
    /// * cancelled, if a cancel had been requested (nobody is left to
    ///   acknowledge it);
    /// * failed with a reason, if it has used all of its `max_attempts`;
    /// * queued again otherwise, to resume from its checkpoint.
    ///
    /// Run it periodically, e.g. every half lease, but not while the
    /// database has just been away (`jobs::reap_once` says why). Reapers of several processes may run at once: each
    /// statement re-checks `status = 'running'` on the row it changes, so a
    /// job is reaped once.
    pub async fn reap_expired(&self) -> Result<usize, StoreError> {
        let now = clock::now();
        let statements = [
            "UPDATE jobs SET status = 'cancelled', lease_token = NULL, lease_expires_at = NULL,
                 finished_at = $1, updated_at = $1
             WHERE status = 'running' AND lease_expires_at < $1 AND cancel_requested = 1",
            "UPDATE jobs SET status = 'failed', lease_token = NULL, lease_expires_at = NULL,
                 error = 'lease expired on attempt ' || attempts || ' of ' || max_attempts
                         || ' (worker presumed dead); giving up',
                 finished_at = $1, updated_at = $1
             WHERE status = 'running' AND lease_expires_at < $1 AND attempts >= max_attempts",
            "UPDATE jobs SET status = 'queued', lease_token = NULL, lease_expires_at = NULL,
                 updated_at = $1
             WHERE status = 'running' AND lease_expires_at < $1",
        ];
        let changed = with_pool!(self, pool => {
            let mut tx = begin_write(pool, "reap_expired").await?;
            let mut changed = 0;
            for sql in statements {
                changed += sqlx::query(sql)
                    .bind(&now)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
            }
            tx.commit().await?;
            changed
        });
        Ok(usize::try_from(changed).unwrap_or(usize::MAX))
    }
}
