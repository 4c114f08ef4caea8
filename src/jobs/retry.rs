//! A job's writes survive a database blip: a transient error
//! ([`Transient`]: a dropped connection, a restart, a lock, contention, a
//! full disk) is retried with bounded exponential backoff for as long as
//! the writer still holds its lease; a permanent one is not retried.
//!
//! "Holds its lease" is the store's rule: the reaper, not the clock, takes
//! a lease away. While the database is away nobody can reap, and once it is
//! back reapers wait one lease (`jobs::reap_once`) while the job's
//! heartbeats renew it; so a writer retries on through an outage, and the
//! first try after it either lands or finds its lease token replaced
//! (`false`/`None`: the lease is lost, and the writer stops quietly while
//! another worker resumes the job, as after a crash). Every write names its
//! token in the same statement, so a stale writer can change nothing.
//!
//! The retries are bounded by [`RETRY_BUDGET`]. At its end, the writer's
//! [`LeaseClock`] says which case it is in: heartbeats still land (the
//! database answers, but keeps refusing this one write: not a blip), and
//! the job fails with an error that says so; or none has landed for a lease
//! (the database has been away that long), and the writer stops quietly,
//! the job to be resumed once the database is back. Each try is also
//! bounded ([`TRY_TIMEOUT`]): a statement stuck on a silent network path
//! counts as a lost connection.
//!
//! Every retry counts in `culdesac_db_retries_total{reason}`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

use crate::store::{StoreError, Transient};

/// The first wait before a retry; each next one doubles, up to
/// [`MAX_BACKOFF`].
pub const FIRST_BACKOFF: Duration = Duration::from_millis(50);

/// The longest wait between two tries.
pub const MAX_BACKOFF: Duration = Duration::from_secs(2);

/// How long one write is retried, before the job fails with the transient
/// error (if its heartbeats land) or is left to be resumed (if they do not):
/// 60 s, longer than a PostgreSQL restart or a failover, shorter than an
/// outage worth paging for.
pub const RETRY_BUDGET: Duration = Duration::from_secs(60);

/// How long one try may take before it counts as a lost connection (a
/// statement whose packets go nowhere waits for TCP's own timeout, many
/// minutes).
pub const TRY_TIMEOUT: Duration = Duration::from_secs(30);

/// Until when a lease is surely ours: the time its last renewal was sent
/// plus the lease. The reaper takes a lease only once its stored expiry has
/// passed, and the stored expiry is at least this (the store's clock is
/// read after the renewal was sent), so before this instant no other
/// worker can hold the job.
#[derive(Debug)]
pub struct LeaseClock {
    origin: Instant,
    lease: Duration,
    held_until_ms: AtomicU64,
}

impl LeaseClock {
    /// A lease of `lease` taken now (a claim that just returned).
    pub fn new(lease: Duration) -> Self {
        let clock = LeaseClock {
            origin: Instant::now(),
            lease,
            held_until_ms: AtomicU64::new(0),
        };
        clock.renewed(clock.origin);
        clock
    }

    /// A renewal sent at `sent` was acknowledged.
    pub fn renewed(&self, sent: Instant) {
        let until = sent.saturating_duration_since(self.origin) + self.lease;
        let ms = u64::try_from(until.as_millis()).unwrap_or(u64::MAX);
        self.held_until_ms.fetch_max(ms, Ordering::AcqRel);
    }

    /// Whether the lease is surely still ours.
    pub fn held(&self) -> bool {
        let until = Duration::from_millis(self.held_until_ms.load(Ordering::Acquire));
        Instant::now() < self.origin + until
    }
}

/// Why [`write()`] gave up.
#[derive(Debug)]
pub enum GaveUp {
    /// A permanent error: fail the job with it.
    Permanent(StoreError),
    /// Still transient after the retry budget (the second field) while
    /// heartbeats land: fail the job, saying so.
    Exhausted(StoreError, Duration),
    /// The lease is lost (a heartbeat found it taken), or no heartbeat has
    /// landed for a lease by the end of the budget: write nothing more, the
    /// job resumes elsewhere.
    LeaseExpired(StoreError),
    /// The process is shutting down: write nothing more, the job's lease
    /// runs out and it resumes after the restart.
    Shutdown(StoreError),
}

impl GaveUp {
    /// The job's stored error, for the two that fail it (`None`: stop
    /// quietly). `what` names the write (`"storing the trajectory"`).
    pub fn job_error(&self, what: &str) -> Option<String> {
        match self {
            GaveUp::Permanent(e) => {
                Some(format!("{what} failed: {e} (a permanent database error)"))
            }
            GaveUp::Exhausted(e, budget) => Some(format!(
                "{what} failed: {e} (a transient database error that lasted past the {} s retry budget)",
                budget.as_secs_f64()
            )),
            GaveUp::LeaseExpired(_) | GaveUp::Shutdown(_) => None,
        }
    }
}

