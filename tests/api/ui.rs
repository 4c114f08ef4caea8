//! The browser viewer at `/ui/`: served by the same binary, open (no key),
//! client-side routes answered with the app's page, embedded assets with
//! their content types, and not part of the OpenAPI document.

use crate::helpers::*;

fn no_redirects() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

/// The `src`/`href` of every `/ui/assets/…` file the page references.
fn referenced_assets(html: &str) -> Vec<String> {
    let mut found = Vec::new();
    for attribute in ["src=\"", "href=\""] {
        for (at, _) in html.match_indices(attribute) {
            let rest = &html[at + attribute.len()..];
            let value = &rest[..rest.find('"').unwrap()];
            if value.starts_with("/ui/assets/") {
                found.push(value.to_owned());
            }
        }
    }
    found.sort();
    found.dedup();
    found
}

#[tokio::test]
async fn the_root_redirects_to_the_viewer() {
    let app = spawn_app().await;
    let client = no_redirects();
    for path in ["/", "/ui"] {
        let r = client.get(app.url(path)).send().await.unwrap();
        assert!(
            matches!(r.status().as_u16(), 307 | 308),
            "{path}: {}",
            r.status()
        );
        assert_eq!(r.headers()["location"], "/ui/", "{path}");
    }
    app.stop().await;
}

#[tokio::test]
async fn every_ui_path_serves_the_app_page_with_the_test_hooks() {
    let app = spawn_app().await;
    for path in [
        "/ui/",
        "/ui/episodes",
        "/ui/episodes/some-id",
        "/ui/episodes/some-id?t=123.4",
    ] {
        let r = app.get(path).await;
        assert_eq!(r.status(), 200, "{path}");
        let content_type = r.headers()["content-type"].to_str().unwrap().to_owned();
        assert!(
            content_type.starts_with("text/html"),
            "{path}: {content_type}"
        );
        assert_eq!(r.headers()["cache-control"], "no-cache", "{path}");
        assert!(r.headers().contains_key("content-security-policy"));
        let html = r.text().await.unwrap();
        for hook in ["outcome", "play", "scrubber", "world"] {
            assert!(
                html.contains(&format!("data-testid=\"{hook}\"")),
                "{path} lacks data-testid={hook}"
            );
        }
        assert!(
            html.contains("type=\"range\""),
            "the scrubber is a range input"
        );
    }
    app.stop().await;
}

#[tokio::test]
async fn every_asset_the_page_references_is_served_with_its_content_type() {
    let app = spawn_app().await;
    let html = app.get("/ui/").await.text().await.unwrap();
    let assets = referenced_assets(&html);
    assert!(assets.iter().any(|a| a.ends_with(".js")), "{assets:?}");
    assert!(assets.iter().any(|a| a.ends_with(".css")), "{assets:?}");
    // The modules the entry point imports, too.
    let mut all = assets.clone();
    for module in ["api.js", "episodes.js", "player.js", "world.js", "plots.js"] {
        all.push(format!("/ui/assets/{module}"));
    }
    for path in &all {
        let r = app.get(path).await;
        assert_eq!(r.status(), 200, "{path}");
        let content_type = r.headers()["content-type"].to_str().unwrap().to_owned();
        let expected = match path.rsplit('.').next().unwrap() {
            "js" => "text/javascript",
            "css" => "text/css",
            "svg" => "image/svg+xml",
            other => panic!("an asset of an unexpected kind: {other}"),
        };
        assert!(content_type.starts_with(expected), "{path}: {content_type}");
        assert_eq!(r.headers()["x-content-type-options"], "nosniff");
        let etag = r.headers()["etag"].to_str().unwrap().to_owned();
        assert!(!r.bytes().await.unwrap().is_empty(), "{path} is empty");
        let again = app
            .client
            .get(app.url(path))
            .header("if-none-match", &etag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{path} with If-None-Match");
    }
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_asset_is_a_problem_not_the_page() {
    let app = spawn_app().await;
    for path in ["/ui/assets/nope.js", "/ui/assets/deep/er.css"] {
        let r = app.get(path).await;
        assert_eq!(r.status(), 404, "{path}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        let problem: serde_json::Value = r.json().await.unwrap();
        assert_eq!(problem["status"], 404);
        assert_eq!(problem["instance"], path);
    }
    app.stop().await;
}

#[tokio::test]
async fn the_viewer_is_open_once_keys_exist_and_is_not_in_the_openapi_document() {
    let app = spawn_app().await;
    // An async child, so the in-process server keeps running meanwhile.
    let out = tokio::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args([
            "keys",
            "create",
            "--name",
            "viewer",
            "--scope",
            "read",
            "--database",
        ])
        .arg(app.database())
        .output()
        .await
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let key = String::from_utf8(out.stdout).unwrap().trim().to_owned();
    assert_eq!(app.get("/ui/episodes/x").await.status(), 200);
    assert_eq!(app.get("/ui/assets/app.js").await.status(), 200);
    assert_eq!(app.get("/v1/episodes").await.status(), 401);
    let with_key = app
        .client
        .get(app.url("/v1/episodes"))
        .bearer_auth(&key)
        .send()
        .await
        .unwrap();
    assert_eq!(with_key.status(), 200);
    let doc = app.get_json("/openapi.json").await;
    let paths = doc["paths"].as_object().unwrap();
    assert!(
        paths.keys().all(|p| !p.starts_with("/ui") && p != "/"),
        "{:?}",
        paths.keys().collect::<Vec<_>>()
    );
    app.stop().await;
}
