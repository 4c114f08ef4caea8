//! Following a plan: the carrot, echo marking and the replanning triggers
//! (module docs of [`crate::plan`]).

use super::costmap::Costmap;
use super::{ALIGN_DONE, GlobalParams, STALL_PROGRESS};
use crate::geometry::{Point, Pose, Vector, atan2, sin_cos, wrap_angle};
use crate::robot::{Robot, SONAR_COUNT, rotate, to_world};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Why a plan was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlanReason {
    /// The first plan, at the start.
    Start,
    /// Progress along the path stalled.
    Stall,
    /// The robot was too far from the path.
    Deviation,
    /// Sonar echoes blocked the path.
    Blocked,
}

/// What the planner is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlannerState {
    /// Steering the controller to a carrot on the path.
    Following,
    /// No path on what is known and seen: the controller steers to the goal.
    NoPath,
    /// Turning in place toward the carrot after a plan.
    Aligning,
}

/// A plan made during a step: why, and the path (empty when none was found).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanEvent {
    /// Why it was made.
    pub reason: PlanReason,
    /// Waypoints `[x, y]`, metres, from the robot's position to the goal;
    /// empty when no path was found.
    #[schema(value_type = Vec<Vec<f64>>)]
    pub path: Vec<[f64; 2]>,
}

/// What the planner hands the simulator each step.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanStep {
    /// The controller's real target this step.
    pub carrot: Point,
    /// Following, or without a path.
    pub state: PlannerState,
    /// The plan made this step, if one was.
    pub event: Option<PlanEvent>,
    /// While aligning: the carrot's angle off the heading, radians (the
    /// simulator turns in place instead of driving).
    pub turn: Option<f64>,
}

/// The planner's state for one episode.
#[derive(Debug, Clone)]
pub struct Planner {
    p: GlobalParams,
    map: Costmap,
    goal: Point,
    tolerance: f64,
    body: f64,
    path: Vec<Point>,
    /// Arc length at each waypoint.
    along: Vec<f64>,
    /// Arc length of the robot's projection on the path.
    s: f64,
    /// Best projection when progress was last counted, and when.
    best: f64,
    best_at: f64,
    last_plan_at: f64,
    pending: Option<PlanReason>,
    planned: bool,
    aligning: Option<bool>,
    replans: u32,
    origins: [Vector; SONAR_COUNT],
    axes: [Vector; SONAR_COUNT],
}

impl Planner {
    /// A planner for `scenario`'s known world (its `known_world`, else its
    /// `world`). Builds the costmap; the first plan is made at the first step.
    pub fn new(scenario: &Scenario, params: &GlobalParams) -> Planner {
        let robot: &Robot = &scenario.robot;
        let known = scenario.known_world.as_ref().unwrap_or(&scenario.world);
        let map = Costmap::new(
            known,
            robot.body_radius,
            params.clearance,
            params.resolution,
            scenario.start.position(),
            scenario.goal,
        );
        let mut origins = [Vector::zeros(); SONAR_COUNT];
        let mut axes = [Vector::zeros(); SONAR_COUNT];
        for (i, s) in robot.sonars.iter().enumerate() {
            origins[i] = Vector::new(s.x, s.y);
            let (sn, cs) = sin_cos(s.heading);
            axes[i] = Vector::new(cs, sn);
        }
        Planner {
            p: *params,
            map,
            goal: scenario.goal,
            tolerance: scenario.goal_tolerance,
            body: robot.body_radius,
            path: Vec::new(),
            along: Vec::new(),
            s: 0.0,
            best: 0.0,
            best_at: 0.0,
            last_plan_at: f64::NEG_INFINITY,
            pending: None,
            planned: false,
            aligning: None,
            replans: 0,
            origins,
            axes,
        }
    }

    /// Plans made after the first.
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// The planner's grid (for tests and pictures).
    pub fn costmap(&self) -> &Costmap {
        &self.map
    }

    /// The current path (empty when there is none).
    pub fn path(&self) -> &[Point] {
        &self.path
    }

    fn point_at(&self, s: f64) -> Point {
        let k = self.along.partition_point(|&a| a <= s);
        if k == 0 {
            return self.path[0];
        }
        if k >= self.path.len() {
            return self.path[self.path.len() - 1];
        }
        let (a, b) = (self.path[k - 1], self.path[k]);
        let span = self.along[k] - self.along[k - 1];
        if span <= 0.0 {
            return b;
        }
        a + (b - a) * ((s - self.along[k - 1]) / span)
    }

    fn length(&self) -> f64 {
        self.along.last().copied().unwrap_or(0.0)
    }