/// Runs `op` until it succeeds, retrying a transient error after a backoff
/// (50 ms doubling to 2 s) until `lost()` says the lease was taken, `budget`
/// (the service uses [`RETRY_BUDGET`]) runs out or the process shuts down.
/// `lease` decides what the end of the budget means (see the module docs).
/// `what` and `job_id` go into the logs.
pub async fn write<T, F>(
    what: &'static str,
    job_id: &str,
    lease: &LeaseClock,
    lost: &(dyn Fn() -> bool + Sync),
    budget: Duration,
    shutdown: &CancellationToken,
    mut op: impl FnMut() -> F,
) -> Result<T, GaveUp>
where
    F: Future<Output = Result<T, StoreError>>,
{
    let started = Instant::now();
    let mut backoff = FIRST_BACKOFF;
    let mut tries = 0u32;
    loop {
        let tried = tokio::select! {
            _ = shutdown.cancelled() => None,
            tried = tokio::time::timeout(TRY_TIMEOUT, op()) => Some(tried),
        };
        let error = match tried {
            None => return Err(GaveUp::Shutdown(timed_out())),
            Some(Ok(Ok(done))) => {
                if tries > 0 {
                    tracing::info!(
                        job_id,
                        what,
                        tries = tries + 1,
                        "database write went through after retries"
                    );
                }
                return Ok(done);
            }
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => timed_out(),
        };
        let Some(reason) = error.transient() else {
            return Err(GaveUp::Permanent(error));
        };
        if shutdown.is_cancelled() {
            return Err(GaveUp::Shutdown(error));
        }
        if lost() {
            return Err(GaveUp::LeaseExpired(error));
        }
        if started.elapsed() + backoff > budget {
            if lease.held() {
                return Err(GaveUp::Exhausted(error, budget));
            }
            tracing::warn!(job_id, what, error = %error, "the database stayed away past the retry budget; leaving the job to be resumed");
            return Err(GaveUp::LeaseExpired(error));
        }
        crate::metrics::db_retry(reason.as_str());
        tries += 1;
        tracing::warn!(job_id, what, reason = reason.as_str(), tries, error = %error, "transient database error; retrying");
        tokio::select! {
            _ = shutdown.cancelled() => return Err(GaveUp::Shutdown(error)),
            _ = tokio::time::sleep(backoff) => {}
        }
        backoff = (backoff * 2).min(MAX_BACKOFF);
    }
}

/// A heartbeat (a job's or a work chunk's), given at most `lease`: one that
/// takes longer is moot (the lease may have been taken meanwhile), and one
/// stuck on a connection whose packets go nowhere (a cut link) would
/// otherwise wait for TCP's timeout, many minutes, and hold up every
/// heartbeat after it, so that the worker would not hear that its lease was
/// taken once the link is back.
pub(super) async fn heartbeat_within<T>(
    lease: Duration,
    beat: impl Future<Output = Result<T, StoreError>>,
) -> Result<T, StoreError> {
    tokio::time::timeout(lease, beat)
        .await
        .unwrap_or_else(|_| Err(timed_out()))
}

/// A try that outlived its bound ([`TRY_TIMEOUT`], a heartbeat's lease), as
/// the error of a lost connection.
fn timed_out() -> StoreError {
    StoreError::connection_lost(
        std::io::ErrorKind::TimedOut,
        "no answer from the database within the try timeout",
    )
}

/// Counts a transient failure of a call that its loop makes again anyway
/// (a heartbeat, a claim, a reap), so `culdesac_db_retries_total` sees
/// every retry.
pub fn count(error: &StoreError) -> Option<Transient> {
    let reason = error.transient()?;
    crate::metrics::db_retry(reason.as_str());
    Some(reason)
}

#[cfg(test)]
mod tests {
    //! Real time, short leases: each test takes well under a second or two.
    //! What they check is which way `write` ends, not how fast.
    use super::*;

    fn dropped() -> StoreError {
        StoreError::connection_lost(std::io::ErrorKind::ConnectionReset, "reset")
    }

    /// `write` of `op` with a named test write and no shutdown.
    async fn attempt<T, F>(
        lease: &LeaseClock,
        lost: &(dyn Fn() -> bool + Sync),
        budget: Duration,
        op: impl FnMut() -> F,
    ) -> Result<T, GaveUp>
    where
        F: Future<Output = Result<T, StoreError>>,
    {
        write(
            "a test write",
            "job",
            lease,
            lost,
            budget,
            &CancellationToken::new(),
            op,
        )
        .await
    }

