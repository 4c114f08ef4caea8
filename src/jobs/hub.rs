//! The progress hub: wakes streams and idle workers sooner than polling would.
//!
//! The database row is the source of truth; the hub carries no data, only
//! "something changed". Streams re-read the store when woken (and every
//! [`POLL`] anyway, so a second process writing the same file is seen too),
//! and idle workers re-try a claim when a job is queued.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{Notify, broadcast, watch};

/// How often readers re-read the store when nothing woke them.
pub const POLL: Duration = Duration::from_millis(500);

/// Cheap to clone; all clones share the channels.
#[derive(Clone, Debug)]
pub struct Hub {
    changed: Arc<watch::Sender<u64>>,
    queued: Arc<Notify>,
    cancels: broadcast::Sender<Arc<str>>,
}

impl Default for Hub {
    fn default() -> Self {
        Hub {
            changed: Arc::new(watch::channel(0).0),
            queued: Arc::new(Notify::new()),
            cancels: broadcast::channel(64).0,
        }
    }
}

impl Hub {
    /// A hub nobody listens to yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A job's stored state changed (a chunk, a generation, a status).
    pub fn notify_changed(&self) {
        self.changed.send_modify(|n| *n = n.wrapping_add(1));
    }

    /// A job was queued: wake one idle worker (and streams).
    pub fn notify_queued(&self) {
        self.queued.notify_waiters();
        self.notify_changed();
    }

    /// A cancel was requested for job `id`: its worker, if in this process,
    /// heartbeats at once (and reads the request from the store) instead of
    /// at its next period.
    pub fn notify_cancel(&self, id: &str) {
        let _ = self.cancels.send(Arc::from(id));
        self.notify_changed();
    }

    /// Ids of jobs a cancel was requested for, as they come.
    pub fn subscribe_cancels(&self) -> broadcast::Receiver<Arc<str>> {
        self.cancels.subscribe()
    }

    /// A receiver for [`Hub::wait_changed`].
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// Waits until something changed after the receiver last looked, or
    /// [`POLL`] passed.
    pub async fn wait_changed(rx: &mut watch::Receiver<u64>) {
        let _ = tokio::time::timeout(POLL, rx.changed()).await;
    }

    /// Waits until a job is queued or `timeout` passed (workers poll too).
    pub async fn wait_queued(&self, timeout: Duration) {
        let _ = tokio::time::timeout(timeout, self.queued.notified()).await;
    }
}
