//! A global planner on the known map, with the navigator as its local
//! planner (issue 14): the move_base arrangement — a path planned on what
//! the map says, and a reactive controller for what it does not.
//!
//! Pure and deterministic like the rest of the core: no I/O, no clock, no
//! randomness; the same scenario, sonar readings and poses give the same
//! plans bit for bit.
//!
//! # What the planner sees
//! A [`Costmap`]: a grid of square cells (`resolution`, 5 cm by default,
//! coarser for huge maps so the grid stays under [`MAX_CELLS`]) over the
//! known world's bounding box, the start and the goal plus a margin. Each
//! cell holds the distance from its centre to the nearest known obstacle
//! (0 inside a solid), capped a little beyond `body radius + clearance`.
//! The known world is the scenario's `known_world` when it has one (its `?`
//! cells are free: optimistic, as move_base is by default), else `world`.
//!
//! - A cell is **lethal** when its distance is below the body radius: no
//!   centre of the robot fits there.
//! - Between the body radius and `body radius + clearance` a cell is free
//!   but **costly**: a step through it costs `1 + 4·((r + c − d)/c)²` times
//!   its length, so the plan keeps `clearance` where there is room and
//!   runs down the middle of a passage narrower than that.
//!
//! # The search
//! A* over the 8-neighbour grid (no corner cutting between two lethal
//! cells) with the Euclidean heuristic, which is admissible because no step
//! costs less than its length. The cell path is then shortened by
//! line-of-sight: a corner is cut when the straight segment keeps at least
//! the clearance the cells it replaces had (capped at `r + clearance`) — so
//! the path is smooth where there is room and never hugs a wall closer than
//! the grid path did; not a staircase. The path starts at the robot's exact
//! position and ends at the goal's.
//!
//! # Following it (see [`Planner`])
//! The navigator's real target becomes a **carrot**: the point `lookahead`
//! metres along the path beyond the robot's projection on it, pulled back
//! along the path while the straight line to it is not clear of lethal
//! cells. The projection only moves forward, within a window, so a path
//! that doubles back is not skipped.
//!
//! **Replanning** from the current pose happens when
//! - progress along the path (the furthest projection) has not grown by
//!   [`STALL_PROGRESS`] in `stall_time` seconds (*stall*);
//! - the robot is farther than `deviation` from the path (*deviation*, e.g.
//!   after the navigator followed an unmapped wall);
//! - a sonar echo, marked in the costmap, makes a cell of the remaining
//!   path lethal (*blocked*).
//!
//! **Aligning**: after each plan, when the carrot lies more than
//! `align_angle` off the heading (the start heading faces the goal, not the
//! path; a replan may turn the way round), the robot turns in place toward
//! it until it is within [`ALIGN_DONE`] — the rotate-in-place of move_base's
//! local planners. The navigator only ever drives forward at 25 mm/s or
//! more, so without this it creeps into the wall it faces while it turns.
//! A disc turning in place touches nothing.
//!
//! No two plans are made less than `min_replan_interval` apart (a trigger
//! in between waits for it). Each echo nearer than the controller's clip is
//! marked as a point obstacle on the beam's axis (a sonar cone cannot say
//! where across its width the echo came from; the axis is the best guess),
//! and every cell within the cap of the point gets its distance lowered.
//! When no path exists on what is known and seen (a goal sealed in by the
//! map, or by echoes), the carrot is the goal itself and the navigator is on
//! its own; a new plan is tried at the next stall.

mod costmap;
mod follow;

pub use costmap::{Costmap, MAX_CELLS};
pub use follow::{PlanEvent, PlanReason, PlanStep, Planner, PlannerState};

use crate::validation::Validator;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Progress along the path that resets the stall timer, metres.
pub const STALL_PROGRESS: f64 = 0.2;
/// Aligning ends when the carrot is this close to the heading, radians (15°).
pub const ALIGN_DONE: f64 = crate::geometry::deg(15.0);

/// The planner an episode runs with: `none` (the paper's map-less
/// navigator, the default) or `global`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PlannerSpec {
    /// No map: the controller steers to the goal itself (today's behaviour).
    #[default]
    None,
    /// A global path on the known map; the controller steers to a carrot on it.
    Global(GlobalParams),
}

