//! `/ui/`: the browser viewer, embedded in the binary.
//!
//! The files under the top-level `ui/` folder are plain JavaScript ES
//! modules, CSS and one HTML page, included with `include_bytes!`: nothing
//! to build, nothing to install, no CDN, and no built output that could go
//! stale next to its sources (see `ui/README.md`).
//!
//! * `GET /` redirects (307) to `/ui/`, and `/ui` to `/ui/`.
//! * `/ui/assets/<file>` is the embedded file with its content type, a
//!   strong `ETag` (`If-None-Match` answers 304) and `Cache-Control:
//!   no-cache` (the browser revalidates: a new binary's files are seen at
//!   once). An unknown asset is the usual problem+json 404.
//! * Every other path under `/ui/` is `index.html` (`Cache-Control:
//!   no-cache`): the app routes on the client, so deep links such as
//!   `/ui/episodes/{id}?t=12.5` work.
//!
//! These routes are not part of the OpenAPI document (as `/docs`), and the
//! authentication middleware leaves them open: the page itself holds no
//! data, and its requests to `/v1/…` carry the key the user typed.

use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::get;

use super::AppState;
use super::error::ApiError;

/// One embedded file: its name under `ui/assets/`, content type and bytes.
struct Asset {
    name: &'static str,
    content_type: &'static str,
    bytes: &'static [u8],
}

macro_rules! asset {
    ($name:literal, $type:expr) => {
        Asset {
            name: $name,
            content_type: $type,
            bytes: include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/ui/assets/", $name)),
        }
    };
}

const JS: &str = "text/javascript; charset=utf-8";

/// Every file of `ui/assets/` (a unit test checks the folder and this list agree).
const ASSETS: &[Asset] = &[
    asset!("app.css", "text/css; charset=utf-8"),
    asset!("app.js", JS),
    asset!("nav.js", JS),
    asset!("api.js", JS),
    asset!("episodes.js", JS),
    asset!("player.js", JS),
    asset!("world.js", JS),
    asset!("plots.js", JS),
    asset!("editor.js", JS),
    asset!("maps.js", JS),
    asset!("new.js", JS),
    asset!("forms.js", JS),
    asset!("tuning.js", JS),
    asset!("comparisons.js", JS),
    asset!("favicon.svg", "image/svg+xml"),
];

const INDEX: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/ui/index.html"));

/// Only our own files, scripts and styles; fetches only to this origin.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'self'";

pub(super) fn router() -> Router<AppState> {
    Router::new()
        .route("/", get(|| async { Redirect::temporary("/ui/") }))
        .route("/ui", get(|| async { Redirect::temporary("/ui/") }))
        .route("/ui/", get(index))
        .route("/ui/assets/{*file}", get(asset))
        .route("/ui/{*path}", get(index))
}

fn common(response: &mut Response, content_type: &'static str) {
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
}

async fn index() -> Response {
    let mut response = INDEX.into_response();
    common(&mut response, "text/html; charset=utf-8");
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    response
}

async fn asset(Path(file): Path<String>, headers: HeaderMap) -> Result<Response, ApiError> {
    let Some(asset) = ASSETS.iter().find(|a| a.name == file) else {
        return Err(ApiError::no_route(&format!("/ui/assets/{file}")));
    };
    let etag = super::cache::strong_etag(&[b"ui", asset.name.as_bytes(), asset.bytes]);
    let mut response = if super::cache::not_modified(&headers, &etag) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        asset.bytes.into_response()
    };
    common(&mut response, asset.content_type);
    response.headers_mut().insert(header::ETAG, etag);
    Ok(response)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_of_ui_assets_is_embedded_and_no_other() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/ui/assets");
        let mut on_disk: Vec<String> = std::fs::read_dir(dir)
            .expect("ui/assets")
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        on_disk.sort();
        let mut embedded: Vec<String> = ASSETS.iter().map(|a| a.name.to_owned()).collect();
        embedded.sort();
        assert_eq!(
            on_disk, embedded,
            "ui/assets and ASSETS in api/ui.rs differ"
        );
        for a in ASSETS {
            assert!(!a.bytes.is_empty(), "{} is empty", a.name);
            if a.name.ends_with(".js") {
                assert_eq!(a.content_type, JS, "{}", a.name);
            }
        }
    }
}
