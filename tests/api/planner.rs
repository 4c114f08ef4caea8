//! Issue 14: `planner` on episodes and comparisons, `known_world` on
//! scenarios, and what a planned episode's samples and metrics carry.

use serde_json::{Value, json};

use crate::helpers::*;

/// A wall across the way that the known map lacks: the first plan is the
/// straight line through it, and the sonars find it.
fn wrong_map() -> Value {
    json!({
        "name": "wrong map",
        "world": {"obstacles": [{"type": "segment", "from": [-1.5, 2], "to": [1.5, 2]}]},
        "known_world": {"obstacles": []},
        "start": {"x": 0, "y": 0, "theta": std::f64::consts::FRAC_PI_2},
        "goal": {"x": 0, "y": 4}
    })
}

/// The wrong map's episode with a global planner (lookahead 0.8 m), run to its end.
async fn wrong_map_episode(app: &TestApp) -> (String, Value) {
    let id = app
        .submit_episode(json!({
            "scenario": wrong_map(),
            "planner": {"kind": "global", "lookahead": 0.8},
            "seed": 1,
            "max_steps": 20000
        }))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    (id, episode)
}

#[tokio::test]
async fn a_global_planner_episode_records_its_plans_waypoints_and_replans() {
    let app = spawn_app().await;
    let (id, episode) = wrong_map_episode(&app).await;
    assert_eq!(episode["status"], "completed", "{episode}");
    // Complete parameters: the one given and the defaults.
    assert_eq!(episode["planner"]["kind"], "global");
    assert_eq!(episode["planner"]["lookahead"], 0.8);
    assert_eq!(episode["planner"]["clearance"], 0.15);
    assert_eq!(episode["outcome"], "reached_goal", "{episode}");
    let replans = episode["metrics"]["replans"].as_u64().expect("replans");
    assert!(replans >= 1, "the unmapped wall forces a replan: {episode}");
    let efficiency = episode["metrics"]["path_efficiency"].as_f64().unwrap();
    assert!(efficiency > 0.0 && efficiency <= 1.0, "{efficiency}");
    let trajectory = app.get_json(&format!("/v1/episodes/{id}/trajectory")).await;
    let samples = trajectory["samples"].as_array().unwrap();
    let first = &samples[0];
    assert_eq!(first["planner"], "following");
    assert_eq!(first["plan"]["reason"], "start");
    // Planned on an open map: the straight line to the goal.
    assert_eq!(first["plan"]["path"], json!([[0.0, 0.0], [0.0, 4.0]]));
    assert_eq!(first["waypoint"], json!([0.0, 0.8]));
    let plans: Vec<&Value> = samples.iter().filter(|s| s.get("plan").is_some()).collect();
    assert_eq!(plans.len() as u64, replans + 1);
    assert!(
        plans[1..].iter().any(|s| s["plan"]["reason"] == "blocked"),
        "{plans:?}"
    );
    // `fields` keeps the planner's fields like any other.
    let some = app
        .get_json(&format!("/v1/episodes/{id}/trajectory?fields=t,waypoint"))
        .await;
    assert_eq!(
        some["samples"][0],
        json!({"t": 0.0, "waypoint": [0.0, 0.8]})
    );
    app.stop().await;
}

/// The plans `?every=N` should show: each sent sample (indices 0, N, 2N, …
/// and the last) carries the latest plan made since the sample sent before
/// it, its own or a thinned-out one's.
fn plans_when_thinned(samples: &[Value], every: usize) -> Vec<(usize, Value)> {
    let mut expected = Vec::new();
    let mut unsent = None;
    for (i, sample) in samples.iter().enumerate() {
        if let Some(plan) = sample.get("plan") {
            unsent = Some(plan.clone());
        }
        if (i % every == 0 || i == samples.len() - 1)
            && let Some(plan) = unsent.take()
        {
            expected.push((i, plan));
        }
    }
    expected
}

