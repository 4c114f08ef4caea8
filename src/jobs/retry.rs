//! A job's writes survive a database blip: a transient error
//! ([`Transient`]: a dropped connection, a restart, a lock, contention, a
//! full disk) is retried with bounded exponential backoff for as long as
//! the writer still holds its lease; a permanent one is not retried.
//!
//! Why the lease bounds the retries: a lease-holder that cannot reach the
//! database cannot heartbeat either, so once its lease has run out by its
//! own clock the reaper of some process may already have handed the job to
//! another worker. Writing on would be harmless (every lease-holder's write
//! names its lease token in the same statement, so a stale one matches
//! nothing), but pointless; the writer stops quietly and the job resumes
//! elsewhere, as after a crash. While the lease is held, the retries are
//! bounded by [`RETRY_BUDGET`] too: a database that answers heartbeats but
//! keeps refusing one write for that long is not having a blip, and the job
//! fails with an error that says so.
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

/// How long one write is retried while its lease is still held, before the
/// job fails with the transient error (60 s: longer than a PostgreSQL
/// restart or a failover, shorter than an outage worth paging for).
pub const RETRY_BUDGET: Duration = Duration::from_secs(60);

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

/// Why [`write`] gave up.
#[derive(Debug)]
pub enum GaveUp {
    /// A permanent error: fail the job with it.
    Permanent(StoreError),
    /// Still transient after the retry budget (the second field) with the
    /// lease held: fail the job, saying so.
    Exhausted(StoreError, Duration),
    /// The lease ran out while retrying: write nothing more, the job
    /// resumes elsewhere.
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
/// (50 ms doubling to 2 s) while `lease` is held, `budget` (the service uses
/// [`RETRY_BUDGET`]) lasts and the process is not shutting down. `what` and
/// `job_id` go into the logs.
pub async fn write<T, F>(
    what: &'static str,
    job_id: &str,
    lease: &LeaseClock,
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
        let error = match op().await {
            Ok(done) => {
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
            Err(e) => e,
        };
        let Some(reason) = error.transient() else {
            return Err(GaveUp::Permanent(error));
        };
        if shutdown.is_cancelled() {
            return Err(GaveUp::Shutdown(error));
        }
        if !lease.held() {
            tracing::warn!(job_id, what, error = %error, "lease ran out while the database was away; leaving the job to be resumed");
            return Err(GaveUp::LeaseExpired(error));
        }
        if started.elapsed() + backoff > budget {
            return Err(GaveUp::Exhausted(error, budget));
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
        StoreError::Database(sqlx::Error::Io(std::io::Error::new(
            std::io::ErrorKind::ConnectionReset,
            "reset",
        )))
    }

    async fn failing(lease: &LeaseClock, budget: Duration, shutdown: &CancellationToken) -> GaveUp {
        write("a test write", "job", lease, budget, shutdown, || {
            std::future::ready(Err::<(), _>(dropped()))
        })
        .await
        .unwrap_err()
    }

    #[tokio::test]
    async fn a_transient_error_is_retried_until_the_write_goes_through() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let mut calls = 0;
        let done = write(
            "a test write",
            "job",
            &lease,
            RETRY_BUDGET,
            &CancellationToken::new(),
            || {
                calls += 1;
                let result = if calls < 4 { Err(dropped()) } else { Ok(calls) };
                std::future::ready(result)
            },
        )
        .await
        .expect("goes through");
        assert_eq!(done, 4);
    }

    #[tokio::test]
    async fn a_permanent_error_is_not_retried() {
        let lease = LeaseClock::new(Duration::from_secs(30));
        let mut calls = 0;
        let gave = write(
            "a test write",
            "job",
            &lease,
            RETRY_BUDGET,
            &CancellationToken::new(),
            || {
                calls += 1;
                std::future::ready(Err::<(), _>(StoreError::Corrupt("bad row".into())))
            },
        )
        .await
        .unwrap_err();
        assert_eq!(calls, 1);
        assert!(matches!(gave, GaveUp::Permanent(_)));
        assert!(gave.job_error("storing x").unwrap().contains("permanent"));
    }

    #[tokio::test]
    async fn retries_stop_quietly_once_the_lease_runs_out() {
        let lease = LeaseClock::new(Duration::from_millis(300));
        let gave = failing(&lease, RETRY_BUDGET, &CancellationToken::new()).await;
        assert!(matches!(gave, GaveUp::LeaseExpired(_)), "{gave:?}");
        assert!(gave.job_error("storing x").is_none(), "no stored error");
        assert!(!lease.held());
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
