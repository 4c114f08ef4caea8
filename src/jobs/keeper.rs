//! Holding a lease while a job runs: heartbeats on the async side while the
//! CPU work runs elsewhere, and one stop flag that the work checks at its
//! safe points (each simulated sample, each fitness evaluation).
//!
//! Three things stop a job, and the worker answers each differently once the
//! work has returned: a cancel request (acknowledge it: `cancelled`), a
//! shutdown (hand the job back to the queue, resumable), a lost lease (write
//! nothing more: someone else owns the job now).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::sync::broadcast;
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

use super::Hub;
use super::retry::{LeaseClock, heartbeat_within};
use crate::store::{LeaseStatus, LeaseToken, Store};

/// Why a job stopped before finishing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// A client asked for it.
    Cancelled,
    /// The server is shutting down.
    Shutdown,
    /// The lease was taken away.
    LeaseLost,
}

/// The flags a running job's work reads, and its lease's clock.
#[derive(Debug)]
pub struct StopFlags {
    /// Set for any reason; what the work polls.
    pub stop: Arc<AtomicBool>,
    cancelled: AtomicBool,
    shutdown: AtomicBool,
    lost: AtomicBool,
    /// Until when the lease is surely held (the keeper renews it); what a
    /// retried write checks ([`super::retry`]).
    pub lease: LeaseClock,
}

impl StopFlags {
    /// Flags with nothing raised, for a lease of `lease` taken just now.
    pub fn new(lease: Duration) -> Self {
        StopFlags {
            stop: Arc::default(),
            cancelled: AtomicBool::default(),
            shutdown: AtomicBool::default(),
            lost: AtomicBool::default(),
            lease: LeaseClock::new(lease),
        }
    }

    fn raise(&self, reason: StopReason) {
        let flag = match reason {
            StopReason::Cancelled => &self.cancelled,
            StopReason::Shutdown => &self.shutdown,
            StopReason::LeaseLost => &self.lost,
        };
        flag.store(true, Ordering::Release);
        self.stop.store(true, Ordering::Release);
    }

    /// Marks the lease lost (a lease-guarded write matched nothing).
    pub fn lease_lost(&self) {
        self.raise(StopReason::LeaseLost);
    }

    /// Whether a heartbeat (or a lease-guarded write) found the lease taken.
    pub fn lease_is_lost(&self) -> bool {
        self.lost.load(Ordering::Acquire)
    }

    /// Whether the work should stop.
    pub fn should_stop(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// The most binding reason raised so far: a lost lease forbids any
    /// write, a cancel wins over a shutdown.
    pub fn reason(&self) -> Option<StopReason> {
        if self.lost.load(Ordering::Acquire) {
            Some(StopReason::LeaseLost)
        } else if self.cancelled.load(Ordering::Acquire) {
            Some(StopReason::Cancelled)
        } else if self.shutdown.load(Ordering::Acquire) {
            Some(StopReason::Shutdown)
        } else {
            None
        }
    }
}

/// Heartbeats a claimed job until dropped.
pub struct LeaseKeeper {
    flags: Arc<StopFlags>,
    task: JoinHandle<()>,
}

impl LeaseKeeper {
    /// Starts heartbeating job `id` every third of `lease`, raising the stop
    /// flags on a cancel request, a lost lease, or `shutdown`.
    pub fn start(
        store: Store,
        hub: &Hub,
        id: String,
        token: LeaseToken,
        lease: Duration,
        shutdown: CancellationToken,
    ) -> LeaseKeeper {
        let flags = Arc::new(StopFlags::new(lease));
        let task_flags = Arc::clone(&flags);
        let mut cancels = Some(hub.subscribe_cancels());
        let period = (lease / 3).max(Duration::from_millis(50));
        let task = tokio::spawn(async move {
            let flags = task_flags;
            let mut tick = tokio::time::interval(period);
            tick.tick().await;
            loop {
                tokio::select! {
                    _ = shutdown.cancelled() => {
                        flags.raise(StopReason::Shutdown);
                        // Keep the lease alive until the worker hands the job back.
                        shutdown_heartbeats(&store, &flags, &id, &token, lease, period).await;
                        return;
                    }
                    _ = tick.tick() => {}
                    // A cancel request for this job (or missed messages):
                    // heartbeat now; the store says whether it is ours.
                    got = next_cancel(&mut cancels) => match got {
                        Ok(cancelled) if *cancelled != *id => continue,
                        Err(broadcast::error::RecvError::Closed) => {
                            cancels = None;
                            continue;
                        }
                        _ => {}
                    },
                }
                let sent = tokio::time::Instant::now();
                match heartbeat_within(lease, store.heartbeat(&id, &token, lease, None)).await {
                    Ok(LeaseStatus::Held { cancel_requested }) => {
                        flags.lease.renewed(sent);
                        if cancel_requested {
                            flags.raise(StopReason::Cancelled);
                        }
                    }
                    Ok(LeaseStatus::Lost) => {
                        flags.raise(StopReason::LeaseLost);
                        return;
                    }
                    Err(e) => {
                        // Tried again at the next tick; the lease clock runs
                        // on meanwhile.
                        super::retry::count(&e);
                        tracing::warn!(job_id = %id, error = %e, "heartbeat failed");
                    }
                }
            }
        });
        LeaseKeeper { flags, task }
    }

    /// The flags the work reads.
    pub fn flags(&self) -> Arc<StopFlags> {
        Arc::clone(&self.flags)
    }
}

/// Dropping the keeper stops the heartbeats: a job's `run` keeps it until
/// its last write has landed (or given up), so the lease stays renewed
/// while a final write is retried.
impl Drop for LeaseKeeper {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// The next cancel announcement, or never once the channel is closed.
pub(super) async fn next_cancel(
    cancels: &mut Option<broadcast::Receiver<Arc<str>>>,
) -> Result<Arc<str>, broadcast::error::RecvError> {
    match cancels {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

async fn shutdown_heartbeats(
    store: &Store,
    flags: &StopFlags,
    id: &str,
    token: &LeaseToken,
    lease: Duration,
    period: Duration,
) {
    loop {
        let sent = tokio::time::Instant::now();
        match heartbeat_within(lease, store.heartbeat(id, token, lease, None)).await {
            Ok(LeaseStatus::Held { .. }) => flags.lease.renewed(sent),
            Err(_) => {}
            Ok(LeaseStatus::Lost) => return,
        }
        tokio::time::sleep(period).await;
    }
}
