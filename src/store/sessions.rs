//! Storing a session (an external controller's episode, `crate::sessions`)
//! as the episode it was, in one transaction: the job row (already
//! finished: `completed` with an outcome, or `cancelled` when the client
//! deleted it or it expired), its trajectory chunks and summary, and its
//! recorded commands (`session_commands`, migration 0004).
//!
//! A session never passes through the queue: it ran in the API process that
//! served it, so the row is written finished, with no lease, and no worker
//! ever sees it. From then on it is an episode like any other (read, listed,
//! deleted, retained, counted against the quotas as a finished episode).

use serde_json::Value;

use super::begin_write;
use super::jobs::{self, JobKind, JobRecord};
use super::{DbPool, Owner, Store, StoreError, clock};

/// A finished session, ready to store.
#[derive(Debug)]
pub struct SessionEpisode<'a> {
    /// The episode payload (`crate::jobs::EpisodePayload` as JSON).
    pub payload: &'a Value,
    /// The episode result (`crate::jobs::EpisodeResult` as JSON).
    pub result: &'a Value,
    /// `true` for a session that ended without an outcome (deleted, expired).
    pub cancelled: bool,
    /// Why it ended without an outcome, for the episode's `error`.
    pub error: Option<&'a str>,
    /// The encoded trajectory chunks (`codec::encode`) and their sample counts.
    pub chunks: &'a [(u32, Vec<u8>)],
    /// The encoded commands.
    pub commands: &'a [u8],
    /// How many commands they are.
    pub command_count: u64,
    /// Who ran it.
    pub owner: &'a Owner,
    /// When the session began (RFC 3339, the store's format).
    pub started_at: &'a str,
}

impl Store {
    /// Stores a finished session as an episode and returns it.
    pub async fn store_session_episode(
        &self,
        episode: &SessionEpisode<'_>,
    ) -> Result<JobRecord, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "store_session_episode").await?;
        lock_inserts!(pool, tx);
        let (id, now) = clock::new_row();
        let status = if episode.cancelled { "cancelled" } else { "completed" };
        sqlx::query(
            "INSERT INTO jobs (id, kind, status, payload, result, error, priority, attempts,
                               max_attempts, created_at, started_at, finished_at, updated_at,
                               owner, owner_key)
             VALUES ($1, $2, $3, $4, $5, $6, 0, 1, 1, $7, $8, $7, $7, $9, $10)",
        )
        .bind(&id)
        .bind(JobKind::Episode.as_str())
        .bind(status)
        .bind(clock::json_text(episode.payload))
        .bind(clock::json_text(episode.result))
        .bind(episode.error)
        .bind(&now)
        .bind(episode.started_at)
        .bind(episode.owner.name.as_deref())
        .bind(episode.owner.key_id.as_deref())
        .execute(&mut *tx)
        .await?;
        let (mut samples, mut bytes) = (0i64, 0i64);
        for (seq, (count, chunk)) in episode.chunks.iter().enumerate() {
            sqlx::query(
                "INSERT INTO trajectory_chunks (job_id, attempt, seq, sample_count, bytes)
                 VALUES ($1, 1, $2, $3, $4)",
            )
            .bind(&id)
            .bind(i64::try_from(seq).unwrap_or(i64::MAX))
            .bind(i64::from(*count))
            .bind(chunk.as_slice())
            .execute(&mut *tx)
            .await?;
            samples += i64::from(*count);
            bytes += i64::try_from(chunk.len()).unwrap_or(i64::MAX);
        }
        sqlx::query(
            "INSERT INTO trajectories (job_id, attempt, chunk_count, sample_count, byte_count,
                                       updated_at)
             VALUES ($1, 1, $2, $3, $4, $5)",
        )
        .bind(&id)
        .bind(i64::try_from(episode.chunks.len()).unwrap_or(i64::MAX))
        .bind(samples)
        .bind(bytes)
        .bind(&now)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO session_commands (job_id, command_count, commands) VALUES ($1, $2, $3)",
        )
        .bind(&id)
        .bind(i64::try_from(episode.command_count).unwrap_or(i64::MAX))
        .bind(episode.commands)
        .execute(&mut *tx)
        .await?;
        let row = sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE id = $1"))
            .bind(&id)
            .fetch_one(&mut *tx)
            .await?;
        let job = jobs::from_row(&row)?;
        tx.commit().await?;
        Ok(job)
        })
    }

    /// The recorded commands of a session's episode (count, encoded bytes);
    /// `None` for an episode that did not run as a session.
    pub async fn session_commands(
        &self,
        job_id: &str,
    ) -> Result<Option<(u64, Vec<u8>)>, StoreError> {
        with_pool!(self, pool => {
            let row: Option<(i64, Vec<u8>)> = sqlx::query_as(
                "SELECT command_count, commands FROM session_commands WHERE job_id = $1",
            )
            .bind(job_id)
            .fetch_optional(pool)
            .await?;
            Ok(row.map(|(n, bytes)| (u64::try_from(n).unwrap_or(0), bytes)))
        })
    }
}
