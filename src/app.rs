//! Running the service: open the store, start the workers, serve HTTP, and
//! stop all of it gracefully.
//!
//! [`Service::start`] is what `culdesac serve` and the integration tests
//! both call (tests bind port 0 and a fresh SQLite file). Shutdown order:
//! the token fires → streams end and readiness turns 503, the listener stops
//! accepting while in-flight requests finish, workers stop claiming and hand
//! their running jobs back to the queue at a safe point → the store closes.
//!
//! # Connections
//!
//! [`serve`] is the accept loop (hyper-util's auto builder: HTTP/1.1, and
//! HTTP/2 over cleartext with prior knowledge, `h2c`), with TCP_NODELAY, and
//! bounds on what a connection may hold ([`HttpConfig`]):
//!
//! - **Header read timeout** (`--header-read-timeout-ms`, 10 s): a request
//!   head must be complete this long after the connection was accepted, or
//!   after the first byte that follows an idle keep-alive period. Otherwise
//!   the connection is closed without an answer — a silent connection or one
//!   dribbling its headers holds its slot at most this long.
//! - **Idle timeout** (`--idle-timeout-ms`, 60 s): a keep-alive connection
//!   with no request in flight (the last response body fully sent) and no
//!   byte of a new request is closed this long after its last response.
//!   A request in flight — an SSE stream too — is never cut by either timer.
//!
//!   hyper 1.13's own `header_read_timeout` cannot express the two: it
//!   starts its timer whenever it starts reading a head, that is also while
//!   an idle keep-alive connection waits for its next request, so idle
//!   connections would be closed after the header timeout. It is turned
//!   off, and one watchdog per connection implements both timers from what
//!   the connection reads (its I/O is wrapped) and from the requests in
//!   flight (counted from the service call to the end of the response
//!   body). Over HTTP/2 only the first request has a header timer; after it
//!   frames between requests (pings, window updates) are not heads, so only
//!   the idle timer applies.
//! - **Connection cap** (`--max-connections`, 1024): at the cap the loop
//!   stops accepting until a connection ends; the kernel's listen backlog
//!   holds the newcomers, which are served as soon as a slot frees (and get
//!   refused by the kernel only once the backlog is full too). Chosen over
//!   accept-and-close because a waiting client is served without a retry,
//!   an accept-then-close costs a syscall pair per attempt and looks to the
//!   client like a server crash, and the memory a held connection costs is
//!   what the cap bounds.
//! - **Per-address cap** (`--max-connections-per-address`, 256): a
//!   connection from an IP address that already holds that many is closed as
//!   soon as it is accepted (no answer: answering would mean reading a
//!   request from the client that is over its share). So one address with
//!   many slow connections cannot take every slot of the global cap.
//!
//! Every request carries axum's
//! [`ConnectInfo<SocketAddr>`](axum::extract::ConnectInfo) (the client's
//! address), as `Router::into_make_service_with_connect_info` would set it.
//!
//! # CORS
//!
//! Off by default: no CORS header on any answer, so browsers refuse
//! cross-origin calls. With `--cors-origin` (repeatable), exactly those
//! origins may call, with the methods and headers the API uses
//! ([`cors_layer`]).

use std::collections::HashMap;
use std::convert::Infallible;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context as TaskContext, Poll};
use std::time::Duration;

use anyhow::Context;
use axum::Router;
use axum::body::{Body, Bytes, HttpBody};
use axum::extract::ConnectInfo;
use axum::http::{HeaderName, HeaderValue, Method, Request, Version, header};
use hyper::body::{Frame, Incoming, SizeHint};
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, Semaphore};
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tower::ServiceExt;
use tower_http::cors::{AllowOrigin, CorsLayer};

use crate::api::{AppState, ReadCache, metrics_router, router};
use crate::config::{HttpConfig, Limits, ServiceConfig, parse_cors_origin};
use crate::jobs::{Hub, Workers};
use crate::retention::Retention;
use crate::store::{KeyState, Store};

/// A running service.
pub struct Service {
    addr: SocketAddr,
    metrics_addr: Option<SocketAddr>,
    shutdown: CancellationToken,
    retention: Retention,
    task: JoinHandle<anyhow::Result<()>>,
}

