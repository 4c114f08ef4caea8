//! The session's WebSocket (`GET /v1/sessions/{id}/ws`): JSON text
//! messages in lock step, one answer per message, and the close codes that
//! say why a socket ended (`docs/SESSIONS.md` has the schema).

use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::Response;
use serde::Serialize;

use super::{BatchAnswer, StepAnswer, open_of, run};
use crate::api::AppState;
use crate::api::auth::Caller;
use crate::api::error::{ApiError, Problem};
use crate::sessions::{Batch, Command, Entry, OpenSession};

/// The largest WebSocket message a client may send (a full batch of
/// commands fits many times over); larger closes the socket with 1009.
pub const MAX_WS_MESSAGE: usize = 64 * 1024;

/// The largest message the WebSocket layer reads at all: up to it, one over
/// [`MAX_WS_MESSAGE`] is read and answered with a 1009 close frame; beyond
/// it the frame is refused before it is read and the connection dropped
/// (no close frame can follow a frame cut off mid-way).
const MAX_WS_READ: usize = 16 * MAX_WS_MESSAGE;

/// WebSocket close code: the session ended elsewhere (deleted, expired, or
/// stored by another request) or was not open.
pub const CLOSE_ENDED: u16 = 4000;
/// WebSocket close code: no message for the idle period; the session expired.
pub const CLOSE_IDLE: u16 = 4001;
/// WebSocket close code: storing the session failed (a server error).
pub const CLOSE_STORE_FAILED: u16 = 4500;

/// The session's WebSocket: JSON text messages in lock step, one answer per
/// message (`docs/SESSIONS.md` has the schema). A client message is a
/// command `{"v", "omega"}` or a batch `{"commands": [...]}`; the answer is
/// `{"observation", "episode_id"?}`, `{"observations", "episode_id"?}` or
/// `{"error": problem}` (the session stays usable after an error). Close
/// codes: 1000 the episode ended (the reason names the episode), 1001 the
/// server is stopping, 1003 a binary frame, 1009 a message over 64 KiB,
/// 4000 the session ended elsewhere, 4001 no message for the idle period
/// (the session expired), 4500 storing the episode failed. One WebSocket
/// per session at a time (409).
#[utoipa::path(
    get, path = "/v1/sessions/{id}/ws", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol (see docs/SESSIONS.md for the messages)"),
        (status = 400, description = "Not a WebSocket upgrade request", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has ended, or another WebSocket is attached", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn session_ws(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    upgrade: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let entry = open_of(&state, &caller, &id)?;
    let upgrade = upgrade.map_err(|e| {
        ApiError::bad_request(format!(
            "GET /v1/sessions/{{id}}/ws needs a WebSocket upgrade: {e}"
        ))
    })?;
    if entry.attached.swap(true, Ordering::AcqRel) {
        return Err(ApiError::conflict(format!(
            "session {id} already has a WebSocket attached; close it first"
        )));
    }
    let guard = Attached(Arc::clone(&entry));
    Ok(upgrade
        .max_message_size(MAX_WS_READ)
        .on_upgrade(move |socket| async move {
            serve_socket(state, id, guard, socket).await;
        }))
}

/// Detaches the WebSocket when dropped.
struct Attached(Arc<OpenSession>);

impl Drop for Attached {
    fn drop(&mut self) {
        self.0.attached.store(false, Ordering::Release);
    }
}

/// A WebSocket error message: `{"error": problem}`.
#[derive(Serialize)]
struct ErrorMessage {
    error: Problem,
}

fn error_message(error: &ApiError, instance: &str) -> String {
    let mut problem = error.problem();
    problem.instance = Some(instance.to_owned());
    serde_json::to_string(&ErrorMessage { error: problem }).unwrap_or_default()
}

async fn close(socket: &mut WebSocket, code: u16, reason: String) {
    // A reason is at most 123 bytes.
    let mut reason = reason;
    while reason.len() > 123 {
        reason.pop();
    }
    let _ = socket
        .send(Message::Close(Some(CloseFrame {
            code,
            reason: reason.into(),
        })))
        .await;
}

/// What one client message was.
enum Request {
    One(Command),
    Many(Batch),
}

