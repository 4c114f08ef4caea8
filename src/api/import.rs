//! `POST /v1/scenarios/import`: a benchmark map (text, Moving AI, ROS
//! map_server, BARN) and its problems turned into stored scenarios.
//!
//! The files travel inside one JSON body (text as strings, the ROS PGM as
//! base64) so the endpoint shares the [`Json`] extractor, its 8 MiB limit and
//! its problem answers with every other route. Parsing is the pure
//! [`crate::import`] code the CLI uses; it and the world build run on a
//! blocking thread. A problem that does not make a valid scenario (a start
//! too close to a wall for the body, say) is skipped and reported in
//! `skipped`, never dropped silently; the rest are stored in one transaction,
//! so an import is stored whole or not at all.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use base64::Engine;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::error::{ApiError, FieldProblem, Json, Problem};
use crate::import::{self, Format, ImportError, Problem as MapProblem, ProblemChecker};
use crate::scenario::{GoalSpec, ScenarioSpec};
use crate::validation::{FieldError, ValidationErrors};
use crate::world::WorldSpec;

/// Scenarios one import makes, at most.
pub const MAX_IMPORTED_SCENARIOS: usize = 1000;
/// Grid cells one import stores in all (cells per map × scenarios), at most:
/// each scenario carries its own copy of the grid.
pub const MAX_IMPORTED_CELLS: usize = 64 * 1024 * 1024;

/// A map format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ImportFormat {
    /// `W H cell_m`, then H rows of `.` `#` `?` (first row = top).
    Text,
    /// A Moving AI `.map` (`type octile` …); metres per cell from `cell`.
    Movingai,
    /// A ROS map_server YAML in `content`, its PGM image in `pgm_base64`.
    Ros,
    /// A BARN `barn_NNN.json` in `content`, its `barn_NNN.txt` in `barn_map`.
    Barn,
}

impl From<ImportFormat> for Format {
    fn from(f: ImportFormat) -> Format {
        match f {
            ImportFormat::Text => Format::Text,
            ImportFormat::Movingai => Format::MovingAi,
            ImportFormat::Ros => Format::Ros,
            ImportFormat::Barn => Format::Barn,
        }
    }
}

/// A start pose for a map without problems.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ImportStart {
    /// x, metres.
    #[schema(minimum = -10_000.0, maximum = 10_000.0)]
    pub x: f64,
    /// y, metres.
    #[schema(minimum = -10_000.0, maximum = 10_000.0)]
    pub y: f64,
    /// Heading, radians (default: facing the goal).
    #[serde(default)]
    #[schema(minimum = -1000.0, maximum = 1000.0)]
    pub theta: Option<f64>,
}

/// A map to import, with its problems: a `problems` file, or one `start`
/// and `goal`, or (BARN) the problem the file brings.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "content": "6 4 0.5\n######\n#....#\n#.##.#\n######\n",
    "start": {"x": 0.75, "y": 0.75},
    "goal": {"x": 2.25, "y": 1.25}
}))]
pub struct ImportRequest {
    /// The map's format; detected from `content` when omitted.
    #[serde(default)]
    pub format: Option<ImportFormat>,
    /// The map file's text (for ROS the YAML, for BARN the JSON); not empty.
    #[schema(min_length = 1)]
    pub content: String,
    /// ROS only: the PGM image (P5 or P2), base64 (standard alphabet, padded).
    #[serde(default)]
    pub pgm_base64: Option<String>,
    /// BARN only: the `barn_NNN.txt` map the JSON goes with.
    #[serde(default)]
    pub barn_map: Option<String>,
    /// Problems on the map: a Moving AI `.scen` or a converted `.scen.tsv`.
    #[serde(default)]
    pub problems: Option<String>,
    /// The map's name, for naming problems (`<name>#<i>`) and for matching a
    /// `.scen`'s map column (default `imported`).
    #[serde(default)]
    pub name: Option<String>,
    /// Moving AI only: metres per cell, 0.005–10 (default 1).
    #[serde(default)]
    #[schema(minimum = 0.005, maximum = 10.0)]
    pub cell: Option<f64>,
    /// Start of the single problem (with `goal`), metres.
    #[serde(default)]
    pub start: Option<ImportStart>,
    /// Goal of the single problem (with `start`), metres.
    #[serde(default)]
    pub goal: Option<GoalSpec>,
    /// Store the scenarios (default `true`, answered 201); `false` only
    /// converts them (answered 200).
    #[serde(default)]
    pub store: Option<bool>,
    /// Import only the first `limit` problems of `problems` (1 to 1000).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000)]
    pub limit: Option<usize>,
    /// A second map, what a global planner is told: every scenario gets it as
    /// `known_world` (the first map stays the truth). Text, Moving AI (with
    /// `cell`) or ROS (YAML here, its PGM in `known_pgm_base64`); unknown
    /// cells stay `?`, free for the planner. Not empty.
    #[serde(default)]
    #[schema(min_length = 1)]
    pub known_content: Option<String>,
    /// The known map's format (`text`, `movingai` or `ros`); detected when omitted.
    #[serde(default)]
    pub known_format: Option<ImportFormat>,
    /// ROS only: the known map's PGM image, base64.
    #[serde(default)]
    pub known_pgm_base64: Option<String>,
}

