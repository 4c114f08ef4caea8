//! Running the service: open the store, start the workers, serve HTTP, and
//! stop all of it gracefully.
//!
//! [`Service::start`] is what `culdesac serve` and the integration tests
//! both call (tests bind port 0 and a fresh SQLite file). Shutdown order:
//! the token fires → streams end and readiness turns 503, the listener stops
//! accepting while in-flight requests finish, workers stop claiming and hand
//! their running jobs back to the queue at a safe point → the store closes.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Context;
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

use crate::api::{AppState, ReadCache, router};
use crate::config::ServiceConfig;
use crate::jobs::{Hub, Workers};
use crate::retention::Retention;
use crate::store::Store;

/// A running service.
pub struct Service {
    addr: SocketAddr,
    shutdown: CancellationToken,
    retention: Retention,
    task: JoinHandle<anyhow::Result<()>>,
}

impl Service {
    /// Opens (creating and migrating) the database, requeues jobs of a dead
    /// predecessor, starts the workers and begins serving.
    pub async fn start(config: ServiceConfig) -> anyhow::Result<Service> {
        let store = Store::open(&config.database)
            .await
            .with_context(|| format!("cannot open the database {}", config.database.display()))?;
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .with_context(|| format!("cannot listen on {}", config.listen))?;
        let addr = listener.local_addr()?;
        let shutdown = CancellationToken::new();
        let hub = Hub::new();
        let workers =
            Workers::start(store.clone(), hub.clone(), &config.limits, shutdown.clone()).await?;
        let reads = Arc::new(ReadCache::default());
        let evict = Arc::clone(&reads);
        let retention = Retention::new(
            store.clone(),
            Arc::new(move |ids: &[String]| ids.iter().for_each(|id| evict.evict(id))),
        );
        let retention_task = config
            .limits
            .retention
            .map(|keep| retention.clone().spawn(keep, shutdown.clone()));
        let state = AppState {
            store: store.clone(),
            hub,
            limits: Arc::new(config.limits.clone()),
            shutdown: shutdown.clone(),
            workers_ready: workers.ready_flag(),
            reads,
        };
        let app = router(state);
        let stop = shutdown.clone();
        let task = tokio::spawn(async move {
            let served = axum::serve(listener, app)
                .with_graceful_shutdown(stop.cancelled_owned())
                .await;
            workers.join().await;
            if let Some(task) = retention_task {
                let _ = task.await;
            }
            store.close().await;
            tracing::info!("stopped");
            served.context("serving failed")
        });
        tracing::info!(%addr, "serving");
        Ok(Service {
            addr,
            shutdown,
            retention,
            task,
        })
    }

    /// The bound address (the real port when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Its retention (deleting finished jobs, evicting them from the read
    /// cache): [`Retention::run_once`] runs a pass now, whether or not
    /// `Limits::retention` runs them periodically.
    pub fn retention(&self) -> &Retention {
        &self.retention
    }

    /// A token that stops the service when cancelled.
    pub fn shutdown_token(&self) -> CancellationToken {
        self.shutdown.clone()
    }

    /// Stops gracefully and waits until everything has stopped.
    pub async fn stop(self) -> anyhow::Result<()> {
        self.shutdown.cancel();
        self.wait().await
    }

    /// Waits until the service stops (after its token fired).
    pub async fn wait(self) -> anyhow::Result<()> {
        self.task.await.context("the server task panicked")?
    }
}
