use serde_json::Value;

use crate::helpers::*;

#[tokio::test]
async fn the_builtin_controllers_are_listed_with_their_default_parameters() {
    let app = spawn_app().await;
    let page = app.get_json("/v1/controllers").await;
    let items = page["items"].as_array().unwrap();
    let ids: Vec<&str> = items.iter().map(|c| c["id"].as_str().unwrap()).collect();
    assert_eq!(&ids[..2], &["genetic_fuzzy", "pure_fuzzy"]);
    for c in &items[..2] {
        assert_eq!(c["source"], "builtin");
        assert_eq!(c["kind"], c["id"]);
        assert!(c["params"].is_object());
    }
    let one = app.get_json("/v1/controllers/pure_fuzzy").await;
    assert_eq!(one, items[1]);
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_controller_id_is_a_404_problem() {
    let app = spawn_app().await;
    assert_problem(app.get("/v1/controllers/missing").await, 404).await;
    let r = app
        .post_json(
            "/v1/episodes",
            &serde_json::json!({"scenario_id": "open", "controller_id": "missing"}),
        )
        .await;
    let body: Value = assert_problem(r, 404).await;
    assert_eq!(body["errors"][0]["pointer"], "/controller_id");
    app.stop().await;
}

#[tokio::test]
async fn a_controller_exports_as_an_fll_file_and_a_bad_format_names_the_parameter() {
    let app = spawn_app().await;
    let r = app
        .get("/v1/controllers/genetic_fuzzy/export?format=fll")
        .await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "text/plain; charset=utf-8");
    assert_eq!(
        r.headers()["content-disposition"],
        "attachment; filename=\"genetic_fuzzy.fll\""
    );
    let text = r.text().await.unwrap();
    assert!(text.contains("\nEngine: genetic_fuzzy\n"), "{text}");
    assert_eq!(text.matches("\n  rule: if target_angle is ").count(), 18);
    // The controller's own numbers: the default side steering constant, 60°.
    assert!(text.contains("  term: left Constant 1.0471975511965976\n"));
    // The format defaults to fll; the same file.
    let default = app.get("/v1/controllers/genetic_fuzzy/export").await;
    assert_eq!(default.text().await.unwrap(), text);

    let body = assert_problem(
        app.get("/v1/controllers/genetic_fuzzy/export?format=xml")
            .await,
        400,
    )
    .await;
    assert_eq!(body["errors"][0]["parameter"], "format");
    assert_problem(app.get("/v1/controllers/missing/export").await, 404).await;
    app.stop().await;
}

#[tokio::test]
async fn the_tuned_controllers_are_listed_with_their_provenance_and_drive_episodes() {
    let app = spawn_app().await;
    let page = app.get_json("/v1/controllers?limit=100").await;
    let items = page["items"].as_array().unwrap();
    for id in ["genetic_fuzzy_tuned", "genetic_fuzzy_tuned_ray1"] {
        let listed = items
            .iter()
            .find(|c| c["id"] == id)
            .unwrap_or_else(|| panic!("{id} is not listed"));
        assert_eq!(listed["kind"], id);
        assert_eq!(listed["source"], "builtin");
        assert_eq!(listed["provenance"]["recipe"], "scripts/tuned_recipe.sh");
        assert!(listed["provenance"]["commit"].is_string());
        let shipped = culdesac::tuned::get(id).unwrap();
        assert_eq!(
            listed["params"],
            serde_json::to_value(shipped.params).unwrap()
        );
        assert_eq!(
            app.get_json(&format!("/v1/controllers/{id}")).await,
            *listed
        );
        // A built-in: not deletable.
        let r = app
            .client
            .delete(app.url(&format!("/v1/controllers/{id}")))
            .send()
            .await
            .unwrap();
        assert_problem(r, 409).await;
    }
    // The plain kinds have no provenance field.
    assert!(items[0].get("provenance").is_none());

    // By kind and by id, the episode records the complete tuned parameters.
    let tuned = culdesac::tuned::get("genetic_fuzzy_tuned").unwrap();
    for body in [
        serde_json::json!({"scenario_id": "u", "controller": {"kind": "genetic_fuzzy_tuned"}, "max_steps": 50}),
        serde_json::json!({"scenario_id": "u", "controller_id": "genetic_fuzzy_tuned", "max_steps": 50}),
    ] {
        let id = app.submit_episode(body).await;
        let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
        assert_eq!(episode["controller"]["kind"], "genetic_fuzzy_tuned");
        assert_eq!(
            episode["controller"]["params"],
            serde_json::to_value(tuned.params).unwrap()
        );
    }
    app.stop().await;
}
