//! Revoking the last key fails closed (issue 28): once a service has had a
//! key, having no active key is not open mode, on loopback and on a public
//! address, unless `--allow-anonymous`; `keys revoke` of the last active
//! (admin) key says what will happen and needs `--yes`; rotation (create
//! the new key, then revoke the old) keeps the principal's resources.
//! Keys are made and revoked with the real `culdesac keys` on the running
//! server's database.

use std::path::Path;

use culdesac::config::Limits;
use serde_json::{Value, json};

use crate::access::{create_key, get, ids, keys, submit, wait_done};
use crate::helpers::{TestApp, assert_problem, spawn_app_with, test_limits};
use crate::processes::start;

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The `keys list` line of the key whose token is `token`, by its prefix.
async fn listed(app: &TestApp, token: &str) -> String {
    let out = keys(app, &["list"]).await;
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("id\tname\tscope\tprefix\tcreated_at\trevoked_at\tstatus\n"));
    text.lines()
        .find(|l| l.contains(&token[..12]))
        .unwrap_or_else(|| panic!("no line for the key in {text}"))
        .to_owned()
}

#[tokio::test]
async fn revoking_the_last_key_on_loopback_fails_closed_and_needs_yes() {
    let app = spawn_app_with(test_limits()).await;
    // No key ever made: open, as in the quickstart.
    assert_eq!(app.get("/v1/episodes").await.status(), 200);
    let admin = create_key(&app, "ops", "admin").await;
    assert_problem(app.get("/v1/episodes").await, 401).await;
    assert!(listed(&app, &admin).await.ends_with("\t-\tactive"));

    // The last active key: refused without --yes, saying what would happen,
    // and still working afterwards.
    let refused = keys(&app, &["revoke", &admin]).await;
    assert!(!refused.status.success());
    let said = stderr(&refused);
    assert!(
        said.contains("is the last active key") && said.contains("401") && said.contains("--yes"),
        "{said}"
    );
    assert_eq!(get(&app, "/v1/episodes", &admin).await.status(), 200);

    let revoked = keys(&app, &["revoke", "--yes", &admin]).await;
    assert!(revoked.status.success(), "{}", stderr(&revoked));
    // Fail closed: no key, the revoked key and /metrics are all 401.
    let body = assert_problem(app.get("/v1/episodes").await, 401).await;
    assert!(
        body["detail"].as_str().unwrap().contains("revoked"),
        "{body}"
    );
    for path in ["/v1/episodes", "/v1/scenarios", "/metrics"] {
        assert_problem(app.get(path).await, 401).await;
        assert_problem(get(&app, path, &admin).await, 401).await;
    }
    let submitted = app
        .client
        .post(app.url("/v1/episodes"))
        .json(&json!({"scenario_id": "u"}))
        .send()
        .await
        .unwrap();
    assert_problem(submitted, 401).await;
    // Health and the spec stay open.
    assert_eq!(app.get("/readyz").await.status(), 200);
    assert_eq!(app.get("/openapi.json").await.status(), 200);
    assert!(listed(&app, &admin).await.ends_with("\trevoked"));
    let list = keys(&app, &["list"]).await;
    assert!(
        stderr(&list).contains("no key is active"),
        "{}",
        stderr(&list)
    );

    // A new key opens the service to its holder only.
    let next = create_key(&app, "ops", "admin").await;
    assert_eq!(get(&app, "/v1/episodes", &next).await.status(), 200);
    assert_problem(app.get("/v1/episodes").await, 401).await;
    app.stop().await;
}

#[tokio::test]
async fn rotation_creates_the_new_key_then_revokes_the_old_without_a_prompt() {
    let app = spawn_app_with(test_limits()).await;
    let old = create_key(&app, "alice", "write").await;
    let id = submit(&app, &old, &json!({"scenario_id": "u", "seed": 1})).await;
    wait_done(&app, &format!("/v1/episodes/{id}"), &old).await;
    let new = create_key(&app, "alice", "write").await;
    // Not the last active key: no --yes needed.
    let out = keys(&app, &["revoke", &old[..12]]).await;
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("revoked key"), "{}", stderr(&out));
    assert_problem(get(&app, "/v1/episodes", &old).await, 401).await;
    // The same principal: the new key sees the old key's episode.
    let page: Value = get(&app, "/v1/episodes", &new).await.json().await.unwrap();
    assert_eq!(ids(&page), vec![id]);
    assert!(listed(&app, &old).await.ends_with("\trevoked"));
    assert!(listed(&app, &new).await.ends_with("\t-\tactive"));
    app.stop().await;
}

#[tokio::test]
async fn revoking_the_last_admin_key_while_others_remain_needs_yes() {
    let app = spawn_app_with(test_limits()).await;
    let admin = create_key(&app, "ops", "admin").await;
    let writer = create_key(&app, "alice", "write").await;
    let refused = keys(&app, &["revoke", &admin[..12]]).await;
    assert!(!refused.status.success());
    let said = stderr(&refused);
    assert!(
        said.contains("is the last active admin key") && said.contains("/metrics"),
        "{said}"
    );
    assert_eq!(get(&app, "/metrics", &admin).await.status(), 200);
    // A second admin key: the first is no longer the last.
    let second = create_key(&app, "ops2", "admin").await;
    let out = keys(&app, &["revoke", &admin[..12]]).await;
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(get(&app, "/metrics", &second).await.status(), 200);
    // A write key that is not the last key: revoked without a prompt.
    let out = keys(&app, &["revoke", &writer]).await;
    assert!(out.status.success(), "{}", stderr(&out));
    app.stop().await;
}

