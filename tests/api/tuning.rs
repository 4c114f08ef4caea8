use serde_json::{Value, json};

use crate::helpers::*;

async fn submit(app: &TestApp, body: &Value) -> String {
    let r = app.post_json("/v1/tuning-jobs", body).await;
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    let location = r.headers()["location"].to_str().unwrap().to_owned();
    let job: Value = r.json().await.unwrap();
    let id = job["id"].as_str().unwrap().to_owned();
    assert_eq!(location, format!("/v1/tuning-jobs/{id}"));
    assert_eq!(job["progress"]["generation"], 0);
    id
}

async fn events(app: &TestApp, id: &str) -> Vec<SseEvent> {
    SseReader::new(app.get(&format!("/v1/tuning-jobs/{id}/events")).await)
        .collect()
        .await
}

#[tokio::test]
async fn a_tuning_job_completes_with_a_controller_that_can_drive_an_episode() {
    let app = spawn_app().await;
    let id = submit(&app, &small_tuning(7)).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["progress"]["generation"], 3);
    assert_eq!(job["progress"]["generations"], 3);
    assert!(job["progress"]["best_fitness"].is_f64());
    assert!(job["progress"]["mean_fitness"].is_f64());
    let controller_id = job["controller_id"].as_str().unwrap();
    let controller = app
        .get_json(&format!("/v1/controllers/{controller_id}"))
        .await;
    assert_eq!(controller["kind"], "genetic_fuzzy");
    assert_eq!(controller["source"], json!({"tuning_job": id}));
    assert!(controller["params"]["fuzzy"].is_object());
    let listed = app.get_json("/v1/controllers").await;
    // The built-in controllers (one per kind) come first, then the tuned one.
    let builtins = culdesac::nav::ControllerKind::ALL.len();
    assert_eq!(listed["items"][builtins]["id"], controller_id);

    let episode = app
        .submit_episode(
            json!({"scenario_id": "u", "controller_id": controller_id, "max_steps": 3000}),
        )
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{episode}")).await;
    assert_eq!(episode["status"], "completed");
    assert_eq!(episode["controller_id"], controller_id);
    assert_eq!(episode["controller"]["params"], controller["params"]);

    let jobs = app.get_json("/v1/tuning-jobs").await;
    assert_eq!(jobs["items"][0]["id"], id.as_str());
    app.stop().await;
}

