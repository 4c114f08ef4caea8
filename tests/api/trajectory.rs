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
    let app = spawn_app().await;
    let id = app
        .submit_episode(json!({"scenario_id": "snail", "seed": 5, "max_steps": 6000}))
        .await;
    let path = format!("/v1/episodes/{id}/trajectory");
    let live = SseReader::new(get_with_accept(&app, &path, "text/event-stream").await)
        .collect()
        .await;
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
    let (id, _) = completed_episode(&app).await;
    let response = app.get(&format!("/v1/episodes/{id}/plot.svg")).await;
    assert_eq!(response.status(), 200);
    assert_eq!(response.headers()["content-type"], "image/svg+xml");
    let svg = response.text().await.unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("reached_goal") || svg.contains(':'));
    app.stop().await;
}
