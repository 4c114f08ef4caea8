//! `POST /v1/episode-tables`: stored episodes tabulated beside each other,
//! a session's (an external controller's) and the built-ins' alike.

use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::invalid;
use crate::api::AppState;
use crate::api::auth::Caller;
use crate::api::error::{ApiError, Json, Problem};
use crate::scenario::ScenarioSpec;

/// A table of stored episodes.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TableRequest {
    /// 1 to 2000 distinct ids of completed episodes (built-in or external).
    #[schema(min_items = 1, max_items = 2000)]
    pub episode_ids: Vec<String>,
}

/// The table.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EpisodeTable {
    /// One row per (controller, scenario), in the order they first appear
    /// among the ids; the columns of a comparison's `results`.
    pub rows: Vec<crate::compare::ComparisonRow>,
    /// The rows as Markdown (a per-controller summary, then one line per row).
    pub markdown: String,
}

/// The largest table.
const MAX_TABLE_EPISODES: usize = 2000;

/// Tabulate stored episodes beside each other: external controllers'
/// (sessions) and built-ins' alike.
///
/// Groups the episodes by controller — `external:<name>` for a session's,
/// the `controller_id` or the kind for a built-in's — and by scenario (the
/// same scenario document; labelled by its `scenario_id`, else its name,
/// else `inline`), and aggregates each group exactly as a comparison's cells
/// (success rate, failures by outcome, means over the successful runs, path
/// efficiency against the shortest path, smallest clearance, mean score).
/// To put your controller beside the navigator: run the navigator with
/// `POST /v1/comparisons` or `POST /v1/episodes` on the same scenarios and
/// seeds as your sessions, then table all of their episodes. Only completed
/// episodes (422 for others, at their pointer); 1–2000 ids.
#[utoipa::path(
    post, path = "/v1/episode-tables", tag = "episodes",
    request_body = TableRequest,
    responses(
        (status = 200, description = "The table", body = EpisodeTable),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "An unknown episode id", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "No ids, too many, a repeated id, or an episode not completed", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn episode_table(
    State(state): State<AppState>,
    caller: Caller,
    Json(request): Json<TableRequest>,
) -> Result<Json<EpisodeTable>, ApiError> {
    let ids = &request.episode_ids;
    if ids.is_empty() || ids.len() > MAX_TABLE_EPISODES {
        return Err(invalid(
            "/episode_ids",
            format!(
                "give 1 to {MAX_TABLE_EPISODES} episode ids, got {}",
                ids.len()
            ),
        ));
    }
    let mut seen = std::collections::HashSet::new();
    // (controller label, scenario document) → cell index.
    let mut index: std::collections::HashMap<(String, String), usize> = Default::default();
    let mut cells: Vec<(String, String, ScenarioSpec, Vec<crate::sim::EpisodeReport>)> = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        let pointer = format!("/episode_ids/{i}");
        if !seen.insert(id.as_str()) {
            return Err(invalid(&pointer, format!("episode {id} is listed twice")));
        }
        let job = match crate::api::episodes::find_job(&state, &caller, id).await {
            Ok(job) => job,
            Err(e) if e.status() == StatusCode::NOT_FOUND => {
                return Err(ApiError::unknown_reference("episode", id, &pointer));
            }
            Err(e) => return Err(e),
        };
        if job.status != crate::store::JobStatus::Completed {
            return Err(invalid(
                &pointer,
                format!(
                    "episode {id} is {}: only completed episodes enter a table",
                    job.status.as_str()
                ),
            ));
        }
        let payload: crate::jobs::EpisodePayload = serde_json::from_value(job.payload.clone())
            .map_err(|e| ApiError::internal(format!("episode {id} payload: {e}")))?;
        let result: crate::jobs::EpisodeResult = job
            .result
            .clone()
            .map(serde_json::from_value)
            .transpose()
            .map_err(|e| ApiError::internal(format!("episode {id} result: {e}")))?
            .ok_or_else(|| ApiError::internal(format!("episode {id} has no result")))?;
        let controller = match payload.controller.kind {
            crate::nav::ControllerKind::External => format!(
                "external:{}",
                payload.controller.external_name().unwrap_or("external")
            ),
            kind => payload
                .controller_id
                .clone()
                .unwrap_or_else(|| kind.as_str().to_owned()),
        };
        let document = serde_json::to_string(&payload.scenario).map_err(ApiError::internal)?;
        let label = payload
            .scenario_id
            .clone()
            .or_else(|| payload.scenario.name.clone())
            .unwrap_or_else(|| "inline".to_owned());
        let report = crate::sim::EpisodeReport {
            outcome: result.outcome,
            metrics: result.metrics,
        };
        let at = *index
            .entry((controller.clone(), document))
            .or_insert_with(|| {
                cells.push((controller, label, payload.scenario.clone(), Vec::new()));
                cells.len() - 1
            });
        cells[at].3.push(report);
    }
    // Shortest paths are A* searches: off the async threads.
    let rows = tokio::task::spawn_blocking(move || -> Result<Vec<_>, String> {
        let built: Vec<crate::scenario::Scenario> = cells
            .iter()
            .map(|(_, _, spec, _)| spec.build().map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?;
        let table: Vec<(
            String,
            String,
            &crate::scenario::Scenario,
            Vec<crate::sim::EpisodeReport>,
        )> = cells
            .into_iter()
            .zip(&built)
            .map(|((c, l, _, runs), s)| (c, l, s, runs))
            .collect();
        Ok(crate::compare::table(&table))
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::internal)?;
    let markdown = crate::compare::markdown(&rows);
    Ok(Json(EpisodeTable { rows, markdown }))
}
