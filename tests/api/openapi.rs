use crate::helpers::*;

const REGENERATE: &str = "regenerate it with `cargo run -- openapi > openapi/openapi.json`";

#[tokio::test]
async fn the_served_openapi_document_is_the_committed_snapshot() {
    let app = spawn_app().await;
    let served = app.get("/openapi.json").await.text().await.unwrap();
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json"))
            .unwrap_or_default();
    assert!(
        served == committed,
        "openapi/openapi.json differs from the document the server generates; {REGENERATE}"
    );
    app.stop().await;
}

#[tokio::test]
async fn the_openapi_document_lists_every_route_of_the_contract() {
    let app = spawn_app().await;
    let doc = app.get_json("/openapi.json").await;
    for path in [
        "/healthz",
        "/readyz",
        "/metrics",
        "/v1/scenarios",
        "/v1/scenarios/{id}",
        "/v1/episodes",
        "/v1/episodes/{id}",
        "/v1/episodes/{id}/trajectory",
        "/v1/episodes/{id}/plot.svg",
        "/v1/tuning-jobs",
        "/v1/tuning-jobs/{id}",
        "/v1/tuning-jobs/{id}/events",
        "/v1/tuning-jobs/{id}/cancel",
        "/v1/controllers",
        "/v1/controllers/{id}",
        "/v1/scenarios/import",
        "/v1/comparisons",
        "/v1/comparisons/{id}",
        "/v1/comparisons/{id}/plot.svg",
    ] {
        assert!(doc["paths"][path].is_object(), "{path} is not documented");
    }
    let description = doc["info"]["description"].as_str().unwrap();
    assert!(description.contains("8 MiB") && description.contains("1 000 000"));
    app.stop().await;
}

#[test]
fn culdesac_openapi_prints_the_same_document() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .arg("openapi")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        culdesac::api::openapi_json()
    );
}