impl Service {
    /// Opens (creating and migrating) the database, starts the workers (whose
    /// reaper requeues a dead predecessor's jobs once their leases run out)
    /// and begins serving.
    pub async fn start(config: ServiceConfig) -> anyhow::Result<Service> {
        config
            .http
            .validate()
            .map_err(anyhow::Error::msg)
            .context("bad HTTP configuration")?;
        let cors = cors_layer(&config.http.cors_origins).map_err(anyhow::Error::msg)?;
        let store = Store::connect(&config.database)
            .await
            .with_context(|| format!("cannot open the database {}", config.database))?;
        let keys = store.key_state().await?;
        let key_watch = Arc::new(crate::api::KeyWatch::new(config.limits.allow_anonymous));
        // Only a database where no key was ever made runs open; one whose
        // keys are all revoked fails closed (`api::auth`), on any address.
        let keyed = keys != KeyState::Never;
        key_watch.saw(keys);
        if !keyed && !config.listen.ip().is_loopback() && !config.limits.allow_anonymous {
            anyhow::bail!(
                "refusing to listen on {} without an API key: anyone who can reach it could \
                 use and read everything. Create a key first (`culdesac keys create --database {} \
                 --name NAME --scope admin`), or pass --allow-anonymous to run open",
                config.listen,
                config.database
            );
        }
        let listener = TcpListener::bind(config.listen)
            .await
            .with_context(|| format!("cannot listen on {}", config.listen))?;
        // Said once the address is ours: a server that cannot listen runs nothing.
        if !keyed && !config.listen.ip().is_loopback() {
            tracing::warn!(listen = %config.listen, "running open on a non-loopback address (--allow-anonymous): no API key exists, every client is an administrator");
        } else if !keyed {
            tracing::info!(
                "no API key exists: running open on loopback (create one with `culdesac keys create`)"
            );
        }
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
        let (hub, relay) = Hub::relayed(&store, shutdown.clone()).await?;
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
        let sessions = Arc::new(crate::sessions::Registry::new(
            config.limits.sessions.clone(),
        ));
        let sweeper = tokio::spawn(crate::sessions::sweeper(
            Arc::clone(&sessions),
            store.clone(),
            shutdown.clone(),
        ));
        let state = AppState {
            sessions,
            store: store.clone(),
            hub,
            limits: Arc::new(config.limits.clone()),
            shutdown: shutdown.clone(),
            workers_ready: workers.ready_flag(),
            rate: Arc::new(crate::api::RateBuckets::new(&config.limits)),
            key_watch,
            reads,
        };
        crate::metrics::init();
        let metrics_addr = metrics_listener
            .map(|listener| serve_metrics(listener, &state))
            .transpose()?;
        let app = match cors {
            Some(cors) => router(state).layer(cors),
            None => router(state),
        };
        let stop = shutdown.clone();
        let http = config.http.clone();
        let task = tokio::spawn(async move {
            serve(listener, app, &http, stop).await;
            // Open sessions are stored (as cancelled) before the store closes.
            let _ = sweeper.await;
            workers.join().await;
            if let Some(task) = retention_task {
                let _ = task.await;
            }
            if let Some(task) = relay {
                let _ = task.await;
            }
            store.close().await;
            tracing::info!("stopped");
            Ok(())
        });
        tracing::info!(%addr, "serving");
        Ok(Service {
            addr,
            metrics_addr,
            shutdown,
            retention,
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

/// The CORS layer for these origins (checked with [`parse_cors_origin`]), or
/// `None` for none: methods GET, POST, DELETE, OPTIONS; request headers
/// Authorization, Content-Type, If-None-Match, Last-Event-ID,
/// Idempotency-Key, x-request-id; exposed Location, ETag, Retry-After,
/// RateLimit, RateLimit-Policy, x-request-id, Link; preflights cached 600 s.
pub fn cors_layer(origins: &[String]) -> Result<Option<CorsLayer>, String> {
    if origins.is_empty() {
        return Ok(None);
    }
    let origins = origins
        .iter()
        .map(|o| {
            let canonical = parse_cors_origin(o)?;
            HeaderValue::from_str(&canonical).map_err(|e| format!("{o:?}: {e}"))
        })
        .collect::<Result<Vec<_>, String>>()?;
    let name = HeaderName::from_static;
    Ok(Some(
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(origins))
            .allow_methods([Method::GET, Method::POST, Method::DELETE, Method::OPTIONS])
            .allow_headers([
                header::AUTHORIZATION,
                header::CONTENT_TYPE,
                header::IF_NONE_MATCH,
                name("last-event-id"),
                name("idempotency-key"),
                name("x-request-id"),
            ])
            .expose_headers([
                header::LOCATION,
                header::ETAG,
                header::RETRY_AFTER,
                name("ratelimit"),
                name("ratelimit-policy"),
                name("x-request-id"),
                header::LINK,
            ])
            .max_age(Duration::from_secs(600)),
    ))
}

/// Serves `app` on `listener` within the bounds of `http` (see the module
/// docs) until `shutdown` fires, then stops accepting, lets every
/// connection finish its requests in flight (idle ones close at once), and
/// returns once all connections have ended.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    http: &HttpConfig,
    shutdown: CancellationToken,
) {
    let slots = Arc::new(Semaphore::new(http.max_connections));
    let per_address = PerAddress::new(http.max_connections_per_address);
    let timers = Timers {
        header_read: http.header_read_timeout,
        idle: http.idle_timeout,
    };
    let mut builder = hyper_util::server::conn::auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        // Our watchdog does it (see the module docs).
        .header_read_timeout(None);
    builder.http2().timer(TokioTimer::new());
    loop {
        let slot = tokio::select! {
            slot = slots.clone().acquire_owned() => slot.expect("the semaphore is never closed"),
            () = shutdown.cancelled() => break,
        };
        let (stream, remote) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(error) => {
                    if !is_connection_error(&error) {
                        // Out of file descriptors and the like: wait, as
                        // axum::serve does, instead of spinning.
                        tracing::error!(%error, "accepting a connection failed");
                        tokio::select! {
                            () = tokio::time::sleep(Duration::from_secs(1)) => {}
                            () = shutdown.cancelled() => break,
                        }
                    }
                    continue;
                }
            },
            () = shutdown.cancelled() => break,
        };
        let Some(share) = per_address.claim(remote.ip()) else {
            tracing::debug!(%remote, "closing a connection over the per-address cap");
            drop(stream);
            continue;
        };
        if let Err(error) = stream.set_nodelay(true) {
            tracing::debug!(%remote, %error, "cannot set TCP_NODELAY");
        }
        let builder = builder.clone();
        let app = app.clone();
        let shutdown = shutdown.clone();
        tokio::spawn(async move {
            serve_connection(builder, stream, remote, app, timers, shutdown).await;
            drop(share);
            drop(slot);
        });
    }
    drop(listener);
    // Every connection holds a slot until it ends.
    let all = u32::try_from(http.max_connections).expect("validated: at most u32::MAX");
    let _all = slots.acquire_many(all).await;
}