/// An imported scenario: the scenario object plus, once stored, its `id`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ImportedScenario {
    /// Its id for `scenario_id` (absent with `"store": false`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// When it was stored.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub created_at: Option<String>,
    /// The scenario itself.
    #[serde(flatten)]
    pub spec: ScenarioSpec,
}

/// A problem that did not make a valid scenario.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SkippedProblem {
    /// Its index among the problems, in file order (0-based).
    pub index: usize,
    /// Its name, e.g. `maze#17`.
    pub name: String,
    /// Why, with pointers into the scenario it would have been.
    pub errors: Vec<FieldProblem>,
}

/// What an import made.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ImportResult {
    /// The format the map was read as.
    pub format: String,
    /// The scenarios that build, in file order.
    pub scenarios: Vec<ImportedScenario>,
    /// The problems that did not.
    pub skipped: Vec<SkippedProblem>,
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(import_scenarios))
}

fn invalid(pointer: &str, message: impl Into<String>) -> ApiError {
    ApiError::invalid(ValidationErrors::one(pointer, message))
}

fn parse_error(e: ImportError, pointer: &str) -> ApiError {
    ApiError::invalid(e.into_validation(pointer))
}

/// Reads the map into a world and the problems the file itself brings.
fn read_map(
    request: &ImportRequest,
    format: Format,
) -> Result<(WorldSpec, Vec<MapProblem>), ApiError> {
    if request.cell.is_some() && format != Format::MovingAi {
        return Err(invalid(
            "/cell",
            format!(
                "cell applies to Moving AI maps only: a {} map states its own cell size",
                format.as_str()
            ),
        ));
    }
    let misplaced = [
        ("/pgm_base64", request.pgm_base64.is_some(), Format::Ros),
        ("/barn_map", request.barn_map.is_some(), Format::Barn),
    ];
    for (pointer, given, only) in misplaced {
        if given && format != only {
            return Err(invalid(
                pointer,
                format!(
                    "{} applies to {} maps only, this is a {} map",
                    &pointer[1..],
                    only.as_str(),
                    format.as_str()
                ),
            ));
        }
    }
    let content = request.content.as_str();
    Ok(match format {
        Format::Text => (
            import::grid_world(
                import::parse_text(content).map_err(|e| parse_error(e, "/content"))?,
            ),
            vec![],
        ),
        Format::MovingAi => {
            let grid =
                import::parse_movingai_map(content, request.cell.unwrap_or(1.0)).map_err(|e| {
                    match e {
                        ImportError::BadParameter { .. } => parse_error(e, "/cell"),
                        e => parse_error(e, "/content"),
                    }
                })?;
            (import::grid_world(grid), vec![])
        }
        Format::Ros => {
            let Some(encoded) = &request.pgm_base64 else {
                return Err(invalid(
                    "/pgm_base64",
                    "a ROS map needs its PGM image: send it base64-encoded in pgm_base64",
                ));
            };
            let pgm = base64::engine::general_purpose::STANDARD
                .decode(encoded.trim())
                .map_err(|e| invalid("/pgm_base64", format!("not valid base64: {e}")))?;
            let yaml = import::parse_ros_yaml(content).map_err(|e| parse_error(e, "/content"))?;
            let image = import::parse_pgm(&pgm).map_err(|e| parse_error(e, "/pgm_base64"))?;
            (import::grid_world(import::ros_grid(&yaml, &image)), vec![])
        }
        Format::Barn => {
            let Some(map) = &request.barn_map else {
                return Err(invalid(
                    "/barn_map",
                    "a BARN problem needs its map: send barn_NNN.txt's text in barn_map",
                ));
            };
            let imported = import::parse_barn(content, map).map_err(|e| match e {
                ImportError::Json { .. } | ImportError::OutOfBounds { .. } => {
                    parse_error(e, "/content")
                }
                e => parse_error(e, "/barn_map"),
            })?;
            (imported.world, imported.problems)
        }
    })
}

