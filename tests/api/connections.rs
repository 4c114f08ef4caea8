//! Bounded connections over real sockets: the header read timeout, the idle
//! keep-alive timeout, the per-address and global connection caps, the
//! client's address on every request, and CORS.
//!
//! Timeouts are short in these configs (300 ms); every wait for the server
//! to act is bounded generously (10 s) so that nothing depends on the speed
//! of the machine.

use std::net::SocketAddr;
use std::time::Duration;

use axum::Router;
use axum::extract::ConnectInfo;
use axum::routing::get;
use culdesac::config::{HttpConfig, parse_cors_origin};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio_util::sync::CancellationToken;

use crate::helpers::*;

const GENEROUS: Duration = Duration::from_secs(10);
const SHORT: Duration = Duration::from_millis(300);

fn http(header_read: Duration, idle: Duration) -> HttpConfig {
    HttpConfig {
        header_read_timeout: header_read,
        idle_timeout: idle,
        ..HttpConfig::default()
    }
}

async fn spawn(http: HttpConfig) -> TestApp {
    spawn_app_with_http(test_limits(), http).await
}

fn addr_of(app: &TestApp) -> SocketAddr {
    app.base.strip_prefix("http://").unwrap().parse().unwrap()
}

/// A connection from `local` (an address of 127/8) to `server`.
async fn connect_from(local: &str, server: SocketAddr) -> TcpStream {
    let socket = TcpSocket::new_v4().unwrap();
    socket.bind(format!("{local}:0").parse().unwrap()).unwrap();
    socket.connect(server).await.expect("connect")
}

const GET_HEALTHZ: &[u8] = b"GET /healthz HTTP/1.1\r\nhost: test\r\n\r\n";

/// Reads one response (with a `content-length`) off a keep-alive connection:
/// its head and body.
async fn read_response(stream: &mut TcpStream) -> (String, String) {
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        if let Some(at) = buffer.windows(4).position(|w| w == b"\r\n\r\n") {
            break at + 4;
        }
        let n = tokio::time::timeout(GENEROUS, stream.read(&mut chunk))
            .await
            .expect("a response within 10 s")
            .expect("read");
        assert!(n > 0, "the connection closed before a response head");
        buffer.extend_from_slice(&chunk[..n]);
    };
    let head = String::from_utf8(buffer[..head_end].to_vec()).unwrap();
    let length: usize = head
        .lines()
        .find_map(|l| {
            let (name, value) = l.split_once(':')?;
            name.eq_ignore_ascii_case("content-length")
                .then(|| value.trim().parse().unwrap())
        })
        .expect("a content-length");
    while buffer.len() < head_end + length {
        let n = tokio::time::timeout(GENEROUS, stream.read(&mut chunk))
            .await
            .expect("a body within 10 s")
            .expect("read");
        assert!(n > 0, "the connection closed within a body");
        buffer.extend_from_slice(&chunk[..n]);
    }
    let body = String::from_utf8(buffer[head_end..head_end + length].to_vec()).unwrap();
    (head, body)
}

/// Asserts the server closes `stream` (within 10 s) without sending a byte.
async fn assert_closed_silently(stream: &mut TcpStream) {
    let mut chunk = [0u8; 1024];
    let read = tokio::time::timeout(GENEROUS, stream.read(&mut chunk))
        .await
        .expect("the server closes the connection within 10 s");
    match read {
        Ok(n) => assert_eq!(n, 0, "{:?}", String::from_utf8_lossy(&chunk[..n])),
        Err(e) => assert_eq!(e.kind(), std::io::ErrorKind::ConnectionReset, "{e}"),
    }
}

async fn healthz_on(stream: &mut TcpStream) {
    stream.write_all(GET_HEALTHZ).await.unwrap();
    let (head, _) = read_response(stream).await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
}

#[tokio::test]
async fn a_half_sent_request_head_is_closed_after_the_header_read_timeout() {
    let app = spawn(http(SHORT, Duration::from_secs(3600))).await;
    let mut stream = TcpStream::connect(addr_of(&app)).await.unwrap();
    stream
        .write_all(b"GET /healthz HTTP/1.1\r\nhost: test\r\n")
        .await
        .unwrap();
    assert_closed_silently(&mut stream).await;
    app.stop().await;
}

#[tokio::test]
async fn a_silent_connection_is_closed_after_the_header_read_timeout() {
    let app = spawn(http(SHORT, Duration::from_secs(3600))).await;
    let mut stream = TcpStream::connect(addr_of(&app)).await.unwrap();
    assert_closed_silently(&mut stream).await;
    app.stop().await;
}

#[tokio::test]
async fn an_idle_keep_alive_connection_is_closed_after_the_idle_timeout() {
    let app = spawn(http(Duration::from_secs(3600), SHORT)).await;
    let mut stream = TcpStream::connect(addr_of(&app)).await.unwrap();
    healthz_on(&mut stream).await;
    assert_closed_silently(&mut stream).await;
    app.stop().await;
}

