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

use crate::api::{AppState, metrics_router, router};
use crate::config::ServiceConfig;
use crate::jobs::{Hub, Workers};
use crate::store::Store;

/// A running service.
pub struct Service {
    addr: SocketAddr,
    metrics_addr: Option<SocketAddr>,
    shutdown: CancellationToken,
    task: JoinHandle<anyhow::Result<()>>,
}

impl Service {
    /// Opens (creating and migrating) the database, requeues jobs of a dead
    /// predecessor, starts the workers and begins serving.
    pub async fn start(config: ServiceConfig) -> anyhow::Result<Service> {
        let store = Store::open(&config.database)
            .await
            .with_context(|| format!("cannot open the database {}", config.database.display()))?;
        let keyed = store.any_active_key().await?;
        if !keyed && !config.listen.ip().is_loopback() {
            if !config.limits.allow_anonymous {
                anyhow::bail!(
                    "refusing to listen on {} without an API key: anyone who can reach it could \
                     use and read everything. Create a key first (`culdesac keys create --database {} \
                     --name NAME --scope admin`), or pass --allow-anonymous to run open",
                    config.listen,
                    config.database.display()
                );
            }
            tracing::warn!(listen = %config.listen, "running open on a non-loopback address (--allow-anonymous): no API key exists, every client is an administrator");
        } else if !keyed {
            tracing::info!(
                "no API key exists: running open on loopback (create one with `culdesac keys create`)"
            );
        }
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .with_context(|| format!("cannot listen on {}", config.listen))?;
        let addr = listener.local_addr()?;
        let metrics_listener = match config.metrics_listen {
            Some(listen) => Some(
                tokio::net::TcpListener::bind(listen)
                    .await
                    .with_context(|| format!("cannot listen on {listen} (metrics)"))?,
            ),
            None => None,
        };
        let shutdown = CancellationToken::new();
        let hub = Hub::new();
        let workers =
            Workers::start(store.clone(), hub.clone(), &config.limits, shutdown.clone()).await?;
        let state = AppState {
            store: store.clone(),
            hub,
            limits: Arc::new(config.limits.clone()),
            shutdown: shutdown.clone(),
            workers_ready: workers.ready_flag(),
            rate: Arc::new(crate::api::RateBuckets::new(&config.limits)),
        };
        crate::metrics::init();
        let metrics_addr = metrics_listener
            .map(|listener| serve_metrics(listener, &state))
            .transpose()?;
        let app = router(state);
        let stop = shutdown.clone();
        let task = tokio::spawn(async move {
            let app = app.into_make_service_with_connect_info::<SocketAddr>();
            let served = axum::serve(listener, app)
                .with_graceful_shutdown(stop.cancelled_owned())
                .await;
            workers.join().await;
            store.close().await;
            tracing::info!("stopped");
            served.context("serving failed")
        });
        tracing::info!(%addr, "serving");
        Ok(Service {
            addr,
            metrics_addr,
            shutdown,
            task,
        })
    }

    /// The bound address (the real port when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The bound address of the metrics-only listener
    /// ([`ServiceConfig::metrics_listen`]), if there is one.
    pub fn metrics_addr(&self) -> Option<SocketAddr> {
        self.metrics_addr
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

/// Serves `/metrics` alone on `listener` (`--metrics-listen`) until the
/// service's token fires; returns the bound address.
fn serve_metrics(
    listener: tokio::net::TcpListener,
    state: &AppState,
) -> anyhow::Result<SocketAddr> {
    let addr = listener.local_addr()?;
    let app = metrics_router(state.clone());
    let stop = state.shutdown.clone();
    tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, app)
            .with_graceful_shutdown(stop.cancelled_owned())
            .await
        {
            tracing::error!(error = %e, "serving metrics failed");
        }
    });
    tracing::info!(%addr, "serving metrics");
    Ok(addr)
}