/// Reads the known map of `known_content`, if any (pointers `/known_…`).
fn read_known(request: &ImportRequest) -> Result<Option<WorldSpec>, ApiError> {
    let Some(content) = &request.known_content else {
        if request.known_format.is_some() || request.known_pgm_base64.is_some() {
            let at = if request.known_format.is_some() {
                "/known_format"
            } else {
                "/known_pgm_base64"
            };
            return Err(invalid(
                at,
                "this applies to a known map: send known_content",
            ));
        }
        return Ok(None);
    };
    let format = match request.known_format {
        Some(f) => f.into(),
        None => import::detect(content.as_bytes()).map_err(|e| parse_error(e, "/known_content"))?,
    };
    if request.known_pgm_base64.is_some() && format != Format::Ros {
        return Err(invalid(
            "/known_pgm_base64",
            format!(
                "known_pgm_base64 applies to ROS maps only, the known map is a {} map",
                format.as_str()
            ),
        ));
    }
    let grid = match format {
        Format::Text => {
            import::parse_text_known(content).map_err(|e| parse_error(e, "/known_content"))?
        }
        Format::MovingAi => import::parse_movingai_map(content, request.cell.unwrap_or(1.0))
            .map_err(|e| parse_error(e, "/known_content"))?,
        Format::Ros => {
            let Some(encoded) = &request.known_pgm_base64 else {
                return Err(invalid(
                    "/known_pgm_base64",
                    "a ROS known map needs its PGM image: send it base64-encoded in known_pgm_base64",
                ));
            };
            let pgm = base64::engine::general_purpose::STANDARD
                .decode(encoded.trim())
                .map_err(|e| invalid("/known_pgm_base64", format!("not valid base64: {e}")))?;
            let yaml =
                import::parse_ros_yaml(content).map_err(|e| parse_error(e, "/known_content"))?;
            let image = import::parse_pgm(&pgm).map_err(|e| parse_error(e, "/known_pgm_base64"))?;
            import::ros_grid_known(&yaml, &image)
        }
        Format::Barn => {
            return Err(invalid(
                "/known_format",
                "a known map is a map, not a BARN problem: send the barn_NNN.txt text form",
            ));
        }
    };
    let world = import::grid_world(grid);
    world
        .build_optimistic()
        .map_err(|e| ApiError::invalid(e.under("/known_content")))?;
    Ok(Some(world))
}

