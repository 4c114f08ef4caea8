//! HTTP caching of completed episodes (strong ETags, immutable
//! Cache-Control, 304) and compressed reads.

use std::io::Read;

use reqwest::header::HeaderMap;
use serde_json::{Value, json};

use crate::helpers::*;
use crate::servers::Server;

const IMMUTABLE: &str = "private, max-age=31536000, immutable";

async fn get(
    client: &reqwest::Client,
    url: &str,
    headers: &[(&str, &str)],
) -> (u16, HeaderMap, Vec<u8>) {
    let mut request = client.get(url);
    for (name, value) in headers {
        request = request.header(*name, *value);
    }
    let r = request.send().await.unwrap();
    let status = r.status().as_u16();
    let h = r.headers().clone();
    (status, h, r.bytes().await.unwrap().to_vec())
}

fn header<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers.get(name).map(|v| v.to_str().unwrap())
}

/// Each cacheable representation of a completed episode: path and headers.
fn representations(id: &str) -> Vec<(String, Vec<(&'static str, &'static str)>)> {
    let t = format!("/v1/episodes/{id}/trajectory");
    vec![
        (format!("/v1/episodes/{id}"), vec![]),
        (t.clone(), vec![]),
        (t.clone(), vec![("accept", "application/x-ndjson")]),
        (t.clone(), vec![("accept", "text/event-stream")]),
        (
            t.clone(),
            vec![("accept", "text/event-stream"), ("last-event-id", "10")],
        ),
        (format!("{t}?fields=t,x"), vec![]),
        (format!("{t}?every=10"), vec![]),
        (format!("{t}?every=10"), vec![("accept-encoding", "gzip")]),
        (format!("{t}?every=10"), vec![("accept-encoding", "br")]),
        (format!("/v1/episodes/{id}/plot.svg"), vec![]),
        (
            format!("/v1/episodes/{id}/plot.svg"),
            vec![("accept-encoding", "zstd")],
        ),
    ]
}

#[tokio::test]
async fn a_completed_episode_has_strong_etags_is_immutable_and_answers_304() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("culdesac.db");
    let server = Server::start(&db, test_limits()).await;
    let episode = server
        .post_json(
            "/v1/episodes",
            &json!({"scenario_id": "u", "seed": 3, "max_steps": 3000}),
        )
        .await;
    let id = episode["id"].as_str().unwrap().to_owned();
    server
        .wait_for(&format!("/v1/episodes/{id}"), |e| {
            e["status"] == "completed"
        })
        .await;
    let client = &server.client;
    let mut etags = Vec::new();
    for (path, headers) in representations(&id) {
        let url = server.url(&path);
        let (status, first, body) = get(client, &url, &headers).await;
        assert_eq!(status, 200, "{path}");
        let etag = header(&first, "etag").unwrap_or_else(|| panic!("{path}: no ETag"));
        assert!(
            etag.starts_with('"') && etag.ends_with('"'),
            "strong: {etag}"
        );
        assert_eq!(header(&first, "cache-control"), Some(IMMUTABLE), "{path}");
        let vary = header(&first, "vary").unwrap().to_ascii_lowercase();
        assert!(vary.contains("accept-encoding"), "{path}: {vary}");
        if path.contains("/trajectory") {
            assert!(vary.contains("accept,"), "{path}: {vary}");
        }
        let coded = headers.iter().any(|(n, _)| *n == "accept-encoding");
        assert_eq!(
            header(&first, "content-encoding").is_some(),
            coded,
            "{path}"
        );
        if let Some(coding) = header(&first, "content-encoding") {
            assert!(etag.ends_with(&format!("-{coding}\"")), "{etag}");
        }
        // The same answer again, then 304 for If-None-Match (weak or strong).
        let (_, again, body_again) = get(client, &url, &headers).await;
        assert_eq!(header(&again, "etag"), Some(etag));
        if !coded {
            assert_eq!(body, body_again, "{path}");
        }
        for sent in [etag.to_owned(), format!("\"nope\", W/{etag}")] {
            let mut conditional = headers.clone();
            conditional.push(("if-none-match", &sent));
            let (status, h, body) = get(client, &url, &conditional).await;
            assert_eq!(status, 304, "{path} with {sent}");
            assert!(body.is_empty());
            assert_eq!(header(&h, "etag"), Some(etag));
            assert_eq!(header(&h, "cache-control"), Some(IMMUTABLE));
            assert!(header(&h, "vary").is_some());
        }
        let mut stale = headers.clone();
        stale.push(("if-none-match", "\"0123\""));
        assert_eq!(get(client, &url, &stale).await.0, 200);
        etags.push(etag.to_owned());
    }
    let mut distinct = etags.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), etags.len(), "one ETag per representation");
    server.stop().await;

    // Derived from the episode and the representation: the next server on
    // the same database (with an empty cache) gives the same ETags.
    let next = Server::start(&db, test_limits()).await;
    for ((path, headers), etag) in representations(&id).into_iter().zip(&etags) {
        let (_, h, _) = get(&next.client, &next.url(&path), &headers).await;
        assert_eq!(header(&h, "etag"), Some(etag.as_str()), "{path}");
    }
    next.stop().await;
}

