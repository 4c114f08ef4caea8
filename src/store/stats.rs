//! What the metrics read from the store: [`Store::job_counts`] counts jobs
//! by kind and status at scrape time. The database row is the truth, so the
//! `culdesac_jobs` gauge is not kept in memory where it could drift. (The
//! other store metric, `culdesac_db_wait_seconds`, is recorded by
//! `begin_write` in the module root, where every write transaction starts.)

use super::jobs::{JobKind, JobStatus};
use super::{Store, StoreError};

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