#[tokio::test]
async fn every_n_keeps_the_plans_of_the_samples_it_thins_out() {
    let app = spawn_app().await;
    let (id, episode) = wrong_map_episode(&app).await;
    assert_eq!(episode["outcome"], "reached_goal", "{episode}");
    let path = format!("/v1/episodes/{id}/trajectory");
    let full = app.get_json(&path).await;
    let samples = full["samples"].as_array().unwrap().clone();
    let plan_indices: Vec<usize> = (0..samples.len())
        .filter(|&i| samples[i].get("plan").is_some())
        .collect();
    assert!(
        plan_indices.len() >= 2,
        "a start plan and a replan: {plan_indices:?}"
    );
    // One `every` that thins out the replan, one larger than the episode.
    let replan = plan_indices[1];
    let every = (2..).find(|n| !replan.is_multiple_of(*n)).unwrap();
    for every in [every, samples.len() + 1] {
        let expected = plans_when_thinned(&samples, every);
        let indices: Vec<usize> = (0..samples.len())
            .filter(|i| i % every == 0 || *i == samples.len() - 1)
            .collect();
        let thinned = app.get_json(&format!("{path}?every={every}")).await;
        let thinned = thinned["samples"].as_array().unwrap();
        assert_eq!(thinned.len(), indices.len());
        let got: Vec<(usize, Value)> = thinned
            .iter()
            .zip(&indices)
            .filter_map(|(s, i)| s.get("plan").map(|p| (*i, p.clone())))
            .collect();
        assert_eq!(got, expected, "every={every}");
        // Apart from the plan, each sent sample is the stored one.
        for (sample, i) in thinned.iter().zip(&indices) {
            let mut sample = sample.clone();
            let mut stored = samples[*i].clone();
            sample.as_object_mut().unwrap().remove("plan");
            stored.as_object_mut().unwrap().remove("plan");
            assert_eq!(sample, stored, "sample {i}");
        }
        // The live stream thins the same way.
        let events = SseReader::new(
            app.client
                .get(app.url(&format!("{path}?every={every}")))
                .header("accept", "text/event-stream")
                .send()
                .await
                .unwrap(),
        )
        .collect()
        .await;
        let streamed: Vec<Value> = events
            .iter()
            .filter(|e| e.event == "sample")
            .map(|e| serde_json::from_str(&e.data).unwrap())
            .collect();
        assert_eq!(&streamed, thinned, "every={every} over SSE");
    }
    app.stop().await;
}

#[tokio::test]
async fn without_a_planner_nothing_new_appears_in_episodes_samples_or_metrics() {
    let app = spawn_app().await;
    let plain = app
        .submit_episode(json!({"scenario_id": "u", "seed": 3, "max_steps": 3000}))
        .await;
    let none = app
        .submit_episode(json!({"scenario_id": "u", "seed": 3, "max_steps": 3000,
            "planner": {"kind": "none"}}))
        .await;
    let a = app.wait_finished(&format!("/v1/episodes/{plain}")).await;
    let b = app.wait_finished(&format!("/v1/episodes/{none}")).await;
    for e in [&a, &b] {
        assert!(e.get("planner").is_none(), "{e}");
        assert!(e["metrics"].get("replans").is_none(), "{e}");
        assert!(e["metrics"].get("path_efficiency").is_none(), "{e}");
    }
    assert_eq!(a["metrics"], b["metrics"]);
    // NDJSON is the samples alone: byte for byte. The JSON body also names
    // its episode: the same once the ids are swapped.
    let body = |id: String, accept: &'static str| {
        let request = app
            .client
            .get(app.url(&format!("/v1/episodes/{id}/trajectory")))
            .header("accept", accept);
        async move {
            let response = request.send().await.unwrap();
            assert_eq!(response.status(), 200);
            response.bytes().await.unwrap()
        }
    };
    let ta = body(plain.clone(), "application/x-ndjson").await;
    let tb = body(none.clone(), "application/x-ndjson").await;
    assert_eq!(
        ta, tb,
        "{{\"kind\":\"none\"}} is the default, byte for byte"
    );
    let ja = body(plain.clone(), "application/json").await;
    let jb = body(none.clone(), "application/json").await;
    let jb = String::from_utf8(jb.to_vec())
        .unwrap()
        .replace(&none, &plain);
    assert_eq!(String::from_utf8(ja.to_vec()).unwrap(), jb);
    let text = String::from_utf8(ta.to_vec()).unwrap();
    assert!(!text.contains("waypoint") && !text.contains("\"plan"));
    app.stop().await;
}

