//! The strict edges of the contract: duplicate keys, slow bodies, and
//! problems that name the request they answer.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::helpers::*;

#[tokio::test]
async fn a_repeated_key_is_a_400_naming_its_pointer() {
    let app = spawn_app().await;
    let r = app
        .post_raw(
            "/v1/episodes",
            "application/json",
            br#"{"scenario_id":"u","scenario_id":"snail"}"#.to_vec(),
        )
        .await;
    let body = assert_problem_of(r, 400, "/v1/episodes").await;
    assert_eq!(body["type"], "urn:culdesac:problem:duplicate-key");
    assert_eq!(body["errors"].as_array().unwrap().len(), 1, "{body}");
    assert_eq!(body["errors"][0]["pointer"], "/scenario_id");
    let detail = body["errors"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("scenario_id") && detail.contains("twice"),
        "{detail}"
    );
    assert!(body["detail"].as_str().unwrap().contains("/scenario_id"));

    let mut scenario = crate::scenarios::box_world();
    scenario["world"]["obstacles"][0] = json!({"type": "circle", "center": [3, 3], "radius": 1});
    let text = json!({"scenario": scenario})
        .to_string()
        .replace(r#""radius":1"#, r#""radius":1,"radius":-2"#);
    assert!(text.contains(r#""radius":1,"radius":-2"#), "{text}");
    let r = app
        .post_raw("/v1/episodes", "application/json", text.into_bytes())
        .await;
    let body = assert_problem(r, 400).await;
    assert_eq!(
        body["errors"][0]["pointer"],
        "/scenario/world/obstacles/0/radius"
    );
    // Nothing was queued by either request.
    let page = app.get_json("/v1/episodes").await;
    assert_eq!(page["items"], json!([]));
    app.stop().await;
}

#[tokio::test]
async fn every_body_taking_route_rejects_repeated_keys_and_malformed_json_stays_a_400() {
    let app = spawn_app().await;
    for path in [
        "/v1/scenarios",
        "/v1/scenarios/import",
        "/v1/episodes",
        "/v1/tuning-jobs",
        "/v1/comparisons",
    ] {
        let r = app
            .post_raw(
                path,
                "application/json",
                br#"{"a": {"b": 1, "b": 2}}"#.to_vec(),
            )
            .await;
        let body = assert_problem_of(r, 400, path).await;
        assert_eq!(body["errors"][0]["pointer"], "/a/b", "{path}: {body}");
        // A body that also breaks off is malformed, as before.
        let r = app
            .post_raw(path, "application/json", br#"{"a": 1, "a": 2"#.to_vec())
            .await;
        let body = assert_problem_of(r, 400, path).await;
        assert_eq!(
            body["type"], "urn:culdesac:problem:bad-request",
            "{path}: {body}"
        );
        assert!(body["detail"].as_str().unwrap().contains("not valid JSON"));
    }
    app.stop().await;
}

#[tokio::test]
async fn equal_keys_in_different_objects_are_accepted() {
    let app = spawn_app().await;
    let r = app
        .post_json("/v1/scenarios", &crate::scenarios::box_world())
        .await;
    assert_eq!(r.status(), 201);
    app.stop().await;
}

#[tokio::test]
async fn every_problem_names_its_path_and_request_id() {
    let app = spawn_app().await;
    let episodes = "/v1/episodes";
    let cases: Vec<(reqwest::Response, u16, &str)> = vec![
        (app.get("/v2/nothing").await, 404, "/v2/nothing"),
        (
            app.client.delete(app.url(episodes)).send().await.unwrap(),
            405,
            episodes,
        ),
        (
            app.post_raw(episodes, "text/plain", b"{}".to_vec()).await,
            415,
            episodes,
        ),
        (
            app.post_raw(episodes, "application/json", b"{".to_vec())
                .await,
            400,
            episodes,
        ),
        (
            app.post_json(episodes, &json!({"scenario_id": "u", "sed": 1}))
                .await,
            422,
            episodes,
        ),
        (
            app.get("/v1/episodes/no-such-episode").await,
            404,
            "/v1/episodes/no-such-episode",
        ),
        (app.get("/v1/episodes?limit=0").await, 400, episodes),
        (
            app.get("/v1/scenarios?cursor=zz").await,
            400,
            "/v1/scenarios",
        ),
        // axum's own rejection of a path segment that is not UTF-8 is a
        // problem too.
        (app.get("/v1/episodes/%FF").await, 400, "/v1/episodes/%FF"),
        // So is the Swagger UI's answer for a file it does not have.
        (
            app.get("/docs/no-such-file.js").await,
            404,
            "/docs/no-such-file.js",
        ),
    ];
    for (response, status, path) in cases {
        assert_problem_of(response, status, path).await;
    }
    // A request id the client sent is the one the problem quotes.
    let r = app
        .client
        .get(app.url("/v1/controllers/nobody"))
        .header("x-request-id", "client-chose-this")
        .send()
        .await
        .unwrap();
    let body = assert_problem_of(r, 404, "/v1/controllers/nobody").await;
    assert_eq!(body["request_id"], "client-chose-this");
    // Successful answers are untouched.
    let health = app.get_json("/healthz").await;
    assert!(health.get("instance").is_none());
    app.stop().await;
}

/// Sends the head of a request whose body never completes in time, dribbling
/// a byte every 100 ms, and returns the raw answer (read until the server
/// closes the connection).
async fn dribble(app: &TestApp, path: &str) -> String {
    let addr = app.base.trim_start_matches("http://").to_owned();
    let stream = tokio::net::TcpStream::connect(&addr).await.unwrap();
    let (mut reader, mut writer) = stream.into_split();
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\n\
         Content-Length: 100000\r\n\r\n{{\"name\": \""
    );
    writer.write_all(head.as_bytes()).await.unwrap();
    let answered = Arc::new(AtomicBool::new(false));
    let stop = answered.clone();
    let dribbler = tokio::spawn(async move {
        // Far fewer bytes than announced: the body can never complete.
        for _ in 0..50_000 {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if stop.load(Ordering::SeqCst) || writer.write_all(b"x").await.is_err() {
                return;
            }
        }
    });
    let mut answer = Vec::new();
    let mut buffer = [0_u8; 4096];
    loop {
        // (A bound on a hang, not a measurement.)
        let read = tokio::time::timeout(Duration::from_secs(60), reader.read(&mut buffer))
            .await
            .expect("the server neither answered nor closed");
        match read {
            Ok(0) => break,
            Ok(n) => {
                answered.store(true, Ordering::SeqCst);
                answer.extend_from_slice(&buffer[..n]);
            }
            // A reset after the answer arrived is a close too.
            Err(e) if !answer.is_empty() => {
                eprintln!("after the answer: {e}");
                break;
            }
            Err(e) => panic!("no answer: {e}"),
        }
    }
    answered.store(true, Ordering::SeqCst);
    dribbler.await.unwrap();
    String::from_utf8(answer).unwrap()
}

#[tokio::test]
async fn a_body_that_does_not_arrive_in_time_is_a_408_and_the_connection_closes() {
    let app = spawn_app_with(culdesac::config::Limits {
        body_read_timeout: Duration::from_secs(1),
        ..test_limits()
    })
    .await;
    for path in ["/v1/scenarios", "/v1/episodes"] {
        let answer = dribble(&app, path).await;
        let (head, body) = answer.split_once("\r\n\r\n").expect("a head and a body");
        let head = head.to_ascii_lowercase();
        assert!(head.starts_with("http/1.1 408"), "{head}");
        assert!(head.contains("\r\nconnection: close"), "{head}");
        assert!(
            head.contains("\r\ncontent-type: application/problem+json"),
            "{head}"
        );
        let problem: Value = serde_json::from_str(body).expect("a problem body");
        assert_eq!(problem["status"], 408);
        assert_eq!(problem["type"], "urn:culdesac:problem:request-timeout");
        assert_eq!(problem["instance"], path);
        assert!(
            problem["detail"].as_str().unwrap().contains("1 s"),
            "{problem}"
        );
    }
    // Bodies that arrive at once are not affected, and the server still serves.
    let r = app
        .post_json("/v1/scenarios", &crate::scenarios::box_world())
        .await;
    assert_eq!(r.status(), 201);
    app.stop().await;
}
