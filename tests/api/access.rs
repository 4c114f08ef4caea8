//! API keys, ownership, scopes, quotas and request-rate limits, over a real
//! port and database file; keys are made with the real `culdesac keys`.

use std::process::Command;

use culdesac::config::Limits;
use culdesac::store::Quotas;
use serde_json::{Value, json};

use crate::helpers::{TestApp, assert_problem, spawn_app_with, test_limits};

/// `culdesac keys create` on the app's database; returns the token. (An
/// async child process: the test's runtime also runs the server, and must
/// not block while the command waits for the database's write lock.)
pub(crate) async fn create_key(app: &TestApp, name: &str, scope: &str) -> String {
    let out = tokio::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args([
            "keys",
            "create",
            "--name",
            name,
            "--scope",
            scope,
            "--database",
        ])
        .arg(app.database())
        .output()
        .await
        .expect("culdesac keys create runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8(out.stdout).unwrap().trim().to_owned();
    assert!(token.starts_with("cds_") && token.len() == 47, "{token}");
    token
}

pub(crate) async fn keys(app: &TestApp, args: &[&str]) -> std::process::Output {
    tokio::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .arg("keys")
        .args(args)
        .arg("--database")
        .arg(app.database())
        .output()
        .await
        .expect("culdesac keys runs")
}

pub(crate) async fn send(
    app: &TestApp,
    method: reqwest::Method,
    path: &str,
    token: Option<&str>,
    body: Option<&Value>,
) -> reqwest::Response {
    let mut request = app.client.request(method, app.url(path));
    if let Some(token) = token {
        request = request.bearer_auth(token);
    }
    if let Some(body) = body {
        request = request.json(body);
    }
    request.send().await.expect("request")
}

pub(crate) async fn get(app: &TestApp, path: &str, token: &str) -> reqwest::Response {
    send(app, reqwest::Method::GET, path, Some(token), None).await
}

pub(crate) async fn post(
    app: &TestApp,
    path: &str,
    token: &str,
    body: &Value,
) -> reqwest::Response {
    send(app, reqwest::Method::POST, path, Some(token), Some(body)).await
}

pub(crate) async fn submit(app: &TestApp, token: &str, body: &Value) -> String {
    let response = post(app, "/v1/episodes", token, body).await;
    assert_eq!(response.status(), 202, "{:?}", response.text().await);
    response.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned()
}

pub(crate) async fn wait_done(app: &TestApp, path: &str, token: &str) -> Value {
    for _ in 0..3000 {
        let body: Value = get(app, path, token).await.json().await.unwrap();
        if matches!(
            body["status"].as_str(),
            Some("completed" | "failed" | "cancelled")
        ) {
            return body;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    panic!("{path} never finished");
}

pub(crate) fn ids(page: &Value) -> Vec<String> {
    page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["id"].as_str().unwrap().to_owned())
        .collect()
}

#[tokio::test]
async fn keys_see_only_their_own_and_scopes_are_enforced() {
    let app = spawn_app_with(test_limits()).await;
    // Open while no key exists: the quickstart needs none.
    assert_eq!(app.get("/v1/episodes").await.status(), 200);
    let alice = create_key(&app, "alice", "write").await;
    let bob = create_key(&app, "bob", "write").await;
    let reader = create_key(&app, "alice", "read").await;
    let admin = create_key(&app, "ops", "admin").await;

    // Once a key exists, no key is 401 with a challenge.
    let response = app.get("/v1/episodes").await;
    let challenge = response.headers()["www-authenticate"]
        .to_str()
        .unwrap()
        .to_owned();
    assert_eq!(challenge, "Bearer realm=\"culdesac\"");
    assert_problem(response, 401).await;
    // Health, the spec and the docs stay open.
    assert_eq!(app.get("/readyz").await.status(), 200);
    assert_eq!(app.get("/openapi.json").await.status(), 200);

    let id = submit(&app, &alice, &json!({"scenario_id": "u", "seed": 1})).await;
    let done = wait_done(&app, &format!("/v1/episodes/{id}"), &alice).await;
    assert_eq!(done["outcome"], "reached_goal");
    // Alice's episode is cached now; Bob still cannot read it in any form.
    for path in [
        format!("/v1/episodes/{id}"),
        format!("/v1/episodes/{id}/trajectory"),
        format!("/v1/episodes/{id}/plot.svg"),
    ] {
        assert_eq!(get(&app, &path, &alice).await.status(), 200, "{path}");
        let unknown = get(&app, &path, &bob).await;
        let body = assert_problem(unknown, 404).await;
        assert_eq!(
            body["detail"],
            format!("there is no episode with id \"{id}\""),
            "{path}"
        );
    }
    let cancel = post(&app, &format!("/v1/episodes/{id}/cancel"), &bob, &json!({})).await;
    assert_problem(cancel, 404).await;
    // Lists: each principal its own; the admin all; a read key of the same
    // name shares Alice's.
    let bobs = submit(&app, &bob, &json!({"scenario_id": "open", "seed": 2})).await;
    let page = |token: &str| {
        let token = token.to_owned();
        let app = &app;
        async move {
            get(app, "/v1/episodes", &token)
                .await
                .json::<Value>()
                .await
                .unwrap()
        }
    };
    assert_eq!(ids(&page(&alice).await), vec![id.clone()]);
    assert_eq!(ids(&page(&reader).await), vec![id.clone()]);
    assert_eq!(ids(&page(&bob).await), vec![bobs.clone()]);
    assert_eq!(ids(&page(&admin).await), vec![bobs.clone(), id.clone()]);
    assert_eq!(
        get(&app, &format!("/v1/episodes/{id}"), &admin)
            .await
            .status(),
        200
    );

    // Scenarios too; built-ins are everyone's.
    let stored = post(
        &app,
        "/v1/scenarios",
        &alice,
        &json!({"name": "mine", "world": {"obstacles": []}, "start": {"x": 0, "y": 0, "theta": 0}, "goal": {"x": 3, "y": 0}}),
    )
    .await;
    assert_eq!(stored.status(), 201);
    let scenario = stored.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    assert_problem(
        get(&app, &format!("/v1/scenarios/{scenario}"), &bob).await,
        404,
    )
    .await;
    let by_bob = post(
        &app,
        "/v1/episodes",
        &bob,
        &json!({"scenario_id": scenario}),
    )
    .await;
    assert_problem(by_bob, 404).await;
    assert_eq!(get(&app, "/v1/scenarios/snail", &bob).await.status(), 200);

    // A read key cannot write: 403 naming the scope.
    let response = post(&app, "/v1/episodes", &reader, &json!({"scenario_id": "u"})).await;
    let challenge = response.headers()["www-authenticate"]
        .to_str()
        .unwrap()
        .to_owned();
    assert!(
        challenge.contains("error=\"insufficient_scope\"") && challenge.contains("scope=\"write\""),
        "{challenge}"
    );
    assert_problem(response, 403).await;
    // Metrics need the admin scope.
    assert_problem(get(&app, "/metrics", &alice).await, 403).await;
    assert_eq!(get(&app, "/metrics", &admin).await.status(), 200);

    // A malformed or unknown token is 401 invalid_token.
    for bad in ["cds_nope", &format!("{}x", &bob[..46])] {
        let response = get(&app, "/v1/episodes", bad).await;
        assert!(
            response.headers()["www-authenticate"]
                .to_str()
                .unwrap()
                .contains("invalid_token")
        );
        assert_problem(response, 401).await;
    }
    // Revoking by prefix takes effect on the next request.
    let out = keys(&app, &["revoke", &bob[..12]]).await;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_problem(get(&app, "/v1/episodes", &bob).await, 401).await;
    let listed = String::from_utf8(keys(&app, &["list"]).await.stdout).unwrap();
    assert_eq!(listed.lines().count(), 5, "{listed}");
    assert!(!listed.contains(&bob), "a listing never shows a token");
    assert!(
        listed
            .lines()
            .any(|l| l.contains("\tbob\twrite\t") && l.ends_with("\trevoked"))
    );
    app.stop().await;
}

#[tokio::test]
async fn deleting_is_for_finished_own_resources() {
    let app = spawn_app_with(test_limits()).await;
    let alice = create_key(&app, "alice", "write").await;
    let bob = create_key(&app, "bob", "write").await;
    let delete = |path: String, token: String| {
        let app = &app;
        async move { send(app, reqwest::Method::DELETE, &path, Some(&token), None).await }
    };
    let scenario = post(
        &app,
        "/v1/scenarios",
        &alice,
        &json!({"world": {"obstacles": []}, "start": {"x": 0, "y": 0, "theta": 0}, "goal": {"x": 2, "y": 0}}),
    )
    .await
    .json::<Value>()
    .await
    .unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    // (While queued or running, neither goes: see the next test.)
    let id = submit(&app, &alice, &json!({"scenario_id": scenario, "seed": 3})).await;
    wait_done(&app, &format!("/v1/episodes/{id}"), &alice).await;
    assert_eq!(
        get(&app, &format!("/v1/episodes/{id}"), &alice)
            .await
            .status(),
        200
    );
    // Another principal's id is unknown to it.
    assert_problem(delete(format!("/v1/episodes/{id}"), bob.clone()).await, 404).await;
    assert_eq!(
        delete(format!("/v1/episodes/{id}"), alice.clone())
            .await
            .status(),
        204
    );
    for path in [
        format!("/v1/episodes/{id}"),
        format!("/v1/episodes/{id}/trajectory"),
        format!("/v1/episodes/{id}/plot.svg"),
    ] {
        assert_problem(get(&app, &path, &alice).await, 404).await;
    }
    assert_problem(
        delete(format!("/v1/episodes/{id}"), alice.clone()).await,
        404,
    )
    .await;
    // Built-ins are not deletable.
    assert_problem(
        delete("/v1/scenarios/snail".into(), alice.clone()).await,
        409,
    )
    .await;
    assert_problem(
        delete("/v1/controllers/genetic_fuzzy".into(), alice.clone()).await,
        409,
    )
    .await;
    assert_problem(
        delete(format!("/v1/scenarios/{scenario}"), bob.clone()).await,
        404,
    )
    .await;
    let gone = delete(format!("/v1/scenarios/{scenario}"), alice.clone()).await;
    assert_eq!(gone.status(), 204);
    assert_problem(
        get(&app, &format!("/v1/scenarios/{scenario}"), &alice).await,
        404,
    )
    .await;
    app.stop().await;
}

#[tokio::test]
async fn a_scenario_named_by_a_queued_job_cannot_be_deleted() {
    // No episode workers: what is queued stays queued.
    let app = spawn_app_with(Limits {
        episode_workers: 0,
        ..test_limits()
    })
    .await;
    let scenario = app
        .post_json(
            "/v1/scenarios",
            &json!({"world": {"obstacles": []}, "start": {"x": 0, "y": 0, "theta": 0}, "goal": {"x": 2, "y": 0}}),
        )
        .await
        .json::<Value>()
        .await
        .unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let id = app.submit_episode(json!({"scenario_id": scenario})).await;
    let url = app.url(&format!("/v1/scenarios/{scenario}"));
    let busy = app.client.delete(&url).send().await.unwrap();
    let body = assert_problem(busy, 409).await;
    assert!(body["detail"].as_str().unwrap().contains(&id), "{body}");
    let running = app
        .client
        .delete(app.url(&format!("/v1/episodes/{id}")))
        .send()
        .await
        .unwrap();
    assert_problem(running, 409).await;
    // Cancelled, it is finished: both can go.
    let cancel = app
        .post_json(&format!("/v1/episodes/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(cancel.status(), 202);
    assert_eq!(app.client.delete(&url).send().await.unwrap().status(), 204);
    let episode = app
        .client
        .delete(app.url(&format!("/v1/episodes/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(episode.status(), 204);
    app.stop().await;
}

fn quota_limits(quotas: Quotas) -> Limits {
    let mut limits = Limits {
        episode_workers: 0,
        ..test_limits()
    };
    limits.quotas.per_key = quotas;
    limits
}

#[tokio::test]
async fn a_full_quota_is_429_and_admits_again_once_a_job_finishes() {
    let app = spawn_app_with(quota_limits(Quotas {
        active_jobs: Some(1),
        ..Quotas::default()
    }))
    .await;
    let alice = create_key(&app, "alice", "write").await;
    let bob = create_key(&app, "bob", "write").await;
    let first = submit(&app, &alice, &json!({"scenario_id": "u"})).await;
    let over = post(&app, "/v1/episodes", &alice, &json!({"scenario_id": "u"})).await;
    let headers = over.headers().clone();
    let body = assert_problem(over, 429).await;
    assert_eq!(body["type"], "urn:culdesac:problem:quota-exceeded");
    assert_eq!(headers["retry-after"], "2");
    assert_eq!(headers["ratelimit-policy"], "\"active_jobs\";q=1");
    assert_eq!(headers["ratelimit"], "\"active_jobs\";r=0;t=2");
    // Nothing half-written: still one episode; and a tuning job counts too.
    let page: Value = get(&app, "/v1/episodes", &alice)
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(ids(&page), vec![first.clone()]);
    let tuning = post(
        &app,
        "/v1/tuning-jobs",
        &alice,
        &crate::helpers::small_tuning(1),
    )
    .await;
    assert_problem(tuning, 429).await;
    // Another key has its own quota.
    submit(&app, &bob, &json!({"scenario_id": "u"})).await;
    // Once Alice's job has finished (cancelled here), she is admitted again.
    let cancel = post(
        &app,
        &format!("/v1/episodes/{first}/cancel"),
        &alice,
        &json!({}),
    )
    .await;
    assert_eq!(cancel.status(), 202);
    submit(&app, &alice, &json!({"scenario_id": "u"})).await;
    app.stop().await;
}

#[tokio::test]
async fn steps_are_counted_per_episode_and_per_day() {
    let mut limits = quota_limits(Quotas {
        steps_per_day: Some(50_000),
        ..Quotas::default()
    });
    limits.quotas.steps_per_episode = 40_000;
    let app = spawn_app_with(limits).await;
    let alice = create_key(&app, "alice", "write").await;
    let too_long = post(
        &app,
        "/v1/episodes",
        &alice,
        &json!({"scenario_id": "u", "max_steps": 40_001}),
    )
    .await;
    let headers = too_long.headers().clone();
    assert_problem(too_long, 429).await;
    assert_eq!(headers["ratelimit-policy"], "\"steps_per_episode\";q=40000");
    assert!(
        headers.get("retry-after").is_none(),
        "waiting does not help"
    );
    submit(
        &app,
        &alice,
        &json!({"scenario_id": "u", "max_steps": 30_000}),
    )
    .await;
    // A queued episode reserves its max_steps: 30 000 + 30 000 > 50 000.
    let over = post(
        &app,
        "/v1/episodes",
        &alice,
        &json!({"scenario_id": "u", "max_steps": 30_000}),
    )
    .await;
    let headers = over.headers().clone();
    let body = assert_problem(over, 429).await;
    assert!(body["detail"].as_str().unwrap().contains("60000"), "{body}");
    assert_eq!(
        headers["ratelimit-policy"],
        "\"steps_per_day\";q=50000;w=86400"
    );
    let retry: u64 = headers["retry-after"].to_str().unwrap().parse().unwrap();
    assert!(
        (86_000..=86_400).contains(&retry),
        "the oldest leaves the window in a day: {retry}"
    );
    // What still fits is admitted.
    submit(
        &app,
        &alice,
        &json!({"scenario_id": "u", "max_steps": 20_000}),
    )
    .await;
    app.stop().await;
}

#[tokio::test]
async fn stored_bytes_and_evaluations_have_quotas() {
    let mut limits = quota_limits(Quotas {
        stored_bytes: Some(1),
        ..Quotas::default()
    });
    limits.quotas.evaluations_per_job = 10;
    let app = spawn_app_with(limits).await;
    let alice = create_key(&app, "alice", "write").await;
    let scenario = json!({"world": {"obstacles": []}, "start": {"x": 0, "y": 0, "theta": 0}, "goal": {"x": 2, "y": 0}});
    // Below the quota (nothing stored yet) a scenario is stored; then the
    // quota is reached and nothing more is.
    assert_eq!(
        post(&app, "/v1/scenarios", &alice, &scenario)
            .await
            .status(),
        201
    );
    let over = post(&app, "/v1/scenarios", &alice, &scenario).await;
    let headers = over.headers().clone();
    assert_problem(over, 429).await;
    assert!(
        headers["ratelimit-policy"]
            .to_str()
            .unwrap()
            .starts_with("\"stored_bytes\";q=1")
    );
    let episodes = post(&app, "/v1/episodes", &alice, &json!({"scenario_id": "u"})).await;
    assert_problem(episodes, 429).await;
    let tuning = post(
        &app,
        "/v1/tuning-jobs",
        &alice,
        &crate::helpers::small_tuning(1),
    )
    .await;
    let headers = tuning.headers().clone();
    assert_problem(tuning, 429).await;
    assert_eq!(headers["ratelimit-policy"], "\"evaluations_per_job\";q=10");
    app.stop().await;
}

#[tokio::test]
async fn request_rates_are_limited_per_key_and_per_address() {
    let mut limits = test_limits();
    // One request per 100 s: the third of a burst of two is refused.
    limits.rate.per_key = Some(0.01);
    limits.rate.burst = 2;
    limits.rate.per_address = None;
    let app = spawn_app_with(limits).await;
    let alice = create_key(&app, "alice", "read").await;
    let bob = create_key(&app, "bob", "read").await;
    assert_eq!(get(&app, "/v1/episodes", &alice).await.status(), 200);
    assert_eq!(get(&app, "/v1/episodes", &alice).await.status(), 200);
    let refused = get(&app, "/v1/episodes", &alice).await;
    let headers = refused.headers().clone();
    let body = assert_problem(refused, 429).await;
    assert_eq!(body["type"], "urn:culdesac:problem:rate-limited");
    let retry: u64 = headers["retry-after"].to_str().unwrap().parse().unwrap();
    assert!((1..=100).contains(&retry), "{retry}");
    assert_eq!(headers["ratelimit-policy"], "\"key\";q=2;w=200");
    assert_eq!(
        get(&app, "/v1/episodes", &bob).await.status(),
        200,
        "each key its own bucket"
    );
    app.stop().await;

    let mut limits = test_limits();
    limits.rate.per_address = Some(0.01);
    limits.rate.burst = 1;
    // Loopback is exempt by default (a local reverse proxy); include it here.
    limits.rate.exempt_loopback = false;
    let app = spawn_app_with(limits).await;
    assert_eq!(app.get("/v1/episodes").await.status(), 200);
    let refused = app.get("/v1/episodes").await;
    assert_eq!(
        refused.headers()["ratelimit-policy"],
        "\"address\";q=1;w=100"
    );
    assert_problem(refused, 429).await;
    // Health checks are not limited.
    assert_eq!(app.get("/healthz").await.status(), 200);
    app.stop().await;
}

#[test]
fn a_non_loopback_listen_without_a_key_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("c.db");
    let out = Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args(["serve", "--listen", "0.0.0.0:0", "--database"])
        .arg(&db)
        .output()
        .expect("culdesac serve runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing to listen on 0.0.0.0:0 without an API key")
            && stderr.contains("culdesac keys create")
            && stderr.contains("--allow-anonymous"),
        "{stderr}"
    );
}

#[tokio::test]
async fn the_million_step_request_is_admitted_within_quota_and_stored_as_capped() {
    // Issue 11's 192-byte POST: open space, the goal out of reach.
    let request = json!({
        "scenario": {"world": {"obstacles": [{"type": "circle", "center": [-50, -50], "radius": 1}]},
                     "start": {"x": 0, "y": 0, "theta": 0.785}, "goal": {"x": 9999, "y": 9999}},
        "max_steps": 1_000_000
    });
    let mut limits = test_limits();
    limits.quotas.per_key.steps_per_day = Some(1_500_000);
    let cap = limits.max_stored_samples;
    let app = spawn_app_with(limits).await;
    let alice = create_key(&app, "alice", "write").await;
    let id = submit(&app, &alice, &request).await;
    // The day's quota has room for one of them, not two.
    let second = post(&app, "/v1/episodes", &alice, &request).await;
    assert_eq!(
        second.headers()["ratelimit-policy"],
        "\"steps_per_day\";q=1500000;w=86400"
    );
    assert_problem(second, 429).await;
    let done = wait_done(&app, &format!("/v1/episodes/{id}"), &alice).await;
    assert_eq!(done["status"], "completed");
    assert_eq!(done["metrics"]["steps"], 1_000_000);
    // (1 000 001 samples) / (cap − 1) rounded up: every 11th, and the last.
    let every = 1_000_001u64.div_ceil(cap - 1);
    assert_eq!(done["stored_every"], every);
    let samples = done["samples"].as_u64().unwrap();
    assert!(samples <= cap, "{samples} > {cap}");
    assert_eq!(
        samples,
        1_000_000 / every + 1 + u64::from(1_000_000 % every != 0)
    );
    // Once it has finished, its real steps count, and the day is still full.
    let again = post(&app, "/v1/episodes", &alice, &request).await;
    assert_problem(again, 429).await;
    app.stop().await;
}

#[tokio::test]
async fn with_allow_anonymous_a_request_without_a_key_is_the_anonymous_principal() {
    let app = spawn_app_with(Limits {
        allow_anonymous: true,
        ..test_limits()
    })
    .await;
    // Made while open: owned by no one.
    let before = app.submit_episode(json!({"scenario_id": "u"})).await;
    let alice = create_key(&app, "alice", "write").await;
    let admin = create_key(&app, "ops", "admin").await;
    let hers = submit(&app, &alice, &json!({"scenario_id": "open"})).await;
    // Keys exist now: no key is the anonymous principal, write scope, its own rows only.
    let anonymous = app.submit_episode(json!({"scenario_id": "corner"})).await;
    let page = app.get_json("/v1/episodes").await;
    assert_eq!(ids(&page), vec![anonymous.clone(), before.clone()]);
    assert_eq!(app.get(&format!("/v1/episodes/{hers}")).await.status(), 404);
    assert_problem(app.get("/metrics").await, 403).await;
    let all: Value = get(&app, "/v1/episodes", &admin)
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(ids(&all), vec![anonymous, hers, before]);
    app.stop().await;
}

#[tokio::test]
async fn sessions_are_capped_per_key_and_invisible_to_other_keys() {
    let mut limits = test_limits();
    limits.sessions.max_open_per_key = 2;
    let app = spawn_app_with(limits).await;
    let alice = create_key(&app, "alice", "write").await;
    let bob = create_key(&app, "bob", "write").await;
    let body = json!({"scenario_id": "u", "max_steps": 50});
    let mut opened = Vec::new();
    for _ in 0..2 {
        let response = post(&app, "/v1/sessions", &alice, &body).await;
        assert_eq!(response.status(), 201);
        opened.push(
            response.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_owned(),
        );
    }
    let refused = post(&app, "/v1/sessions", &alice, &body).await;
    assert!(
        refused.headers()["ratelimit-policy"]
            .to_str()
            .unwrap()
            .contains("open_sessions"),
        "{:?}",
        refused.headers()
    );
    let problem = assert_problem(refused, 429).await;
    assert!(
        problem["detail"]
            .as_str()
            .unwrap()
            .contains("2 open sessions")
    );
    // Another key has its own share, and cannot see or drive alice's sessions.
    assert_eq!(post(&app, "/v1/sessions", &bob, &body).await.status(), 201);
    let id = &opened[0];
    assert_problem(get(&app, &format!("/v1/sessions/{id}"), &bob).await, 404).await;
    let step = json!({"v": 0.1, "omega": 0});
    assert_problem(
        post(&app, &format!("/v1/sessions/{id}/step"), &bob, &step).await,
        404,
    )
    .await;
    // Ending one gives alice her place back; the episode is hers alone.
    let ended: Value = send(
        &app,
        reqwest::Method::DELETE,
        &format!("/v1/sessions/{id}"),
        Some(&alice),
        None,
    )
    .await
    .json()
    .await
    .unwrap();
    let episode = ended["episode_id"].as_str().unwrap();
    assert_eq!(
        get(&app, &format!("/v1/episodes/{episode}"), &alice)
            .await
            .status(),
        200
    );
    assert_problem(
        get(&app, &format!("/v1/episodes/{episode}"), &bob).await,
        404,
    )
    .await;
    assert_eq!(
        post(&app, "/v1/sessions", &alice, &body).await.status(),
        201
    );
    app.stop().await;
}