#[tokio::test]
async fn the_header_read_timeout_does_not_cut_an_idle_keep_alive_wait() {
    // hyper's own header timer also runs while a keep-alive connection waits
    // for its next request; ours starts with the next request's first byte.
    let app = spawn(http(SHORT, Duration::from_secs(3600))).await;
    let mut stream = TcpStream::connect(addr_of(&app)).await.unwrap();
    healthz_on(&mut stream).await;
    tokio::time::sleep(SHORT * 5).await;
    healthz_on(&mut stream).await;
    app.stop().await;
}

#[tokio::test]
async fn a_stream_in_flight_is_not_cut_by_the_timeouts() {
    // No tuning worker: the job stays queued and its stream open.
    let limits = culdesac::config::Limits {
        tuning_workers: 0,
        ..test_limits()
    };
    let app = spawn_app_with_http(limits, http(SHORT, SHORT)).await;
    let submitted = app.post_json("/v1/tuning-jobs", &small_tuning(1)).await;
    assert_eq!(submitted.status(), 202);
    let job: serde_json::Value = submitted.json().await.unwrap();
    let path = format!("/v1/tuning-jobs/{}", job["id"].as_str().unwrap());
    let response = app
        .client
        .get(app.url(&format!("{path}/events")))
        .send()
        .await
        .unwrap();
    let events = SseReader::new(response);
    // Both timers expire several times over while the stream waits.
    tokio::time::sleep(SHORT * 5).await;
    let cancelled = app
        .client
        .post(app.url(&format!("{path}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(cancelled.status(), 202);
    let events = events.collect().await;
    assert_eq!(
        events.last().map(|e| e.event.as_str()),
        Some("cancelled"),
        "{events:?}"
    );
    app.stop().await;
}

#[tokio::test]
async fn one_address_over_its_cap_is_closed_while_another_address_is_served() {
    let app = spawn(HttpConfig {
        max_connections_per_address: 2,
        ..HttpConfig::default()
    })
    .await;
    let server = addr_of(&app);
    let mut first = connect_from("127.0.0.1", server).await;
    let mut second = connect_from("127.0.0.1", server).await;
    healthz_on(&mut first).await;
    healthz_on(&mut second).await;

    let mut third = connect_from("127.0.0.1", server).await;
    let _ = third.write_all(GET_HEALTHZ).await;
    assert_closed_silently(&mut third).await;

    let mut other = connect_from("127.0.0.2", server).await;
    healthz_on(&mut other).await;

    // Once one of the two ends, 127.0.0.1 gets a connection again (as soon
    // as the server has seen the close).
    drop(first);
    let mut served = false;
    for _ in 0..100 {
        let mut again = connect_from("127.0.0.1", server).await;
        if again.write_all(GET_HEALTHZ).await.is_err() {
            continue;
        }
        let mut chunk = [0u8; 12];
        if again.read_exact(&mut chunk).await.is_ok() && chunk.starts_with(b"HTTP/1.1 200") {
            served = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(served, "127.0.0.1 was never served again");
    drop(second);
    app.stop().await;
}

#[tokio::test]
async fn at_the_global_cap_a_new_connection_waits_until_one_ends() {
    let app = spawn(HttpConfig {
        max_connections: 2,
        ..HttpConfig::default()
    })
    .await;
    let server = addr_of(&app);
    let mut first = connect_from("127.0.0.1", server).await;
    let mut second = connect_from("127.0.0.2", server).await;
    healthz_on(&mut first).await;
    healthz_on(&mut second).await;

    // The kernel completes the handshake (the listen backlog), the server
    // does not accept it yet.
    let mut third = connect_from("127.0.0.3", server).await;
    third.write_all(GET_HEALTHZ).await.unwrap();
    let mut chunk = [0u8; 64];
    let early = tokio::time::timeout(Duration::from_millis(500), third.read(&mut chunk)).await;
    assert!(early.is_err(), "served over the cap: {early:?}");

    drop(first);
    let (head, _) = read_response(&mut third).await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    drop(second);
    app.stop().await;
}

#[tokio::test]
async fn every_request_carries_the_client_address() {
    async fn whoami(ConnectInfo(client): ConnectInfo<SocketAddr>) -> String {
        client.to_string()
    }
    let app = Router::new().route("/whoami", get(whoami));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let server = listener.local_addr().unwrap();
    let stop = CancellationToken::new();
    let serving = tokio::spawn({
        let stop = stop.clone();
        async move { culdesac::app::serve(listener, app, &HttpConfig::default(), stop).await }
    });
    let mut stream = connect_from("127.0.0.2", server).await;
    let client = stream.local_addr().unwrap();
    stream
        .write_all(b"GET /whoami HTTP/1.1\r\nhost: test\r\n\r\n")
        .await
        .unwrap();
    let (head, body) = read_response(&mut stream).await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert_eq!(body, client.to_string());
    // A clean stop: the idle connection closes at once.
    stop.cancel();
    tokio::time::timeout(GENEROUS, serving)
        .await
        .expect("stops within 10 s")
        .unwrap();
}

#[tokio::test]
async fn h2c_with_prior_knowledge_is_served() {
    let app = spawn(HttpConfig::default()).await;
    let client = reqwest::Client::builder()
        .http2_prior_knowledge()
        .build()
        .unwrap();
    let response = client.get(app.url("/healthz")).send().await.unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(response.version(), reqwest::Version::HTTP_2);
    app.stop().await;
}

async fn preflight(app: &TestApp, origin: &str) -> reqwest::Response {
    app.client
        .request(reqwest::Method::OPTIONS, app.url("/v1/episodes"))
        .header("origin", origin)
        .header("access-control-request-method", "POST")
        .header(
            "access-control-request-headers",
            "content-type, idempotency-key",
        )
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn cors_is_off_by_default() {
    let app = spawn(HttpConfig::default()).await;
    let response = preflight(&app, "https://app.example.com").await;
    assert!(
        !response
            .headers()
            .contains_key("access-control-allow-origin")
    );
    let response = app
        .client
        .get(app.url("/healthz"))
        .header("origin", "https://app.example.com")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert!(
        response
            .headers()
            .keys()
            .all(|name| !name.as_str().starts_with("access-control-"))
    );
    app.stop().await;
}

#[tokio::test]
async fn cors_allows_exactly_the_configured_origins() {
    let app = spawn(HttpConfig {
        cors_origins: vec!["https://app.example.com".into()],
        ..HttpConfig::default()
    })
    .await;
    let allowed = preflight(&app, "https://app.example.com").await;
    assert!(allowed.status().is_success(), "{}", allowed.status());
    let headers = allowed.headers();
    assert_eq!(
        headers["access-control-allow-origin"],
        "https://app.example.com"
    );
    let methods = headers["access-control-allow-methods"].to_str().unwrap();
    for method in ["GET", "POST", "DELETE", "OPTIONS"] {
        assert!(methods.contains(method), "{methods}");
    }
    let request_headers = headers["access-control-allow-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    for name in [
        "authorization",
        "content-type",
        "if-none-match",
        "last-event-id",
        "idempotency-key",
        "x-request-id",
    ] {
        assert!(request_headers.contains(name), "{request_headers}");
    }
    assert_eq!(headers["access-control-max-age"], "600");

    let simple = app
        .client
        .get(app.url("/healthz"))
        .header("origin", "https://app.example.com")
        .send()
        .await
        .unwrap();
    assert_eq!(
        simple.headers()["access-control-allow-origin"],
        "https://app.example.com"
    );
    let exposed = simple.headers()["access-control-expose-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    for name in [
        "location",
        "etag",
        "retry-after",
        "ratelimit",
        "ratelimit-policy",
        "x-request-id",
        "link",
    ] {
        assert!(exposed.contains(name), "{exposed}");
    }

    let other = preflight(&app, "https://evil.example.com").await;
    assert!(!other.headers().contains_key("access-control-allow-origin"));
    let other = app
        .client
        .get(app.url("/healthz"))
        .header("origin", "http://app.example.com")
        .send()
        .await
        .unwrap();
    assert!(!other.headers().contains_key("access-control-allow-origin"));
    app.stop().await;
}

#[test]
fn cors_origins_are_checked() {
    assert_eq!(
        parse_cors_origin("https://App.Example.com:8443").unwrap(),
        "https://app.example.com:8443"
    );
    assert_eq!(
        parse_cors_origin("http://localhost:3000").unwrap(),
        "http://localhost:3000"
    );
    for bad in [
        "app.example.com",
        "ftp://app.example.com",
        "https://app.example.com/",
        "https://app.example.com/path",
        "https://user@app.example.com",
        "https://",
        "https://app.example.com:",
        "https://app example.com",
        "*",
    ] {
        let error = parse_cors_origin(bad).expect_err(bad);
        assert!(error.contains("scheme://host[:port]"), "{error}");
    }
}

#[tokio::test]
async fn a_bad_cors_origin_stops_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let started = culdesac::app::Service::start(culdesac::config::ServiceConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        database: dir.path().join("culdesac.db").into(),
        limits: test_limits(),
        metrics_listen: None,
        http: HttpConfig {
            cors_origins: vec!["https://app.example.com/".into()],
            ..HttpConfig::default()
        },
    })
    .await;
    let error = format!("{:#}", started.err().expect("refused"));
    assert!(error.contains("https://app.example.com/"), "{error}");
}