fn is_connection_error(error: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        error.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    )
}

async fn serve_connection(
    builder: hyper_util::server::conn::auto::Builder<TokioExecutor>,
    stream: TcpStream,
    remote: SocketAddr,
    app: Router,
    timers: Timers,
    shutdown: CancellationToken,
) {
    let activity = Arc::new(Activity::new());
    let io = TokioIo::new(Watched {
        inner: stream,
        activity: activity.clone(),
    });
    let requests = activity.clone();
    let service = hyper::service::service_fn(move |request: Request<Incoming>| {
        let in_flight = requests.request_started(request.version());
        let mut request = request.map(Body::new);
        request.extensions_mut().insert(ConnectInfo(remote));
        let app = app.clone();
        async move {
            let response = match app.oneshot(request).await {
                Ok(response) => response,
                Err(never) => match never {},
            };
            Ok::<_, Infallible>(response.map(|body| Tracked {
                body,
                _in_flight: in_flight,
            }))
        }
    });
    // With upgrades: a session's WebSocket (`api/sessions.rs`).
    let connection = builder.serve_connection_with_upgrades(io, service);
    tokio::pin!(connection);
    let mut draining = false;
    loop {
        tokio::select! {
            served = connection.as_mut() => {
                if let Err(error) = served {
                    tracing::debug!(%remote, error = %error, "connection ended with an error");
                }
                break;
            }
            () = shutdown.cancelled(), if !draining => {
                draining = true;
                connection.as_mut().graceful_shutdown();
            }
            why = activity.expired(timers) => {
                tracing::debug!(%remote, "closing a connection: {why}");
                break;
            }
        }
    }
}

/// How many connections each IP address holds.
#[derive(Clone)]
struct PerAddress {
    max: usize,
    held: Arc<Mutex<HashMap<IpAddr, usize>>>,
}

/// One connection's share of its address's count, given back on drop.
struct Share {
    ip: IpAddr,
    held: Arc<Mutex<HashMap<IpAddr, usize>>>,
}

impl PerAddress {
    fn new(max: usize) -> Self {
        PerAddress {
            max,
            held: Arc::default(),
        }
    }