    /// The projection of `p` on the path at or after `self.s`, within the
    /// window ahead: its arc length and distance.
    fn project(&self, p: Point) -> (f64, f64) {
        let window = self.s + self.p.lookahead + 1.0;
        let mut best = (self.s, (self.point_at(self.s) - p).norm());
        for k in 0..self.path.len().saturating_sub(1) {
            let (s0, s1) = (self.along[k], self.along[k + 1]);
            if s1 < self.s {
                continue;
            }
            if s0 > window {
                break;
            }
            let (a, b) = (self.path[k], self.path[k + 1]);
            let e = b - a;
            let l2 = e.norm_squared();
            let u = if l2 > 0.0 {
                ((p - a).dot(&e) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let s = (s0 + u * (s1 - s0)).clamp(self.s, window);
            let d = (self.point_at(s) - p).norm();
            if d < best.1 {
                best = (s, d);
            }
        }
        best
    }

    fn blocked(&self, here: Point) -> bool {
        let step = 0.5 * self.map.cell();
        let near = self.body + 0.1;
        let end = self.length();
        let mut s = self.s;
        while s <= end {
            let q = self.point_at(s);
            if (q - here).norm() > near && self.map.lethal_at(q) {
                return true;
            }
            s += step;
        }
        false
    }

    fn make_plan(&mut self, from: Point, t: f64, reason: PlanReason) -> PlanEvent {
        self.path = self
            .map
            .plan(from, self.goal, self.tolerance)
            .unwrap_or_default();
        self.along = Vec::with_capacity(self.path.len());
        let mut total = 0.0;
        for (k, q) in self.path.iter().enumerate() {
            if k > 0 {
                total += (q - self.path[k - 1]).norm();
            }
            self.along.push(total);
        }
        self.s = 0.0;
        self.best = 0.0;
        self.best_at = t;
        self.last_plan_at = t;
        self.pending = None;
        self.aligning = None;
        if self.planned {
            self.replans += 1;
        }
        self.planned = true;
        PlanEvent {
            reason,
            path: self.path.iter().map(|q| [q.x, q.y]).collect(),
        }
    }

    /// One control cycle: marks the echoes, replans if a trigger fired, and
    /// gives the carrot.
    pub fn step(&mut self, t: f64, pose: Pose, ranges: &[f64; SONAR_COUNT]) -> PlanStep {
        let here = pose.position();
        let mut seen_new = false;
        if self.p.mark_echoes {
            let (sin, cos) = sin_cos(pose.theta);
            for (i, &r) in ranges.iter().enumerate() {
                if r.is_finite() {
                    let hit = to_world(here, self.origins[i], sin, cos)
                        + rotate(self.axes[i], sin, cos) * r;
                    seen_new |= self.map.mark(hit);
                }
            }
        }
        let mut event = None;
        if !self.planned {
            event = Some(self.make_plan(here, t, PlanReason::Start));
        } else {
            let trigger = if self.path.is_empty() {
                (t - self.best_at >= self.p.stall_time).then_some(PlanReason::Stall)
            } else {
                let (s, d) = self.project(here);
                self.s = s;
                if s >= self.best + STALL_PROGRESS {
                    self.best = s;
                    self.best_at = t;
                }
                if seen_new && self.blocked(here) {
                    Some(PlanReason::Blocked)
                } else if d > self.p.deviation {
                    Some(PlanReason::Deviation)
                } else if t - self.best_at >= self.p.stall_time {
                    Some(PlanReason::Stall)
                } else {
                    None
                }
            };
            if let Some(reason) = trigger {
                self.pending.get_or_insert(reason);
            }
            if let Some(reason) = self.pending
                && t - self.last_plan_at >= self.p.min_replan_interval
            {
                event = Some(self.make_plan(here, t, reason));
            }
        }
        if self.path.is_empty() {
            return PlanStep {
                carrot: self.goal,
                state: PlannerState::NoPath,
                event,
                turn: None,
            };
        }
        let end = self.length();
        let least = (self.s + self.p.lookahead.min(0.25)).min(end);
        let mut at = (self.s + self.p.lookahead).min(end);
        let need = self.body.min(self.map.distance_at(here));
        while at > least && !self.map.line_clear(here, self.point_at(at), need) {
            at = (at - self.map.cell()).max(least);
        }
        let carrot = self.point_at(at);
        let off = wrap_angle(atan2(carrot.y - here.y, carrot.x - here.x) - pose.theta);
        // Decided once per plan (None = not yet), then held until aligned.
        let aligning = match self.aligning {
            None => off.abs() > self.p.align_angle,
            Some(a) => a && off.abs() > ALIGN_DONE,
        };
        self.aligning = Some(aligning);
        PlanStep {
            carrot,
            state: if aligning {
                PlannerState::Aligning
            } else {
                PlannerState::Following
            },
            event,
            turn: aligning.then_some(off),
        }
    }
}