fn parse_message(text: &str, max_batch: usize) -> Result<Request, ApiError> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| ApiError::bad_request(format!("the message is not JSON: {e}")))?;
    if value.get("commands").is_some() {
        let batch: Batch = crate::validation::from_json_value(value).map_err(ApiError::invalid)?;
        batch.validate(max_batch).map_err(ApiError::invalid)?;
        Ok(Request::Many(batch))
    } else {
        let command: Command =
            crate::validation::from_json_value(value).map_err(ApiError::invalid)?;
        command.validate("").map_err(ApiError::invalid)?;
        Ok(Request::One(command))
    }
}

async fn serve_socket(state: AppState, id: String, attached: Attached, mut socket: WebSocket) {
    let entry = Arc::clone(&attached.0);
    let limits = state.sessions.limits().clone();
    let instance = format!("/v1/sessions/{id}/ws");
    loop {
        let received = tokio::select! {
            r = tokio::time::timeout(limits.idle, socket.recv()) => r,
            () = state.shutdown.cancelled() => {
                close(&mut socket, 1001, "the server is stopping".into()).await;
                break;
            }
        };
        let text = match received {
            Err(_idle) => {
                let why = format!(
                    "the session expired: no command for {} s",
                    limits.idle.as_secs_f64()
                );
                let stored = {
                    let mut session = entry.session.lock().await;
                    crate::sessions::end(
                        &state.sessions,
                        &state.store,
                        &entry,
                        &mut session,
                        Some(&why),
                    )
                    .await
                };
                let reason = match (stored, state.sessions.get(&id)) {
                    (_, Some(Entry::Ended { episode_id, .. })) => {
                        format!("idle; expired as episode {episode_id}")
                    }
                    _ => "idle; the session expired".to_owned(),
                };
                close(&mut socket, CLOSE_IDLE, reason).await;
                break;
            }
            Ok(None | Some(Err(_))) => break,
            Ok(Some(Ok(Message::Text(text)))) if text.len() > MAX_WS_MESSAGE => {
                let why = format!("a message over {} KiB", MAX_WS_MESSAGE / 1024);
                close(&mut socket, 1009, why).await;
                break;
            }
            Ok(Some(Ok(Message::Text(text)))) => text,
            Ok(Some(Ok(Message::Binary(_)))) => {
                let e = ApiError::bad_request("binary messages are not understood; send JSON text");
                let _ = socket
                    .send(Message::Text(error_message(&e, &instance).into()))
                    .await;
                close(
                    &mut socket,
                    1003,
                    "binary messages are not understood".into(),
                )
                .await;
                break;
            }
            Ok(Some(Ok(Message::Close(_)))) => break,
            Ok(Some(Ok(_))) => continue, // ping, pong
        };
        let request = match parse_message(text.as_str(), limits.max_batch) {
            Ok(r) => r,
            Err(e) => {
                if socket
                    .send(Message::Text(error_message(&e, &instance).into()))
                    .await
                    .is_err()
                {
                    break;
                }
                continue;
            }
        };
        let commands = match &request {
            Request::One(c) => std::slice::from_ref(c),
            Request::Many(b) => b.commands.as_slice(),
        };
        let (observations, episode_id) = match run(&state, &entry, &id, commands).await {
            Ok(done) => done,
            Err(e) => {
                let _ = socket
                    .send(Message::Text(error_message(&e, &instance).into()))
                    .await;
                if e.status() == StatusCode::CONFLICT || e.status() == StatusCode::NOT_FOUND {
                    close(&mut socket, CLOSE_ENDED, "the session has ended".into()).await;
                } else {
                    close(
                        &mut socket,
                        CLOSE_STORE_FAILED,
                        "storing the episode failed".into(),
                    )
                    .await;
                }
                break;
            }
        };
        let over = observations.last().and_then(|o| o.outcome);
        let answer = match request {
            Request::One(_) => serde_json::to_string(&StepAnswer {
                observation: observations
                    .into_iter()
                    .next_back()
                    .expect("one observation"),
                episode_id: episode_id.clone(),
            }),
            Request::Many(_) => serde_json::to_string(&BatchAnswer {
                observations,
                episode_id: episode_id.clone(),
            }),
        }
        .unwrap_or_default();
        if socket.send(Message::Text(answer.into())).await.is_err() {
            break;
        }
        if let Some(outcome) = over {
            let reason = match &episode_id {
                Some(e) => format!("{}; episode {e}", outcome.as_str()),
                None => outcome.as_str().to_owned(),
            };
            close(&mut socket, 1000, reason).await;
            break;
        }
    }
    drop(attached);
}