    fn claim(&self, ip: IpAddr) -> Option<Share> {
        let mut held = lock(&self.held);
        let count = held.entry(ip).or_insert(0);
        if *count >= self.max {
            return None;
        }
        *count += 1;
        Some(Share {
            ip,
            held: self.held.clone(),
        })
    }
}

impl Drop for Share {
    fn drop(&mut self) {
        let mut held = lock(&self.held);
        if let Some(count) = held.get_mut(&self.ip) {
            *count -= 1;
            if *count == 0 {
                held.remove(&self.ip);
            }
        }
    }
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

#[derive(Clone, Copy)]
struct Timers {
    header_read: Duration,
    idle: Duration,
}

/// What one connection is doing, for its watchdog.
struct Activity {
    state: Mutex<ActivityState>,
    changed: Notify,
}

struct ActivityState {
    /// Requests whose response body has not been fully sent.
    in_flight: usize,
    /// When the last request in flight ended (or the connection was accepted).
    idle_since: Instant,
    /// When the head being read began: the accept, or the first byte read
    /// while idle. `None` while idle without a byte, or with requests in flight.
    head_since: Option<Instant>,
    /// An HTTP/2 connection: after its first request, reads while idle are
    /// frames, not heads.
    h2: bool,
}

impl Activity {
    fn new() -> Self {
        let now = Instant::now();
        Activity {
            state: Mutex::new(ActivityState {
                in_flight: 0,
                idle_since: now,
                head_since: Some(now),
                h2: false,
            }),
            changed: Notify::new(),
        }
    }

    /// Bytes arrived.
    fn read(&self) {
        let mut state = lock(&self.state);
        if state.in_flight == 0 && state.head_since.is_none() && !state.h2 {
            state.head_since = Some(Instant::now());
            drop(state);
            self.changed.notify_one();
        }
    }

    /// A request head was read; the request is in flight until the returned
    /// guard drops (with its response body).
    fn request_started(self: &Arc<Self>, version: Version) -> InFlight {
        let mut state = lock(&self.state);
        state.in_flight += 1;
        state.head_since = None;
        state.h2 |= version == Version::HTTP_2;
        drop(state);
        self.changed.notify_one();
        InFlight(self.clone())
    }

    fn request_ended(&self) {
        let mut state = lock(&self.state);
        state.in_flight -= 1;
        if state.in_flight == 0 {
            state.idle_since = Instant::now();
            state.head_since = None;
        }
        drop(state);
        self.changed.notify_one();
    }

    /// When the connection is to be closed, and why, as of now.
    fn deadline(&self, timers: Timers) -> Option<(Instant, &'static str)> {
        let state = lock(&self.state);
        if state.in_flight > 0 {
            return None;
        }
        Some(match state.head_since {
            Some(since) => (
                since + timers.header_read,
                "no complete request head within the header read timeout",
            ),
            None => (state.idle_since + timers.idle, "idle for the idle timeout"),
        })
    }

    /// Completes when the connection has been idle, or reading a head, for
    /// too long.
    async fn expired(&self, timers: Timers) -> &'static str {
        loop {
            match self.deadline(timers) {
                None => self.changed.notified().await,
                Some((at, why)) => {
                    if Instant::now() >= at {
                        return why;
                    }
                    tokio::select! {
                        () = tokio::time::sleep_until(at) => {}
                        () = self.changed.notified() => {}
                    }
                }
            }
        }
    }
}

/// A request in flight.
struct InFlight(Arc<Activity>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.request_ended();
    }
}

/// A response body that keeps its request in flight until hyper drops it
/// (sent to the end, or the connection gone).
struct Tracked {
    body: Body,
    _in_flight: InFlight,
}

impl HttpBody for Tracked {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}

/// The connection's socket, telling its [`Activity`] when bytes arrive.
struct Watched {
    inner: TcpStream,
    activity: Arc<Activity>,
}

impl AsyncRead for Watched {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let polled = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(polled, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.activity.read();
        }
        polled
    }
}