/// Parses, checks and converts; CPU-bound, so it runs on a blocking thread.
fn convert(
    request: &ImportRequest,
) -> Result<(Format, Vec<ScenarioSpec>, Vec<SkippedProblem>), ApiError> {
    let format = match request.format {
        Some(f) => f.into(),
        None => {
            import::detect(request.content.as_bytes()).map_err(|e| parse_error(e, "/content"))?
        }
    };
    let (world, own) = read_map(request, format)?;
    let known = read_known(request)?;
    let grid = world
        .grid
        .as_ref()
        .ok_or_else(|| ApiError::internal("an imported world without a grid"))?;
    let name = request.name.as_deref().unwrap_or("imported");
    let single = match (&request.start, &request.goal) {
        (Some(start), Some(goal)) => Some((start, goal)),
        (Some(_), None) => return Err(invalid("/goal", "a start needs a goal")),
        (None, Some(_)) => return Err(invalid("/start", "a goal needs a start")),
        (None, None) => None,
    };
    if format == Format::Barn && (single.is_some() || request.problems.is_some()) {
        let at = if single.is_some() {
            "/start"
        } else {
            "/problems"
        };
        return Err(invalid(
            at,
            "a BARN file brings its own problem: start, goal and problems do not apply",
        ));
    }
    if single.is_some() && request.problems.is_some() {
        return Err(invalid(
            "/problems",
            "give either problems or start and goal, not both",
        ));
    }
    let mut problems = if let Some(text) = &request.problems {
        import::parse_problems(text, name, grid).map_err(|e| parse_error(e, "/problems"))?
    } else if let Some((start, goal)) = single {
        let mut p = MapProblem::toward_goal(
            import::stem(name).to_owned(),
            [start.x, start.y],
            [goal.x, goal.y],
            import::default_goal_tolerance(grid.cell),
        );
        if let Some(theta) = start.theta {
            p.start.theta = theta;
        }
        vec![p]
    } else if !own.is_empty() {
        own
    } else {
        return Err(invalid(
            "/start",
            "a bare map has no problem: give start and goal, or a problems file",
        ));
    };
    if let Some(limit) = request.limit {
        if !(1..=MAX_IMPORTED_SCENARIOS).contains(&limit) {
            return Err(invalid(
                "/limit",
                format!("limit must be between 1 and {MAX_IMPORTED_SCENARIOS}, got {limit}"),
            ));
        }
        problems.truncate(limit);
    }
    if problems.is_empty() {
        return Err(invalid("/problems", "the problem file holds no problem"));
    }
    if problems.len() > MAX_IMPORTED_SCENARIOS {
        return Err(invalid(
            "/problems",
            format!(
                "the file holds {} problems; an import makes at most {MAX_IMPORTED_SCENARIOS}: send limit, or split the file",
                problems.len()
            ),
        ));
    }
    let (w, h) = (grid.rows.first().map_or(0, |r| r.len()), grid.rows.len());
    let known_cells = known
        .as_ref()
        .and_then(|k| k.grid.as_ref())
        .map_or(0, |g| g.rows.first().map_or(0, |r| r.len()) * g.rows.len());
    let cells = (w * h + known_cells).max(1);
    if cells * problems.len() > MAX_IMPORTED_CELLS {
        return Err(invalid(
            "/problems",
            format!(
                "{} problems on a {w}×{h} map would store {} grid cells; an import stores at most {MAX_IMPORTED_CELLS}: send a smaller limit",
                problems.len(),
                cells * problems.len()
            ),
        ));
    }
    let checker =
        ProblemChecker::new(&world).map_err(|e| ApiError::invalid(e.under("/content")))?;
    let checked: Vec<Result<(), ValidationErrors>> =
        problems.par_iter().map(|p| checker.check(p)).collect();
    let (mut kept, mut skipped) = (Vec::new(), Vec::new());
    for (index, (p, ok)) in problems.iter().zip(checked).enumerate() {
        match ok {
            Ok(()) => {
                let mut scenario = p.scenario(&world);
                scenario.known_world = known.clone();
                kept.push(scenario);
            }
            Err(e) => skipped.push(SkippedProblem {
                index,
                name: p.name.clone(),
                errors: e
                    .0
                    .into_iter()
                    .map(|f| FieldProblem {
                        pointer: Some(f.pointer),
                        parameter: None,
                        detail: f.message,
                    })
                    .collect(),
            }),
        }
    }
    if kept.is_empty() {
        let errors = if single.is_some() {
            // The one problem is the request's start and goal: point at them.
            skipped
                .iter()
                .flat_map(|s| &s.errors)
                .map(|f| FieldError {
                    pointer: f.pointer.clone().unwrap_or_default(),
                    message: f.detail.clone(),
                })
                .collect()
        } else {
            let pointer = if request.problems.is_some() {
                "/problems"
            } else {
                "/content"
            };
            skipped
                .iter()
                .take(20)
                .flat_map(|s| {
                    s.errors.iter().map(|f| FieldError {
                        pointer: pointer.to_owned(),
                        message: format!(
                            "problem {} ({}): {}: {}",
                            s.index,
                            s.name,
                            f.pointer.as_deref().unwrap_or(""),
                            f.detail
                        ),
                    })
                })
                .collect()
        };
        return Err(ApiError::invalid(ValidationErrors(errors)));
    }
    Ok((format, kept, skipped))
}