#[tokio::test]
async fn with_allow_anonymous_every_key_revoked_leaves_the_anonymous_principal() {
    let app = spawn_app_with(Limits {
        allow_anonymous: true,
        ..test_limits()
    })
    .await;
    let admin = create_key(&app, "ops", "admin").await;
    let theirs = submit(&app, &admin, &json!({"scenario_id": "u"})).await;
    let out = keys(&app, &["revoke", "--yes", &admin]).await;
    assert!(out.status.success(), "{}", stderr(&out));
    // Not open mode: the anonymous principal, write scope, its own rows only.
    let mine = app.submit_episode(json!({"scenario_id": "open"})).await;
    let page = app.get_json("/v1/episodes").await;
    assert_eq!(ids(&page), vec![mine]);
    assert_problem(app.get(&format!("/v1/episodes/{theirs}")).await, 404).await;
    assert_problem(app.get("/metrics").await, 403).await;
    assert_problem(get(&app, "/v1/episodes", &admin).await, 401).await;
    app.stop().await;
}

/// `culdesac keys create` on `database`, before any server runs.
fn create_key_on(database: &Path, name: &str, scope: &str) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args([
            "keys",
            "create",
            "--name",
            name,
            "--scope",
            scope,
            "--database",
        ])
        .arg(database)
        .output()
        .expect("culdesac keys create runs");
    assert!(out.status.success(), "{}", stderr(&out));
    String::from_utf8(out.stdout).unwrap().trim().to_owned()
}

async fn revoke_on(database: &Path, token: &str) {
    let out = tokio::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args(["keys", "revoke", "--yes", token, "--database"])
        .arg(database)
        .output()
        .await
        .expect("culdesac keys revoke runs");
    assert!(out.status.success(), "{}", stderr(&out));
}

/// A `culdesac serve` on `0.0.0.0:0` over `database` (extra args after);
/// returns it, its loopback base URL, and its log file.
async fn serve_public(
    dir: &Path,
    database: &Path,
    extra: &[&str],
) -> (crate::processes::Proc, String, std::path::PathBuf) {
    let log = dir.join("serve.log");
    let db = database.to_str().unwrap();
    let mut args = vec!["serve", "--listen", "0.0.0.0:0", "--database", db];
    args.extend_from_slice(extra);
    let (proc, addr) = start(&args, "listening on ", &log).await;
    let port = addr.rsplit(':').next().unwrap().to_owned();
    (proc, format!("http://127.0.0.1:{port}"), log)
}

#[tokio::test]
async fn on_a_public_address_the_last_revoke_fails_closed_and_is_logged() {
    let dir = tempfile::tempdir().unwrap();
    let database = dir.path().join("c.db");
    let admin = create_key_on(&database, "ops", "admin");
    let (_server, base, log) = serve_public(dir.path(), &database, &[]).await;
    let client = reqwest::Client::new();
    let status = |path: &'static str, token: Option<String>| {
        let (client, base) = (client.clone(), base.clone());
        async move {
            let mut request = client.get(format!("{base}{path}"));
            if let Some(token) = token {
                request = request.bearer_auth(token);
            }
            request.send().await.unwrap().status().as_u16()
        }
    };
    assert_eq!(status("/v1/episodes", None).await, 401);
    assert_eq!(status("/v1/episodes", Some(admin.clone())).await, 200);
    revoke_on(&database, &admin).await;
    // The request that used to get 200 here.
    assert_eq!(status("/v1/episodes", None).await, 401);
    assert_eq!(status("/metrics", None).await, 401);
    assert_eq!(status("/v1/episodes", Some(admin.clone())).await, 401);
    let logged = std::fs::read_to_string(&log).unwrap();
    assert!(
        logged.contains("WARN") && logged.contains("every API key is revoked"),
        "{logged}"
    );
    // A restart on the public address starts (nothing runs open) and stays
    // closed.
    drop(_server);
    let (_again, base, _) = serve_public(dir.path(), &database, &[]).await;
    let response = client
        .get(format!("{base}/v1/episodes"))
        .send()
        .await
        .unwrap();
    assert_problem(response, 401).await;
}

#[tokio::test]
async fn on_a_public_address_allow_anonymous_keeps_the_anonymous_principal() {
    let dir = tempfile::tempdir().unwrap();
    let database = dir.path().join("c.db");
    let admin = create_key_on(&database, "ops", "admin");
    let (_server, base, _) = serve_public(dir.path(), &database, &["--allow-anonymous"]).await;
    revoke_on(&database, &admin).await;
    let client = reqwest::Client::new();
    let page: Value = client
        .get(format!("{base}/v1/episodes"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(ids(&page), Vec::<String>::new());
    let metrics = client.get(format!("{base}/metrics")).send().await.unwrap();
    assert_problem(metrics, 403).await;
}