impl AsyncWrite for Watched {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(
        mut self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// A process that runs workers and no API (`culdesac worker`): it claims jobs
/// from the shared database like a `serve` process's workers do, and serves
/// only `GET /healthz` on its optional health address, for an orchestrator.
///
/// `/healthz` answers 200 while the worker loops run and the database
/// answers, 503 otherwise (also once shutting down), so a probe restarts a
/// worker that lost its database; `/metrics` on the same listener is this
/// process's Prometheus text (what its workers simulated and evaluated). SIGTERM (the token) stops claiming, hands
/// running jobs back to the queue at a safe point (resumable), and closes
/// the store, exactly as `serve` does.
pub struct WorkerProcess {
    health_addr: Option<SocketAddr>,
    shutdown: CancellationToken,
    task: JoinHandle<anyhow::Result<()>>,
}

impl WorkerProcess {
    /// Opens the database, requeues expired leases, starts the workers
    /// `limits` asks for, and the health listener if `health_listen` is set.
    pub async fn start(
        database: &crate::store::Database,
        limits: &Limits,
        health_listen: Option<SocketAddr>,
    ) -> anyhow::Result<WorkerProcess> {
        let store = Store::connect(database)
            .await
            .with_context(|| format!("cannot open the database {database}"))?;
        let health = match health_listen {
            Some(addr) => Some(
                TcpListener::bind(addr)
                    .await
                    .with_context(|| format!("cannot listen on {addr} (health)"))?,
            ),
            None => None,
        };
        let health_addr = health.as_ref().map(TcpListener::local_addr).transpose()?;
        let shutdown = CancellationToken::new();
        let (hub, relay) = Hub::relayed(&store, shutdown.clone()).await?;
        crate::metrics::init();
        let workers = Workers::start(store.clone(), hub, limits, shutdown.clone()).await?;
        let ready = workers.ready_flag();
        let health_task = health.map(|listener| {
            let app = axum::Router::new()
                .route("/healthz", axum::routing::get(worker_health))
                .route("/metrics", axum::routing::get(worker_metrics))
                .with_state((store.clone(), ready));
            let stop = shutdown.clone();
            tokio::spawn(async move {
                let served = axum::serve(listener, app)
                    .with_graceful_shutdown(stop.cancelled_owned())
                    .await;
                if let Err(e) = served {
                    tracing::error!(error = %e, "health listener failed");
                }
            })
        });
        let stop = shutdown.clone();
        let task = tokio::spawn(async move {
            // `join` marks the workers not ready: only once stopping.
            stop.cancelled().await;
            workers.join().await;
            for task in [relay, health_task].into_iter().flatten() {
                let _ = task.await;
            }
            store.close().await;
            tracing::info!("stopped");
            Ok(())
        });
        tracing::info!(database = %database, "worker running");
        Ok(WorkerProcess {
            health_addr,
            shutdown,
            task,
        })
    }

    /// The bound health address (the real port when 0 was asked for).
    pub fn health_addr(&self) -> Option<SocketAddr> {
        self.health_addr
    }

    /// A token that stops the workers when cancelled.
    pub fn shutdown_token(&self) -> CancellationToken {
        self.shutdown.clone()
    }

    /// Waits until the workers stopped (after the token fired).
    pub async fn wait(self) -> anyhow::Result<()> {
        self.task.await.context("the worker task panicked")?
    }
}

/// `GET /metrics` of a worker process: this process's counters (steps,
/// evaluations, work chunks) as the API's `/metrics` renders them.
async fn worker_metrics(
    axum::extract::State((store, _)): axum::extract::State<(
        Store,
        Arc<std::sync::atomic::AtomicBool>,
    )>,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let counts = match store.job_counts().await {
        Ok(counts) => counts,
        Err(e) => {
            tracing::warn!(error = %e, "metrics: counting jobs failed");
            return axum::http::StatusCode::SERVICE_UNAVAILABLE.into_response();
        }
    };
    let counts = counts
        .into_iter()
        .map(|(kind, status, n)| (kind.as_str(), status.as_str(), n))
        .collect();
    (
        [(
            axum::http::header::CONTENT_TYPE,
            axum::http::HeaderValue::from_static(crate::metrics::CONTENT_TYPE),
        )],
        crate::metrics::render(&counts),
    )
        .into_response()
}

/// `GET /healthz` of a worker process.
async fn worker_health(
    axum::extract::State((store, ready)): axum::extract::State<(
        Store,
        Arc<std::sync::atomic::AtomicBool>,
    )>,
) -> (axum::http::StatusCode, axum::Json<serde_json::Value>) {
    let workers = ready.load(std::sync::atomic::Ordering::Acquire);
    let database = store.ping().await.is_ok();
    let status = if workers && database {
        axum::http::StatusCode::OK
    } else {
        axum::http::StatusCode::SERVICE_UNAVAILABLE
    };
    let body = serde_json::json!({
        "status": if status.is_success() { "ok" } else { "unavailable" },
        "workers": workers,
        "database": database,
    });
    (status, axum::Json(body))
}