/// Import a map and its problems as scenarios.
///
/// The map goes in `content` as text: the text form, a Moving AI `.map`, a
/// ROS map_server YAML (with its PGM image base64 in `pgm_base64`) or a
/// BARN JSON (with its `.txt` map in `barn_map`); the format is detected
/// when `format` is omitted. Problems come from `problems` (a Moving AI
/// `.scen` or a converted `.scen.tsv`), from `start` + `goal`, or from the
/// BARN file. A second map in `known_content` becomes every scenario's
/// `known_world` (what a global planner is told; unknown cells stay `?`).
/// Unknown cells of the map are occupied; problems start facing their goal
/// with tolerance max(0.25 m, cell/2). Answers 201 with the stored
/// scenarios (200 and nothing stored with `"store": false`); problems that
/// do not build are listed in `skipped`; if none builds, 422. Parse errors
/// are 422 pointing at the field (`/content`, `/problems`, `/pgm_base64`,
/// `/barn_map`) with the line and column. Limits: bodies up to 8 MiB; the
/// world limits of `POST /v1/scenarios` (grids up to 2048 × 2048 cells,
/// sides up to 4096); at most 1000 scenarios per import and 67 108 864 grid
/// cells stored in all (each scenario carries its grid).
#[utoipa::path(
    post, path = "/v1/scenarios/import", tag = "scenarios",
    request_body = ImportRequest,
    responses(
        (status = 201, description = "Stored", body = ImportResult),
        (status = 200, description = "Converted, not stored (`\"store\": false`)", body = ImportResult),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over 8 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A file does not parse, or no problem builds", body = Problem, content_type = "application/problem+json"),
    )
)]
async fn import_scenarios(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    Json(request): Json<ImportRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let store = request.store.unwrap_or(true);
    let (format, specs, skipped) = tokio::task::spawn_blocking(move || convert(&request))
        .await
        .map_err(ApiError::internal)??;
    let scenarios = if store {
        let documents = specs
            .iter()
            .map(|s| Ok((s.name.clone(), serde_json::to_value(s)?)))
            .collect::<Result<Vec<_>, serde_json::Error>>()
            .map_err(ApiError::internal)?;
        super::scenarios::check_storage(&state, &caller).await?;
        let records = state
            .store
            .insert_scenarios(&caller.owner, &documents)
            .await?;
        tracing::info!(
            scenarios = records.len(),
            skipped = skipped.len(),
            "map imported"
        );
        records
            .into_iter()
            .zip(specs)
            .map(|(r, spec)| ImportedScenario {
                id: Some(r.id),
                created_at: Some(r.created_at),
                spec,
            })
            .collect()
    } else {
        specs
            .into_iter()
            .map(|spec| ImportedScenario {
                id: None,
                created_at: None,
                spec,
            })
            .collect()
    };
    let status = if store {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        Json(ImportResult {
            format: format.as_str().to_owned(),
            scenarios,
            skipped,
        }),
    ))
}