    async fn failing(lease: &LeaseClock, budget: Duration, shutdown: &CancellationToken) -> GaveUp {
        write(
            "a test write",
            "job",
            lease,
            &|| false,
            budget,
            shutdown,
            || std::future::ready(Err::<(), _>(dropped())),
        )
        .await
        .unwrap_err()
    }

    #[tokio::test]
    async fn a_transient_error_is_retried_until_the_write_goes_through() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let mut calls = 0;
        let done = attempt(&lease, &|| false, RETRY_BUDGET, || {
            calls += 1;
            let result = if calls < 4 { Err(dropped()) } else { Ok(calls) };
            std::future::ready(result)
        })
        .await
        .expect("goes through");
        assert_eq!(done, 4);
    }

    #[tokio::test]
    async fn a_permanent_error_is_not_retried() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let mut calls = 0;
        let gave = attempt(&lease, &|| false, RETRY_BUDGET, || {
            calls += 1;
            std::future::ready(Err::<(), _>(StoreError::Corrupt("bad row".into())))
        })
        .await
        .unwrap_err();
        assert_eq!(calls, 1);
        assert!(matches!(gave, GaveUp::Permanent(_)));
        assert!(gave.job_error("storing x").unwrap().contains("permanent"));
    }

    #[tokio::test]
    async fn retries_go_on_past_the_lease_and_stop_quietly_when_the_database_stays_away() {
        // No heartbeat lands: the lease runs out at 300 ms, the retries go
        // on (no reaper can take it while the database is away), and at the
        // end of the budget the writer leaves the job to be resumed.
        let lease = LeaseClock::new(Duration::from_millis(300));
        let start = Instant::now();
        let gave = failing(&lease, Duration::from_secs(1), &CancellationToken::new()).await;
        assert!(matches!(gave, GaveUp::LeaseExpired(_)), "{gave:?}");
        assert!(gave.job_error("storing x").is_none(), "no stored error");
        assert!(
            start.elapsed() >= Duration::from_millis(700),
            "retried past the lease"
        );
        assert!(!lease.held());
    }

    #[tokio::test]
    async fn a_lease_found_taken_ends_the_retries() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let mut calls = 0;
        let gave = attempt(&lease, &|| true, RETRY_BUDGET, || {
            calls += 1;
            std::future::ready(Err::<(), _>(dropped()))
        })
        .await
        .unwrap_err();
        assert_eq!(calls, 1);
        assert!(matches!(gave, GaveUp::LeaseExpired(_)), "{gave:?}");
    }

    #[tokio::test]
    async fn a_try_that_never_answers_counts_as_a_lost_connection() {
        assert_eq!(timed_out().transient(), Some(Transient::Connection));
    }

    #[tokio::test]
    async fn renewals_keep_the_lease_and_the_budget_bounds_the_retries() {
        let lease = std::sync::Arc::new(LeaseClock::new(Duration::from_millis(300)));
        // A keeper whose heartbeats land while the write keeps failing.
        let keeper = {
            let lease = std::sync::Arc::clone(&lease);
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    lease.renewed(Instant::now());
                }
            })
        };
        let gave = failing(&lease, Duration::from_secs(1), &CancellationToken::new()).await;
        keeper.abort();
        assert!(matches!(gave, GaveUp::Exhausted(..)), "{gave:?}");
        let error = gave.job_error("storing the trajectory").unwrap();
        assert!(
            error.starts_with("storing the trajectory failed: database error: ")
                && error.contains("1 s retry budget"),
            "{error}"
        );
    }

    #[tokio::test]
    async fn a_shutdown_ends_the_retries() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let shutdown = CancellationToken::new();
        let stopper = {
            let shutdown = shutdown.clone();
            tokio::spawn(async move {
                tokio::time::sleep(Duration::from_millis(200)).await;
                shutdown.cancel();
            })
        };
        let gave = failing(&lease, RETRY_BUDGET, &shutdown).await;
        stopper.await.unwrap();
        assert!(matches!(gave, GaveUp::Shutdown(_)), "{gave:?}");
    }

    #[test]
    fn a_lease_clock_counts_from_the_latest_renewal_sent() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        runtime.block_on(async {
            let lease = LeaseClock::new(Duration::from_secs(3600));
            let origin = lease.origin;
            lease.renewed(origin + Duration::from_secs(10));
            // An older renewal acknowledged late never shortens it.
            lease.renewed(origin);
            let until = lease.held_until_ms.load(Ordering::Acquire);
            assert_eq!(until, 3_610_000);
            assert!(lease.held());
            let expired = LeaseClock::new(Duration::ZERO);
            assert!(!expired.held());
        });
    }
}
