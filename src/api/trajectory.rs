//! An episode's trajectory in three formats, chosen by `Accept`, and its
//! picture.
//!
//! The store holds the trajectory as NDJSON chunks of
//! [`CHUNK_SAMPLES`](crate::jobs::CHUNK_SAMPLES) samples, so the NDJSON
//! answer is the chunks as they are, the JSON answer wraps them in an array,
//! and the SSE answer sends one `sample` event per line — each streamed from
//! the store chunk by chunk, never built whole in memory. SSE follows a
//! running episode live (woken by the hub) and ends with an `end` event;
//! `Last-Event-ID` (the index of the last sample seen) resumes it.

use std::convert::Infallible;

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::json;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::episodes::{find_job, from_job};
use super::error::{ApiError, Problem};
use crate::jobs::{CHUNK_SAMPLES, EpisodePayload, Hub};
use crate::sim::Sample;
use crate::store::{Chunk, MAX_CHUNKS_PER_READ};

/// `application/x-ndjson`: one JSON object per line.
pub const NDJSON: &str = "application/x-ndjson";

/// The JSON form of a trajectory.
#[derive(Debug, Serialize, ToSchema)]
pub struct Trajectory {
    /// The episode.
    pub episode_id: String,
    /// Its status when the answer started.
    pub status: super::Status,
    /// One sample per control cycle, in order (so far, while it runs).
    pub samples: Vec<Sample>,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(get_trajectory))
        .routes(routes!(get_plot))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Json,
    Ndjson,
    EventStream,
}

/// The first supported media range of `Accept`, in the client's order and
/// skipping `q=0`; JSON when absent or a wildcard.
fn negotiate(headers: &HeaderMap) -> Result<Format, ApiError> {
    let Some(accept) = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()) else {
        return Ok(Format::Json);
    };
    for range in accept.split(',') {
        let mut parts = range.split(';');
        let mime = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let refused = parts.any(|p| {
            let p = p.trim().replace(' ', "");
            p == "q=0" || p == "q=0.0" || p == "q=0.00" || p == "q=0.000"
        });
        if refused {
            continue;
        }
        match mime.as_str() {
            "application/json" | "application/*" | "*/*" => return Ok(Format::Json),
            "application/x-ndjson" | "application/jsonl" => return Ok(Format::Ndjson),
            "text/event-stream" => return Ok(Format::EventStream),
            _ => {}
        }
    }
    Err(ApiError::not_acceptable(
        "the trajectory is served as application/json, application/x-ndjson or text/event-stream",
    ))
}