#[tokio::test]
async fn a_queued_episode_is_no_cache_without_an_etag_and_ignores_if_none_match() {
    let app = spawn_app_with(culdesac::config::Limits {
        episode_workers: 0,
        ..test_limits()
    })
    .await;
    let id = app
        .submit_episode(json!({"scenario_id": "u", "max_steps": 3000}))
        .await;
    for (path, headers) in representations(&id) {
        let mut headers = headers.clone();
        headers.push(("if-none-match", "*"));
        if headers.iter().any(|(_, v)| *v == "text/event-stream") {
            continue; // live: it would wait for the episode
        }
        let (status, h, _) = get(&app.client, &app.url(&path), &headers).await;
        assert_eq!(status, 200, "{path}");
        assert_eq!(header(&h, "etag"), None, "{path}");
        assert_eq!(header(&h, "cache-control"), Some("no-cache"), "{path}");
    }
    app.stop().await;
}

fn gunzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes)
        .read_to_end(&mut out)
        .expect("valid gzip");
    out
}

#[tokio::test]
async fn a_5000_sample_trajectory_served_gzip_is_at_most_a_fifth_and_decompresses_to_identity() {
    let app = spawn_app().await;
    let id = app
        .submit_episode(json!({"scenario_id": "dead-end", "seed": 1, "max_steps": 4999}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["samples"], 5000, "{episode}");
    let path = app.url(&format!("/v1/episodes/{id}/trajectory"));
    for accept in ["application/json", "application/x-ndjson"] {
        let (_, h, identity) = get(&app.client, &path, &[("accept", accept)]).await;
        assert_eq!(header(&h, "content-encoding"), None);
        let (status, h, gzip) = get(
            &app.client,
            &path,
            &[("accept", accept), ("accept-encoding", "gzip")],
        )
        .await;
        assert_eq!(status, 200);
        assert_eq!(header(&h, "content-encoding"), Some("gzip"));
        assert_eq!(header(&h, "content-type"), Some(accept));
        assert!(
            gzip.len() * 5 <= identity.len(),
            "{accept}: gzip {} bytes vs identity {}",
            gzip.len(),
            identity.len()
        );
        assert_eq!(gunzip(&gzip), identity, "{accept}");
        for coding in ["br", "zstd"] {
            let (_, h, coded) = get(
                &app.client,
                &path,
                &[("accept", accept), ("accept-encoding", coding)],
            )
            .await;
            assert_eq!(header(&h, "content-encoding"), Some(coding));
            assert!(coded.len() * 5 <= identity.len(), "{coding}");
        }
    }
    app.stop().await;
}

#[tokio::test]
async fn sse_is_never_compressed_and_follows_a_running_episode_live() {
    // No worker until the stream is open: every event it carries is live.
    let app = spawn_app_without_workers().await;
    let id = app
        .submit_episode(json!({"scenario_id": "snail", "seed": 5, "max_steps": 6000}))
        .await;
    let response = app
        .client
        .get(app.url(&format!("/v1/episodes/{id}/trajectory")))
        .header("accept", "text/event-stream")
        .header("accept-encoding", "gzip, br, zstd")
        .send()
        .await
        .unwrap();
    assert_eq!(response.headers().get("content-encoding"), None);
    assert_queued(&app, &format!("/v1/episodes/{id}")).await;
    let workers = app.start_workers().await;
    let live = SseReader::new(response).collect().await;
    stop_workers(workers).await;
    assert_eq!(live.last().unwrap().event, "end");
    let stored: Value = app
        .get(&format!("/v1/episodes/{id}/trajectory"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(live.len() - 1, stored["samples"].as_array().unwrap().len());
    app.stop().await;
}