#[tokio::test]
async fn the_events_stream_follows_live_generations_and_replays_them_in_the_same_order() {
    // No worker until the stream is open: every generation it carries is live.
    let app = spawn_app_without_workers().await;
    let id = submit(&app, &small_tuning(3)).await;
    let stream = app.get(&format!("/v1/tuning-jobs/{id}/events")).await;
    assert_queued(&app, &format!("/v1/tuning-jobs/{id}")).await;
    let workers = app.start_workers().await;
    let live = SseReader::new(stream).collect().await;
    stop_workers(workers).await;
    let replay = events(&app, &id).await;
    assert_eq!(live, replay);
    let (last, generations) = live.split_last().unwrap();
    assert_eq!(generations.len(), 3);
    for (i, e) in generations.iter().enumerate() {
        assert_eq!(e.event, "generation");
        assert_eq!(e.id.as_deref(), Some((i + 1).to_string().as_str()));
        let data: Value = serde_json::from_str(&e.data).unwrap();
        assert_eq!(data["generation"], i);
        // One numbering for people: `completed` is the event id and the
        // job's progress.generation after it.
        assert_eq!(data["completed"], i + 1);
        assert_eq!(data["generations"], 3);
        assert!(data["best_fitness"].is_f64());
    }
    assert_eq!(last.event, "completed");
    let data: Value = serde_json::from_str(&last.data).unwrap();
    let job = app.get_json(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(data["controller_id"], job["controller_id"]);

    let resumed = SseReader::new(
        app.client
            .get(app.url(&format!("/v1/tuning-jobs/{id}/events")))
            .header("last-event-id", "2")
            .send()
            .await
            .unwrap(),
    )
    .collect()
    .await;
    assert_eq!(resumed, live[2..]);
    app.stop().await;
}

#[tokio::test]
async fn a_running_tuning_job_is_cancelled_at_a_safe_point_and_its_stream_says_so() {
    let app = spawn_app().await;
    let mut request = small_tuning(5);
    request["generations"] = json!(1000);
    let id = submit(&app, &request).await;
    let path = format!("/v1/tuning-jobs/{id}");
    app.wait_for(&path, |j| j["progress"]["generation"].as_u64() >= Some(1))
        .await;
    let r = app
        .client
        .post(app.url(&format!("{path}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = app.wait_finished(&path).await;
    assert_eq!(job["status"], "cancelled");
    assert!(job["controller_id"].is_null());
    let stream = events(&app, &id).await;
    assert_eq!(stream.last().unwrap().event, "cancelled");
    let generations = stream.len() - 1;
    assert_eq!(
        generations as u64,
        job["progress"]["generation"].as_u64().unwrap()
    );
    // Cancelling again changes nothing.
    let r = app
        .client
        .post(app.url(&format!("{path}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    assert_eq!(app.get_json(&path).await["status"], "cancelled");
    app.stop().await;
}

#[tokio::test]
async fn inline_training_scenarios_are_accepted_and_validated_with_pointers() {
    let app = spawn_app().await;
    let mut bad = crate::scenarios::box_world();
    bad["goal"] = json!({"x": 2.0, "y": 1.5});
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenarios": [crate::scenarios::box_world(), bad], "population": 4, "generations": 1}),
        )
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenarios/1/goal");
    // The service's bound is 32 scenarios a job (the CLI's is larger),
    // whichever field carries them.
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenarios": vec![crate::scenarios::box_world(); 33], "population": 4, "generations": 1}),
        )
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenarios", "{body}");
    assert!(
        body["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("1 to 32"),
        "{body}"
    );
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &json!({"scenario_ids": vec!["u"; 33], "population": 4, "generations": 1}),
        )
        .await;
    let body = assert_problem(r, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/scenario_ids", "{body}");
    let mut request = small_tuning(1);
    request.as_object_mut().unwrap().remove("scenario_ids");
    request["scenarios"] = json!([crate::scenarios::box_world()]);
    request["generations"] = json!(1);
    let id = submit(&app, &request).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed");
    assert_eq!(job["scenario_count"], 1);
    app.stop().await;
}

#[tokio::test]
async fn an_unknown_tuning_job_is_a_404_problem_on_every_tuning_route() {
    let app = spawn_app().await;
    assert_problem(app.get("/v1/tuning-jobs/nope").await, 404).await;
    assert_problem(app.get("/v1/tuning-jobs/nope/events").await, 404).await;
    let r = app
        .client
        .post(app.url("/v1/tuning-jobs/nope/cancel"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    // An episode's id is not a tuning job's.
    let episode = app.submit_episode(json!({"scenario_id": "open"})).await;
    assert_problem(app.get(&format!("/v1/tuning-jobs/{episode}")).await, 404).await;
    app.stop().await;
}

/// A CMA-ES job of three generations of λ = 4 on the U world.
fn small_cmaes(seed: u64) -> Value {
    let mut request = small_tuning(seed);
    request["algorithm"] = json!("cmaes");
    request["cmaes"] = json!({"initial_sigma": 0.2, "mu": 2});
    request
}

/// The same CMA-ES run straight through `Tuner::run` (no job, no store).
fn direct_cmaes(seed: u64) -> (Value, Vec<culdesac::ga::GenerationStats>) {
    let mut request = small_cmaes(seed);
    request.as_object_mut().unwrap().remove("scenario_ids");
    let config: culdesac::tuning::TuningConfig = serde_json::from_value(request).unwrap();
    let scenarios = vec![culdesac::builtin::builtin("u").unwrap().build().unwrap()];
    let tuning = culdesac::tuning::Tuning::new(scenarios, &config).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut state = tuning.initial_state();
    let outcome = tuning
        .tuner
        .run(&mut state, &tuning.fitness, &pool, &|| false, |_, _| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    let result = json!({
        "best_fitness": outcome.best_fitness,
        "found_in_generation": outcome.found_in_generation,
        "generations": outcome.generations,
        "evaluations": outcome.evaluations,
        "best_genome": outcome.best_genome,
        "algorithm": "cmaes",
        "sigma": state.sigma().unwrap(),
    });
    (result, state.history().to_vec())
}

#[tokio::test]
async fn a_cmaes_job_reports_sigma_each_generation_and_ends_with_the_direct_runs_result() {
    let app = spawn_app().await;
    let id = submit(&app, &small_cmaes(5)).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["config"]["algorithm"], "cmaes");
    assert_eq!(
        job["config"]["cmaes"],
        json!({"initial_sigma": 0.2, "mu": 2})
    );
    let (direct, history) = direct_cmaes(5);
    assert_eq!(job["result"], direct);
    let last = history.last().unwrap();
    assert_eq!(job["progress"]["sigma"], json!(last.sigma.unwrap()));

    let generations: Vec<Value> = events(&app, &id)
        .await
        .iter()
        .filter(|e| e.event == "generation")
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect();
    assert_eq!(generations.len(), 3);
    for (event, stats) in generations.iter().zip(&history) {
        assert_eq!(event["sigma"], json!(stats.sigma.unwrap()), "{event}");
        assert_eq!(event["best_fitness"], json!(stats.best_fitness));
        assert_eq!(event["evaluations"], json!(stats.evaluations));
    }
    // The mean first, then λ = 4 a generation; the first σ is σ₀.
    assert_eq!(generations[0]["sigma"], json!(0.2));
    let counts: Vec<u64> = generations
        .iter()
        .map(|e| e["evaluations"].as_u64().unwrap())
        .collect();
    assert_eq!(counts, [5, 9, 13]);

    // A GA job's progress and events carry no sigma.
    let ga = submit(&app, &small_tuning(5)).await;
    let ga_job = app.wait_finished(&format!("/v1/tuning-jobs/{ga}")).await;
    assert!(ga_job["progress"].get("sigma").is_none(), "{ga_job}");
    assert!(ga_job["config"].get("algorithm").is_none(), "{ga_job}");
    assert!(ga_job["result"].get("sigma").is_none(), "{ga_job}");
    for event in events(&app, &ga).await {
        assert!(!event.data.contains("sigma"), "{}", event.data);
    }
    app.stop().await;
}

#[tokio::test]
async fn bad_algorithm_settings_are_422_problems_pointing_at_the_field() {
    let app = spawn_app().await;
    let with = |edit: Value| {
        let mut request = small_tuning(1);
        for (key, value) in edit.as_object().unwrap() {
            request[key] = value.clone();
        }
        request
    };
    let cases = [
        (with(json!({"algorithm": "annealing"})), "/algorithm"),
        (
            with(json!({"algorithm": "cmaes", "cmaes": {"initial_sigma": 0}})),
            "/cmaes/initial_sigma",
        ),
        (
            with(json!({"algorithm": "cmaes", "cmaes": {"initial_sigma": 1.5}})),
            "/cmaes/initial_sigma",
        ),
        (
            with(json!({"algorithm": "cmaes", "cmaes": {"mu": 3}})),
            "/cmaes/mu",
        ),
        (
            with(json!({"algorithm": "cmaes", "population": 3})),
            "/population",
        ),
        (
            with(json!({"algorithm": "cmaes", "tournament_size": 2})),
            "/tournament_size",
        ),
        (
            with(json!({"algorithm": "cmaes", "blx_alpha": 0.3})),
            "/blx_alpha",
        ),
        (with(json!({"cmaes": {"mu": 1}})), "/cmaes"),
        (
            with(json!({"algorithm": "ga", "cmaes": {"initial_sigma": 0.1}})),
            "/cmaes",
        ),
    ];
    for (request, pointer) in cases {
        let r = app.post_json("/v1/tuning-jobs", &request).await;
        let body = assert_problem(r, 422).await;
        assert_eq!(body["errors"][0]["pointer"], pointer, "{request}: {body}");
    }
    // An unknown CMA-ES setting is named, under `/cmaes`.
    let r = app
        .post_json(
            "/v1/tuning-jobs",
            &with(json!({"algorithm": "cmaes", "cmaes": {"sigma": 0.3}})),
        )
        .await;
    let body = assert_problem(r, 422).await;
    let error = &body["errors"][0];
    assert!(
        error["pointer"].as_str().unwrap().starts_with("/cmaes")
            && error["detail"].as_str().unwrap().contains("sigma"),
        "{body}"
    );
    // Without a population, CMA-ES takes Hansen's λ = 4 + ⌊3 ln 16⌋ = 12.
    let mut request = with(json!({"algorithm": "cmaes", "generations": 1}));
    request.as_object_mut().unwrap().remove("population");
    let r = app.post_json("/v1/tuning-jobs", &request).await;
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    assert_eq!(job["config"]["population"], 12);
    app.stop().await;
}

#[tokio::test]
async fn the_extended_genes_and_the_near_contact_penalty_are_options_validated_at_their_pointers() {
    let app = spawn_app().await;
    let mut request = small_tuning(3);
    request["near_contact"] = json!({"clearance": 0.0, "weight": 500.0});
    let body = assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;
    let pointers: Vec<&str> = body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["pointer"].as_str().unwrap())
        .collect();
    assert_eq!(
        pointers,
        ["/near_contact/clearance", "/near_contact/weight"]
    );
    let mut request = small_tuning(3);
    request["genes"] = json!("all");
    let body = assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;
    assert_eq!(body["errors"][0]["pointer"], "/genes");

    // Both on: the job completes, and its controller has the clip and the
    // turn-rate limit inside the extended genes' bounds.
    let mut request = small_tuning(3);
    request["genes"] = json!("extended");
    request["near_contact"] = json!({"clearance": 0.05, "weight": 200.0});
    let id = submit(&app, &request).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["result"]["best_genome"].as_array().unwrap().len(), 18);
    let controller = app
        .get_json(&format!(
            "/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .await;
    let clip = controller["params"]["fuzzy"]["obstacle_range"]
        .as_f64()
        .unwrap();
    assert!((0.30..=0.80).contains(&clip), "{clip}");
    app.stop().await;
}

#[tokio::test]
async fn a_base_sets_the_untuned_fields_and_is_validated_at_its_pointers() {
    let app = spawn_app().await;
    let mut request = small_tuning(5);
    request["base"] = json!({"memory": {"seconds": 12.0}, "fuzzy": {"steer_side": 0.5}});
    let body = assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;
    assert_eq!(
        body["errors"][0]["pointer"], "/base/memory/seconds",
        "{body}"
    );
    // Inside its own bounds but outside the genes' (steer_side 45–90°).
    request["base"] = json!({"fuzzy": {"steer_side": 0.5}});
    let body = assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;
    assert_eq!(
        body["errors"][0]["pointer"], "/base/fuzzy/steer_side",
        "{body}"
    );
    request["base"] = json!({"memorie": {}});
    assert_problem(app.post_json("/v1/tuning-jobs", &request).await, 422).await;

    // The echo memory is not a gene: the tuned controller keeps the base's.
    let memory = json!({"seconds": 4.0, "range": 1.0, "half_width": 0.4});
    request["base"] = json!({"memory": memory});
    let id = submit(&app, &request).await;
    let job = app.wait_finished(&format!("/v1/tuning-jobs/{id}")).await;
    assert_eq!(job["status"], "completed", "{job}");
    assert_eq!(job["config"]["base"]["memory"], memory);
    let controller = app
        .get_json(&format!(
            "/v1/controllers/{}",
            job["controller_id"].as_str().unwrap()
        ))
        .await;
    assert_eq!(controller["params"]["memory"], memory);
    app.stop().await;
}
