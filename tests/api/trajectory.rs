use serde_json::{Value, json};

use crate::helpers::*;

async fn completed_episode(app: &TestApp) -> (String, Value) {
    let id = app
        .submit_episode(json!({"scenario_id": "u", "seed": 3, "max_steps": 3000}))
        .await;
    let episode = app.wait_finished(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed");
    (id, episode)
}

async fn get_with_accept(app: &TestApp, path: &str, accept: &str) -> reqwest::Response {
    app.client
        .get(app.url(path))
        .header("accept", accept)
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn json_ndjson_and_sse_carry_the_same_samples() {
    let app = spawn_app().await;
    let (id, episode) = completed_episode(&app).await;
    let path = format!("/v1/episodes/{id}/trajectory");

    let json_body: Value = get_with_accept(&app, &path, "application/json")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(json_body["episode_id"], id.as_str());
    let samples = json_body["samples"].as_array().unwrap().clone();
    assert_eq!(samples.len() as u64, episode["samples"].as_u64().unwrap());
    assert!(samples.len() > 256, "spans several stored chunks");
    assert_eq!(samples[0]["t"], 0.0);
    assert!(samples[0]["ranges"].is_array() && samples[0]["mode"].is_string());

    let default: Value = app.get(&path).await.json().await.unwrap();
    assert_eq!(default["samples"], json_body["samples"]);

    let ndjson = get_with_accept(&app, &path, "application/x-ndjson").await;
    assert_eq!(ndjson.headers()["content-type"], "application/x-ndjson");
    let text = ndjson.text().await.unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(lines, samples);

    let events = SseReader::new(get_with_accept(&app, &path, "text/event-stream").await)
        .collect()
        .await;
    let (end, sample_events) = events.split_last().unwrap();
    assert_eq!(sample_events.len(), samples.len());
    for (i, (event, sample)) in sample_events.iter().zip(&samples).enumerate() {
        assert_eq!(event.event, "sample");
        assert_eq!(event.id.as_deref(), Some(i.to_string().as_str()));
        assert_eq!(&serde_json::from_str::<Value>(&event.data).unwrap(), sample);
    }
    assert_eq!(end.event, "end");
    let end: Value = serde_json::from_str(&end.data).unwrap();
    assert_eq!(end["outcome"], episode["outcome"]);
    assert_eq!(end["metrics"], episode["metrics"]);
    app.stop().await;
}

#[tokio::test]
async fn an_sse_stream_opened_before_the_episode_runs_follows_it_live_to_its_end_event() {
    // No worker until the stream is open: every event it carries is live.
    let app = spawn_app_without_workers().await;
    let id = app
        .submit_episode(json!({"scenario_id": "snail", "seed": 5, "max_steps": 6000}))
        .await;
    let path = format!("/v1/episodes/{id}/trajectory");
    let stream = get_with_accept(&app, &path, "text/event-stream").await;
    assert_queued(&app, &format!("/v1/episodes/{id}")).await;
    let workers = app.start_workers().await;
    let live = SseReader::new(stream).collect().await;
    stop_workers(workers).await;
    assert_eq!(live.last().unwrap().event, "end");
    let episode = app.get_json(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode["status"], "completed");
    let stored: Value = app.get(&path).await.json().await.unwrap();
    let streamed: Vec<Value> = live[..live.len() - 1]
        .iter()
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect();
    assert_eq!(&streamed, stored["samples"].as_array().unwrap());
    app.stop().await;
}

#[tokio::test]
async fn last_event_id_resumes_the_sample_stream_after_that_sample() {
    let app = spawn_app().await;
    let (id, episode) = completed_episode(&app).await;
    let response = app
        .client
        .get(app.url(&format!("/v1/episodes/{id}/trajectory")))
        .header("accept", "text/event-stream")
        .header("last-event-id", "299")
        .send()
        .await
        .unwrap();
    let events = SseReader::new(response).collect().await;
    assert_eq!(events[0].id.as_deref(), Some("300"));
    let total = episode["samples"].as_u64().unwrap() as usize;
    assert_eq!(events.len(), total - 300 + 1);
    app.stop().await;
}

#[tokio::test]
async fn an_unsupported_accept_is_a_406_problem() {
    let app = spawn_app().await;
    let (id, _) = completed_episode(&app).await;
    let r = get_with_accept(&app, &format!("/v1/episodes/{id}/trajectory"), "text/csv").await;
    assert_problem(r, 406).await;
    app.stop().await;
}

#[tokio::test]
async fn the_plot_is_an_svg_picture_of_the_episode() {
    let app = spawn_app().await;
    let (id, episode) = completed_episode(&app).await;
    let response = app.get(&format!("/v1/episodes/{id}/plot.svg")).await;
    assert_eq!(response.status(), 200);
    assert_eq!(response.headers()["content-type"], "image/svg+xml");
    let svg = response.text().await.unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // The title is the caption: the scenario, the outcome, the metrics the
    // episode reports.
    let m = &episode["metrics"];
    let title = format!(
        "<title>u: reached_goal — {:.0} s · {:.2} m · ",
        m["time_s"].as_f64().unwrap(),
        m["path_length_m"].as_f64().unwrap()
    );
    assert!(
        svg.contains(&title),
        "no {title:?} in {}",
        svg.chars().take(400).collect::<String>()
    );
    let virtual_episodes = m["virtual_episodes"].as_u64().unwrap();
    assert!(virtual_episodes >= 1, "the U needs a virtual target");
    assert!(svg.contains(&format!(" · {virtual_episodes} virtual</title>")));
    // The path is drawn as one polyline per run of samples in one mode
    // (real, virtual, real, …), each ending on the first sample of the next
    // run; a last run of a single sample has nothing left to draw.
    let trajectory = app
        .get_json(&format!("/v1/episodes/{id}/trajectory?fields=mode"))
        .await;
    let modes: Vec<&str> = trajectory["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["mode"].as_str().unwrap())
        .collect();
    let mut runs = 1 + modes.windows(2).filter(|w| w[0] != w[1]).count();
    if modes.len() >= 2 && modes[modes.len() - 1] != modes[modes.len() - 2] {
        runs -= 1;
    }
    assert!(runs >= 2 * virtual_episodes as usize, "{runs} runs");
    assert_eq!(svg.matches("<polyline ").count(), runs);
    app.stop().await;
}

/// `sample` restricted to `fields`, in the sample's own order.
fn project(sample: &Value, fields: &[&str]) -> Value {
    let object = sample.as_object().unwrap();
    Value::Object(
        object
            .iter()
            .filter(|(k, _)| fields.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    )
}

/// The indices `every` keeps out of `total`: 0, N, 2N, … and the last.
fn thinned(total: usize, every: usize) -> Vec<usize> {
    let mut kept: Vec<usize> = (0..total).step_by(every).collect();
    if kept.last() != Some(&(total - 1)) {
        kept.push(total - 1);
    }
    kept
}

#[tokio::test]
async fn fields_and_every_thin_json_ndjson_and_sse_alike_keeping_the_last_sample() {
    let app = spawn_app().await;
    let (id, _) = completed_episode(&app).await;
    let path = format!("/v1/episodes/{id}/trajectory");
    let full: Value = app.get(&path).await.json().await.unwrap();
    let samples = full["samples"].as_array().unwrap();
    let fields = ["t", "x", "theta"];
    let kept = thinned(samples.len(), 100);
    assert_ne!(
        (samples.len() - 1) % 100,
        0,
        "the last sample is not a multiple"
    );
    let expected: Vec<Value> = kept
        .iter()
        .map(|&i| project(&samples[i], &fields))
        .collect();
    // Asked in another order: the samples keep their own.
    let query = format!("{path}?fields=theta,x,t&every=100");

    let json = get_with_accept(&app, &query, "application/json").await;
    assert_eq!(json.status(), 200);
    let text = json.text().await.unwrap();
    let body: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(body["episode_id"], id.as_str());
    assert_eq!(body["status"], "completed");
    assert_eq!(body["samples"].as_array().unwrap(), &expected);
    assert!(
        text.contains(r#"{"t":0.0,"x":0.0,"theta":"#),
        "{}",
        &text[..200]
    );

    let ndjson = get_with_accept(&app, &query, "application/x-ndjson")
        .await
        .text()
        .await
        .unwrap();
    let lines: Vec<Value> = ndjson
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines, expected);

    let events = SseReader::new(get_with_accept(&app, &query, "text/event-stream").await)
        .collect()
        .await;
    let (end, sample_events) = events.split_last().unwrap();
    assert_eq!(end.event, "end");
    let ids: Vec<String> = sample_events
        .iter()
        .map(|e| e.id.clone().unwrap())
        .collect();
    let kept_ids: Vec<String> = kept.iter().map(|i| i.to_string()).collect();
    assert_eq!(ids, kept_ids, "SSE ids are the original sample indices");
    let data: Vec<Value> = sample_events
        .iter()
        .map(|e| serde_json::from_str(&e.data).unwrap())
        .collect();
    assert_eq!(data, expected);

    // `fields` alone, `every` alone.
    let only_t: Value = app
        .get(&format!("{path}?fields=t"))
        .await
        .json()
        .await
        .unwrap();
    let ts: Vec<Value> = samples.iter().map(|s| project(s, &["t"])).collect();
    assert_eq!(only_t["samples"].as_array().unwrap(), &ts);
    let every_7: Value = app
        .get(&format!("{path}?every=7"))
        .await
        .json()
        .await
        .unwrap();
    let whole: Vec<Value> = thinned(samples.len(), 7)
        .iter()
        .map(|&i| samples[i].clone())
        .collect();
    assert_eq!(every_7["samples"].as_array().unwrap(), &whole);
    app.stop().await;
}

#[tokio::test]
async fn every_field_and_every_1_are_the_default_body_byte_for_byte() {
    let app = spawn_app().await;
    let (id, _) = completed_episode(&app).await;
    let path = format!("/v1/episodes/{id}/trajectory");
    let all =
        "t,x,y,theta,v,omega,ranges,grades,mode,sense,delta,turn_sum,target_angle,steer,clearance";
    for accept in ["application/json", "application/x-ndjson"] {
        let default = get_with_accept(&app, &path, accept)
            .await
            .bytes()
            .await
            .unwrap();
        let explicit = get_with_accept(&app, &format!("{path}?fields={all}&every=1"), accept)
            .await
            .bytes()
            .await
            .unwrap();
        assert_eq!(default, explicit, "{accept}");
    }
    app.stop().await;
}

#[tokio::test]
async fn last_event_id_resumes_a_thinned_stream_at_the_next_kept_index() {
    let app = spawn_app().await;
    let (id, episode) = completed_episode(&app).await;
    let total = episode["samples"].as_u64().unwrap() as usize;
    let path = format!("/v1/episodes/{id}/trajectory?every=100&fields=x");
    let resume = |after: String| {
        let request = app
            .client
            .get(app.url(&path))
            .header("accept", "text/event-stream")
            .header("last-event-id", after);
        async move {
            SseReader::new(request.send().await.unwrap())
                .collect()
                .await
        }
    };
    let events = resume("250".into()).await;
    let ids: Vec<Option<String>> = events.iter().map(|e| e.id.clone()).collect();
    let mut expected: Vec<Option<String>> = thinned(total, 100)
        .into_iter()
        .filter(|&i| i > 250)
        .map(|i| Some(i.to_string()))
        .collect();
    expected.push(None); // `end`
    assert_eq!(ids, expected);
    // After the last sample, only `end` is left.
    let events = resume((total - 1).to_string()).await;
    assert_eq!(events.len(), 1);
    assert_eq!(events[0].event, "end");
    app.stop().await;
}

#[tokio::test]
async fn bad_fields_or_every_is_a_400_problem_naming_the_parameter() {
    let app = spawn_app().await;
    let (id, _) = completed_episode(&app).await;
    for (query, parameter) in [
        ("fields=t,speed", "fields"),
        ("fields=", "fields"),
        ("fields=t,,x", "fields"),
        ("every=0", "every"),
        ("every=-3", "every"),
        ("every=ten", "every"),
        ("every=1000001", "every"),
        ("every=", "every"),
    ] {
        for accept in [
            "application/json",
            "application/x-ndjson",
            "text/event-stream",
        ] {
            let r = get_with_accept(
                &app,
                &format!("/v1/episodes/{id}/trajectory?{query}"),
                accept,
            )
            .await;
            let problem = assert_problem(r, 400).await;
            assert_eq!(problem["errors"][0]["parameter"], parameter, "{query}");
        }
    }
    let r = app
        .get(&format!("/v1/episodes/{id}/trajectory?every=1000000"))
        .await;
    assert_eq!(r.status(), 200, "the documented maximum is accepted");
    app.stop().await;
}