#[tokio::test]
async fn bad_planners_and_known_worlds_are_422_problems_with_pointers() {
    let app = spawn_app().await;
    let cases = [
        (
            json!({"scenario_id": "u", "planner": {"kind": "global", "lookahead": 0}}),
            "/planner/lookahead",
        ),
        (
            json!({"scenario_id": "u", "planner": {"kind": "global", "clearance": 2.5}}),
            "/planner/clearance",
        ),
        (
            json!({"scenario_id": "u", "planner": {"kind": "global", "lookahed": 1}}),
            "/planner",
        ),
        (
            json!({"scenario_id": "u", "planner": {"kind": "astar"}}),
            "/planner",
        ),
        // serde would read a number as a variant's index (schemathesis found it).
        (
            json!({"scenario_id": "u", "planner": {"kind": 0}}),
            "/planner/kind",
        ),
        (
            json!({"scenario_id": "u", "controller": {"kind": 1}}),
            "/controller/kind",
        ),
        (
            json!({"scenario": {
                "world": {"obstacles": []},
                "known_world": {"grid": {"cell": 0.5, "origin": [0, 0], "rows": ["..x"]}},
                "start": {"x": -1, "y": -1, "theta": 0}, "goal": {"x": -3, "y": -3}}}),
            "/scenario/known_world/grid/rows/0",
        ),
    ];
    for (body, pointer) in cases {
        let problem = assert_problem(app.post_json("/v1/episodes", &body).await, 422).await;
        let at = problem["errors"][0]["pointer"].as_str().unwrap_or_default();
        assert!(at.starts_with(pointer), "{body}: {problem}");
    }
    let comparison = json!({
        "scenario_ids": ["u"], "controllers": [{"kind": "genetic_fuzzy"}],
        "planner": {"kind": "global", "deviation": 0}
    });
    let problem = assert_problem(app.post_json("/v1/comparisons", &comparison).await, 422).await;
    assert_eq!(
        problem["errors"][0]["pointer"], "/planner/deviation",
        "{problem}"
    );
    let mut tuning = small_tuning(1);
    tuning["planner"] = json!({"kind": "global", "stall_time": 0.5});
    let problem = assert_problem(app.post_json("/v1/tuning-jobs", &tuning).await, 422).await;
    assert_eq!(
        problem["errors"][0]["pointer"], "/planner/stall_time",
        "{problem}"
    );
    app.stop().await;
}

#[tokio::test]
async fn a_comparison_with_a_global_planner_runs_every_cell_with_it() {
    let app = spawn_app().await;
    let body = json!({
        "scenario_ids": ["u"],
        "controllers": [{"kind": "genetic_fuzzy"}],
        "seeds": [1],
        "max_steps": 8000,
        "planner": {"kind": "global"}
    });
    let response = app.post_json("/v1/comparisons", &body).await;
    assert_eq!(response.status(), 202);
    let id = response.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let done = app.wait_finished(&format!("/v1/comparisons/{id}")).await;
    assert_eq!(done["status"], "completed", "{done}");
    assert_eq!(done["planner"]["kind"], "global");
    assert_eq!(done["results"][0]["success_rate"], 1.0, "{done}");
    app.stop().await;
}
