//! Retention (an adapter): deleting finished jobs some time after they
//! finished, so the database does not only grow.
//!
//! `culdesac serve --retention-days D` ([`crate::config::Limits::retention`])
//! starts [`Retention::spawn`]: a task that runs one pass at start and then
//! every [`period`] (an hour for any retention of a day or more). A pass
//! deletes every completed, failed or cancelled job that finished more than
//! the retention ago, in batches of [`BATCH`] jobs
//! ([`crate::store::Store::delete_finished_before`], one transaction each,
//! also bounded by trajectory bytes), pausing [`PAUSE`] between batches so
//! requests and workers get SQLite's write lock in between. After each
//! batch commits, the `on_deleted` callback gets the deleted ids — the
//! service evicts them from its read cache of completed episodes — and the
//! pass logs what it deleted. Scenarios and controllers are never deleted.
//! Without a retention nothing is deleted.

use std::sync::Arc;
use std::time::Duration;

use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

use crate::store::{Store, StoreError, timestamp_before};

/// Jobs deleted per transaction at most.
pub const BATCH: u32 = 500;
/// The pause between two batches of one pass.
pub const PAUSE: Duration = Duration::from_millis(50);
/// The longest time between two passes.
pub const MAX_PERIOD: Duration = Duration::from_secs(3600);
/// The shortest time between two passes (for retentions far below a day,
/// which only tests use).
pub const MIN_PERIOD: Duration = Duration::from_secs(1);

/// Called with the ids of each batch of deleted jobs, after it committed.
pub type OnDeleted = Arc<dyn Fn(&[String]) + Send + Sync>;

/// Time between passes for a retention of `keep`: a 24th of it, between
/// [`MIN_PERIOD`] and [`MAX_PERIOD`] — hourly for a day or more, so a job is
/// deleted at most an hour after it became due.
pub fn period(keep: Duration) -> Duration {
    (keep / 24).clamp(MIN_PERIOD, MAX_PERIOD)
}

/// Deletes finished jobs from one store and tells `on_deleted`.
#[derive(Clone)]
pub struct Retention {
    store: Store,
    on_deleted: OnDeleted,
}

impl std::fmt::Debug for Retention {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Retention").finish_non_exhaustive()
    }
}

impl Retention {
    /// Retention over `store`, calling `on_deleted` after each batch.
    pub fn new(store: Store, on_deleted: OnDeleted) -> Self {
        Retention { store, on_deleted }
    }

    /// One pass now: deletes every finished job whose `finished_at` is
    /// before `cutoff` (a stored timestamp, e.g. from
    /// [`crate::store::timestamp_before`]), batch by batch. Returns how many
    /// it deleted.
    pub async fn run_once(&self, cutoff: &str) -> Result<usize, StoreError> {
        self.pass(cutoff, None).await
    }

    async fn pass(
        &self,
        cutoff: &str,
        shutdown: Option<&CancellationToken>,
    ) -> Result<usize, StoreError> {
        let mut total = 0;
        loop {
            let ids = self.store.delete_finished_before(cutoff, BATCH).await?;
            if ids.is_empty() {
                return Ok(total);
            }
            (self.on_deleted)(&ids);
            total += ids.len();
            tracing::debug!(count = ids.len(), ids = ?ids, "retention deleted a batch");
            if shutdown.is_some_and(CancellationToken::is_cancelled) {
                return Ok(total);
            }
            tokio::time::sleep(PAUSE).await;
        }
    }

    /// Runs a pass at start and then every [`period`]`(keep)` until
    /// `shutdown` fires (a pass in progress stops after its current batch).
    pub fn spawn(self, keep: Duration, shutdown: CancellationToken) -> JoinHandle<()> {
        let every = period(keep);
        tracing::info!(
            retention_s = keep.as_secs(),
            period_s = every.as_secs(),
            "retention enabled"
        );
        tokio::spawn(async move {
            loop {
                let cutoff = timestamp_before(keep);
                let started = std::time::Instant::now();
                match self.pass(&cutoff, Some(&shutdown)).await {
                    Ok(0) => tracing::debug!(%cutoff, "retention: nothing to delete"),
                    Ok(deleted) => tracing::info!(
                        deleted,
                        %cutoff,
                        elapsed_ms = started.elapsed().as_millis() as u64,
                        "retention deleted finished jobs that finished before the cutoff"
                    ),
                    Err(e) => tracing::error!(error = %e, "retention pass failed"),
                }
                tokio::select! {
                    _ = shutdown.cancelled() => return,
                    _ = tokio::time::sleep(every) => {}
                }
            }
        })
    }
}
