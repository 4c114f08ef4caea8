//! What the metrics read from the store, and the timed write transaction.
//!
//! * [`Store::job_counts`] counts jobs by kind and status at scrape time:
//!   the database row is the truth, so the `culdesac_jobs` gauge is not kept
//!   in memory where it could drift.
//! * [`Store::begin_write`] is how every read-then-write transaction starts
//!   (`BEGIN IMMEDIATE`, see the [module docs](super)); it records how long
//!   getting a pooled connection and SQLite's write lock took, as
//!   `culdesac_db_wait_seconds{what}`.

use std::time::Instant;

use sqlx::Transaction;

use super::jobs::{JobKind, JobStatus};
use super::{DbPool, Store, StoreError};

impl Store {
    /// Jobs by kind and status: every kind × status pair, in
    /// [`JobKind::ALL`] × [`JobStatus::ALL`] order, 0 where there are no
    /// rows. Rows of a kind or status this build does not know are left out.
    pub async fn job_counts(&self) -> Result<Vec<(JobKind, JobStatus, u64)>, StoreError> {
        let rows: Vec<(String, String, i64)> = with_pool!(self, pool => {
            sqlx::query_as("SELECT kind, status, COUNT(*) FROM jobs GROUP BY kind, status")
                .fetch_all(pool)
                .await?
        });
        let mut counts: Vec<(JobKind, JobStatus, u64)> = JobKind::ALL
            .into_iter()
            .flat_map(|k| JobStatus::ALL.into_iter().map(move |s| (k, s, 0)))
            .collect();
        for (kind, status, n) in rows {
            let (Some(kind), Some(status)) =
                (JobKind::from_name(&kind), JobStatus::from_name(&status))
            else {
                continue;
            };
            if let Some(slot) = counts
                .iter_mut()
                .find(|(k, s, _)| *k == kind && *s == status)
            {
                slot.2 = u64::try_from(n).unwrap_or(0);
            }
        }
        Ok(counts)
    }
}

/// Begins a read-then-write transaction (`BEGIN IMMEDIATE` on SQLite, `BEGIN`
/// on PostgreSQL, see [`DbPool::begin_rw`]), recording how long it waited for
/// a connection and (on SQLite) the write lock under `what` (the operation:
/// `enqueue`, `claim`, …).
pub(super) async fn begin_write<P: DbPool>(
    pool: &P,
    what: &'static str,
) -> Result<Transaction<'static, P::Db>, sqlx::Error> {
    let start = Instant::now();
    let tx = pool.begin_rw().await;
    crate::metrics::db_wait(what, start.elapsed());
    tx
}
