//! The progress hub: wakes streams and idle workers sooner than polling would.
//!
//! The database row is the source of truth; the hub carries no data, only
//! "something changed". Streams re-read the store when woken (and every
//! [`POLL`] anyway, so a second process writing the same file is seen too),
//! and idle workers re-try a claim when a job is queued.
//!
//! Across processes ([`Hub::relayed`]): on PostgreSQL every signal is also
//! sent as a `NOTIFY` (through [`Store::notify`]) and every other process's
//! `NOTIFY` is raised here, so an SSE client on an API process wakes as soon
//! as a worker process stores a chunk or a generation, an idle worker wakes
//! when another process queues a job, and a cancel reaches the worker's
//! heartbeat at once. Lost notifications (a dropped connection) only cost a
//! [`POLL`]: readers re-read the rows anyway. On SQLite there is no channel
//! between processes and the poll is the only path.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{Notify, broadcast, mpsc, watch};
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

use crate::store::Store;

/// What the hub tells other processes.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Signal {
    Changed,
    Queued,
    Cancel(Arc<str>),
}

/// How often readers re-read the store when nothing woke them.
pub const POLL: Duration = Duration::from_millis(500);

/// Cheap to clone; all clones share the channels.
#[derive(Clone, Debug)]
pub struct Hub {
    changed: Arc<watch::Sender<u64>>,
    queued: Arc<Notify>,
    cancels: broadcast::Sender<Arc<str>>,
    /// To the relay task, when other processes are told (PostgreSQL).
    outbox: Option<mpsc::UnboundedSender<Signal>>,
}

impl Default for Hub {
    fn default() -> Self {
        Hub {
            changed: Arc::new(watch::channel(0).0),
            queued: Arc::new(Notify::new()),
            cancels: broadcast::channel(64).0,
            outbox: None,
        }
    }
}

impl Hub {
    /// A hub nobody listens to yet, for this process only.
    pub fn new() -> Self {
        Self::default()
    }

    /// A hub that also tells the other processes on `store`'s database and
    /// hears them (PostgreSQL `LISTEN/NOTIFY`; on SQLite the same as
    /// [`Hub::new`] and no task). The relay task ends with `shutdown`.
    pub async fn relayed(
        store: &Store,
        shutdown: CancellationToken,
    ) -> anyhow::Result<(Hub, Option<JoinHandle<()>>)> {
        let Some(listener) = store.listen().await? else {
            return Ok((Hub::new(), None));
        };
        let (tx, rx) = mpsc::unbounded_channel();
        let hub = Hub {
            outbox: Some(tx),
            ..Hub::default()
        };
        let local = Hub {
            outbox: None,
            ..hub.clone()
        };
        let task = tokio::spawn(relay(store.clone(), local, listener, rx, shutdown));
        Ok((hub, Some(task)))
    }

    fn send(&self, signal: Signal) {
        if let Some(outbox) = &self.outbox {
            let _ = outbox.send(signal);
        }
    }

    /// A job's stored state changed (a chunk, a generation, a status).
    pub fn notify_changed(&self) {
        self.changed.send_modify(|n| *n = n.wrapping_add(1));
        self.send(Signal::Changed);
    }

    /// A job was queued: wake one idle worker (and streams).
    pub fn notify_queued(&self) {
        self.queued.notify_waiters();
        self.changed.send_modify(|n| *n = n.wrapping_add(1));
        self.send(Signal::Queued);
    }

    /// A cancel was requested for job `id`: its worker, if in this process,
    /// heartbeats at once (and reads the request from the store) instead of
    /// at its next period.
    pub fn notify_cancel(&self, id: &str) {
        let _ = self.cancels.send(Arc::from(id));
        self.changed.send_modify(|n| *n = n.wrapping_add(1));
        self.send(Signal::Cancel(Arc::from(id)));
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

/// The payload of a `NOTIFY`: `<process> changed`, `<process> queued` or
/// `<process> cancel <job id>`.
fn encode(process: &str, signal: &Signal) -> String {
    match signal {
        Signal::Changed => format!("{process} changed"),
        Signal::Queued => format!("{process} queued"),
        Signal::Cancel(id) => format!("{process} cancel {id}"),
    }
}

/// Raises another process's notification on `local` (a hub without an
/// outbox, so nothing is sent back); our own are ignored.
fn raise(local: &Hub, process: &str, payload: &str) {
    let mut words = payload.splitn(3, ' ');
    let (Some(from), Some(what)) = (words.next(), words.next()) else {
        return;
    };
    if from == process {
        return;
    }
    match (what, words.next()) {
        ("queued", _) => local.notify_queued(),
        ("cancel", Some(id)) => local.notify_cancel(id),
        _ => local.notify_changed(),
    }
}

/// Sends this process's signals as `NOTIFY` (a burst of equal signals as
/// one) and raises the other processes' on `local`.
async fn relay(
    store: Store,
    local: Hub,
    mut listener: crate::store::Listener,
    mut outbox: mpsc::UnboundedReceiver<Signal>,
    shutdown: CancellationToken,
) {
    let process = uuid::Uuid::new_v4().simple().to_string();
    loop {
        tokio::select! {
            _ = shutdown.cancelled() => return,
            signal = outbox.recv() => {
                let Some(first) = signal else { return };
                let mut burst = vec![first];
                while let Ok(more) = outbox.try_recv() {
                    if !burst.contains(&more) {
                        burst.push(more);
                    }
                }
                for signal in &burst {
                    if let Err(e) = store.notify(&encode(&process, signal)).await {
                        tracing::debug!(error = %e, "NOTIFY failed; other processes will poll");
                    }
                }
            }
            heard = listener.recv() => match heard {
                Ok(payload) => raise(&local, &process, &payload),
                Err(e) => {
                    // sqlx reconnects on the next call; what was sent
                    // meanwhile is lost, so wake everything once.
                    tracing::warn!(error = %e, "LISTEN connection lost; reconnecting");
                    local.notify_queued();
                    tokio::select! {
                        _ = shutdown.cancelled() => return,
                        _ = tokio::time::sleep(POLL) => {}
                    }
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notifications_round_trip_and_our_own_are_ignored() {
        let hub = Hub::new();
        let mut changed = hub.subscribe();
        let mut cancels = hub.subscribe_cancels();
        raise(&hub, "me", &encode("me", &Signal::Changed));
        assert!(!changed.has_changed().unwrap());
        raise(
            &hub,
            "me",
            &encode("other", &Signal::Cancel(Arc::from("job-1"))),
        );
        assert!(changed.has_changed().unwrap());
        assert_eq!(&*cancels.try_recv().unwrap(), "job-1");
        changed.mark_unchanged();
        raise(&hub, "me", &encode("other", &Signal::Queued));
        assert!(changed.has_changed().unwrap());
    }
}