/// Parameters of the global planner (all optional; defaults in brackets).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GlobalParams {
    /// Cell side of the planner's grid, metres, 0.02–0.5 (0.05); coarser
    /// when the map would need more than 4 000 000 cells.
    #[schema(minimum = 0.02, maximum = 0.5)]
    pub resolution: f64,
    /// Extra distance beyond the body radius the path keeps from obstacles
    /// where there is room, metres, 0–2 (0.15).
    #[schema(minimum = 0.0, maximum = 2.0)]
    pub clearance: f64,
    /// Distance of the carrot along the path ahead of the robot, metres,
    /// 0.05–5 (0.6).
    #[schema(minimum = 0.05, maximum = 5.0)]
    pub lookahead: f64,
    /// Replan when progress along the path stayed under 0.2 m for this
    /// long, seconds, 1–3600 (20).
    #[schema(minimum = 1.0, maximum = 3600.0)]
    pub stall_time: f64,
    /// Replan when the robot is farther than this from the path, metres,
    /// 0.1–50 (1.0).
    #[schema(minimum = 0.1, maximum = 50.0)]
    pub deviation: f64,
    /// Least time between two plans, seconds, 0–600 (2).
    #[schema(minimum = 0.0, maximum = 600.0)]
    pub min_replan_interval: f64,
    /// Mark sonar echoes in the planner's map and replan when they block
    /// the path (true).
    pub mark_echoes: bool,
    /// After a plan, when the carrot lies more than this off the heading,
    /// the robot first turns in place toward it (until within 15°), radians,
    /// 0.3–3.15 (1.05, 60°); above π it never does.
    #[schema(minimum = 0.3, maximum = 3.15)]
    pub align_angle: f64,
}

impl Default for GlobalParams {
    fn default() -> Self {
        GlobalParams {
            resolution: 0.05,
            clearance: 0.15,
            lookahead: 0.6,
            stall_time: 20.0,
            deviation: 1.0,
            min_replan_interval: 2.0,
            mark_echoes: true,
            align_angle: crate::geometry::deg(60.0),
        }
    }
}

impl GlobalParams {
    fn validate(&self, v: &mut Validator, at: &str) {
        v.in_range(
            self.resolution,
            0.02,
            0.5,
            &format!("{at}/resolution"),
            "resolution",
        );
        v.in_range(
            self.clearance,
            0.0,
            2.0,
            &format!("{at}/clearance"),
            "clearance",
        );
        v.in_range(
            self.lookahead,
            0.05,
            5.0,
            &format!("{at}/lookahead"),
            "lookahead",
        );
        v.in_range(
            self.stall_time,
            1.0,
            3600.0,
            &format!("{at}/stall_time"),
            "stall_time",
        );
        v.in_range(
            self.deviation,
            0.1,
            50.0,
            &format!("{at}/deviation"),
            "deviation",
        );
        v.in_range(
            self.min_replan_interval,
            0.0,
            600.0,
            &format!("{at}/min_replan_interval"),
            "min_replan_interval",
        );
        v.in_range(
            self.align_angle,
            0.3,
            3.15,
            &format!("{at}/align_angle"),
            "align_angle",
        );
    }
}

impl PlannerSpec {
    /// Whether this is the map-less default.
    pub fn is_none(&self) -> bool {
        matches!(self, PlannerSpec::None)
    }

    /// The global parameters, if any.
    pub fn global(&self) -> Option<&GlobalParams> {
        match self {
            PlannerSpec::None => None,
            PlannerSpec::Global(p) => Some(p),
        }
    }

    /// Checks every parameter against its bounds; pointers relative to the
    /// planner object (`/lookahead`).
    pub fn validate(&self) -> Result<(), crate::validation::ValidationErrors> {
        let mut v = Validator::new();
        if let PlannerSpec::Global(p) = self {
            p.validate(&mut v, "");
        }
        v.finish()
    }

    /// The wire name of the kind.
    pub fn kind_str(&self) -> &'static str {
        match self {
            PlannerSpec::None => "none",
            PlannerSpec::Global(_) => "global",
        }
    }

    /// `none`, or `global` with the defaults (the CLI's `--planner`).
    pub fn from_kind(kind: &str) -> Option<PlannerSpec> {
        match kind {
            "none" => Some(PlannerSpec::None),
            "global" => Some(PlannerSpec::Global(GlobalParams::default())),
            _ => None,
        }
    }
}

/// Serde helper: skip a `planner` field that is the map-less default, so
/// payloads and answers without a planner keep their bytes.
pub fn is_none(p: &PlannerSpec) -> bool {
    p.is_none()
}

#[cfg(test)]
mod tests;