/// An episode's trajectory.
///
/// By `Accept`: `application/json` (default) → `{"episode_id", "status",
/// "samples": [...]}`; `application/x-ndjson` → one sample per line;
/// `text/event-stream` → one `sample` event per sample (its `id` is the
/// sample's index), live while the episode runs, then one `end` event with
/// `{"status", "outcome", "metrics"}`. JSON and NDJSON hold the samples
/// stored so far. SSE honours `Last-Event-ID` and sends keep-alive comments.
#[utoipa::path(
    get, path = "/v1/episodes/{id}/trajectory", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 200, description = "The trajectory", content(
            (Trajectory = "application/json"),
            (String = "application/x-ndjson"),
            (String = "text/event-stream"),
        )),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
        (status = 406, description = "No supported format in Accept", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_trajectory(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(&headers)?;
    let job = find_job(&state, &id).await?;
    match format {
        Format::EventStream => {
            let after = super::job_views::last_event_id::<u64>(&headers);
            let start = after.map_or(0, |n| n + 1);
            let (tx, rx) = mpsc::channel(64);
            tokio::spawn(stream_events(state, id, start, tx));
            Ok(Sse::new(ReceiverStream::new(rx))
                .keep_alive(KeepAlive::default())
                .into_response())
        }
        Format::Ndjson | Format::Json => {
            let (tx, rx) = mpsc::channel::<Result<Bytes, Infallible>>(8);
            let status = super::Status::from(job.status);
            tokio::spawn(stream_body(state, id, format, status, tx));
            let content_type = if format == Format::Ndjson {
                NDJSON
            } else {
                "application/json"
            };
            let mut response = Body::from_stream(ReceiverStream::new(rx)).into_response();
            response
                .headers_mut()
                .insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
            Ok(response)
        }
    }
}

/// Reads every stored chunk from `from_seq` on, a batch at a time.
async fn chunks_from(state: &AppState, id: &str, from_seq: i64) -> Result<Vec<Chunk>, ()> {
    state
        .store
        .trajectory_chunks(id, from_seq, MAX_CHUNKS_PER_READ)
        .await
        .map_err(|e| tracing::error!(job_id = %id, error = %e, "reading chunks failed"))
}

async fn stream_body(
    state: AppState,
    id: String,
    format: Format,
    status: super::Status,
    tx: mpsc::Sender<Result<Bytes, Infallible>>,
) {
    let send = |bytes: Vec<u8>| {
        let tx = tx.clone();
        async move { tx.send(Ok(Bytes::from(bytes))).await.is_ok() }
    };
    if format == Format::Json {
        let head = json!({ "episode_id": id, "status": status }).to_string();
        // `{"episode_id":…,"status":…` + `,"samples":[` … `]}`
        let open = format!("{},\"samples\":[", &head[..head.len() - 1]);
        if !send(open.into_bytes()).await {
            return;
        }
    }
    let mut seq = 0i64;
    let mut first = true;
    loop {
        let Ok(chunks) = chunks_from(&state, &id, seq).await else {
            return; // the client sees a truncated body rather than a lie
        };
        let done = chunks.len() < MAX_CHUNKS_PER_READ as usize;
        for chunk in chunks {
            seq = chunk.seq + 1;
            let bytes = if format == Format::Json {
                let mut out = Vec::with_capacity(chunk.bytes.len() + 1);
                for line in chunk.bytes.split(|b| *b == b'\n').filter(|l| !l.is_empty()) {
                    if !first {
                        out.push(b',');
                    }
                    first = false;
                    out.extend_from_slice(line);
                }
                out
            } else {
                chunk.bytes
            };
            if !send(bytes).await {
                return;
            }
        }
        if done {
            break;
        }
    }
    if format == Format::Json {
        send(b"]}".to_vec()).await;
    }
}

async fn stream_events(
    state: AppState,
    id: String,
    mut next_sample: u64,
    tx: mpsc::Sender<Result<Event, Infallible>>,
) {
    let mut changes = state.hub.subscribe();
    loop {
        // Read the status before the chunks: a job seen finished has all of
        // its chunks stored already.
        let job = match state.store.get_job(&id).await {
            Ok(Some(job)) => job,
            _ => return,
        };
        let mut exhausted = false;
        while !exhausted {
            let from_seq = i64::try_from(next_sample / CHUNK_SAMPLES as u64).unwrap_or(i64::MAX);
            let Ok(chunks) = chunks_from(&state, &id, from_seq).await else {
                return;
            };
            exhausted = chunks.len() < MAX_CHUNKS_PER_READ as usize;
            for chunk in chunks {
                let base = u64::try_from(chunk.seq).unwrap_or(0) * CHUNK_SAMPLES as u64;
                let lines = chunk.bytes.split(|b| *b == b'\n').filter(|l| !l.is_empty());
                for (i, line) in lines.enumerate() {
                    let index = base + i as u64;
                    if index < next_sample {
                        continue;
                    }
                    let data = String::from_utf8_lossy(line);
                    let event = Event::default()
                        .event("sample")
                        .id(index.to_string())
                        .data(data);
                    if tx.send(Ok(event)).await.is_err() {
                        return;
                    }
                    next_sample = index + 1;
                }
            }
        }
        if job.status.is_terminal() {
            let end = match from_job(&job) {
                Ok(e) => json!({ "status": e.status, "outcome": e.outcome, "metrics": e.metrics }),
                Err(_) => json!({ "status": super::Status::from(job.status) }),
            };
            let _ = tx
                .send(Ok(Event::default().event("end").data(end.to_string())))
                .await;
            return;
        }
        tokio::select! {
            _ = state.shutdown.cancelled() => return,
            _ = tx.closed() => return,
            _ = Hub::wait_changed(&mut changes) => {}
        }
    }
}

/// An SVG picture of the episode: the world, the path coloured by target
/// mode, start, goal and a caption (of the samples stored so far, while it
/// runs).
#[utoipa::path(
    get, path = "/v1/episodes/{id}/plot.svg", tag = "episodes",
    params(("id" = String, Path, description = "Episode id")),
    responses(
        (status = 200, description = "The picture", content_type = "image/svg+xml", body = String),
        (status = 404, description = "No such episode", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn get_plot(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = find_job(&state, &id).await?;
    let episode = from_job(&job)?;
    let payload: EpisodePayload =
        serde_json::from_value(job.payload.clone()).map_err(ApiError::internal)?;
    let mut samples = Vec::new();
    let mut seq = 0;
    loop {
        let chunks = state
            .store
            .trajectory_chunks(&id, seq, MAX_CHUNKS_PER_READ)
            .await?;
        let done = chunks.len() < MAX_CHUNKS_PER_READ as usize;
        for chunk in chunks {
            seq = chunk.seq + 1;
            for line in chunk.bytes.split(|b| *b == b'\n').filter(|l| !l.is_empty()) {
                let sample: Sample = serde_json::from_slice(line).map_err(ApiError::internal)?;
                samples.push(sample);
            }
        }
        if done {
            break;
        }
    }
    let svg = tokio::task::spawn_blocking(move || {
        let scenario = payload.scenario.build().map_err(ApiError::internal)?;
        let metrics = episode.metrics.unwrap_or_default();
        Ok::<_, ApiError>(crate::render::render_svg(
            &payload.scenario,
            &scenario,
            &samples,
            episode.outcome,
            &metrics,
            None,
        ))
    })
    .await
    .map_err(ApiError::internal)??;
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("image/svg+xml"),
        )],
        svg,
    )
        .into_response())
}
