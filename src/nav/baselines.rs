//! The methods the paper claims to beat (§1.1, §3.2), rebuilt on one shared
//! substrate — the same robot, sonars, fuzzy controller and the same fuzzy
//! wall-follow primitive ([`super::wall_follow`]) — so that a comparison
//! differs only in when a method starts following a wall, which side it
//! keeps, when it leaves, and what it remembers (ALGORITHM.md §7).
//!
//! | kind | trigger | side | leave rule | memory |
//! |---|---|---|---|---|
//! | `zhu_yang` (Zhu & Yang 2004, memory state) | way ahead blocked (the navigator's trigger) | the more occupied side kept (the navigator's rule) | `D_c < D_m − margin` and the goal sector is free | `D_m`, the goal distance at first contact |
//! | `bug2` | same | same | on the start–goal line (within `line_tolerance`), closer than at the hit point by `margin`, goal sector free | the start, the hit point |
//! | `bug1` | same | same | after a full circuit (back within 0.3 m of the hit point after ≥ 1.5 m), at the point closest to the goal seen on the circuit | hit point, closest point, distance travelled |
//! | `xu_tso` (Xu & Tso 1999, **a reconstruction**) | heading away from the goal (|u| > 90°) near obstacles for 3 s, or no progress for 15 s | the freer side | reaching the point sub-goal (within 0.3 m) or 60 s; no new sub-goal while one is active | the point sub-goal 2.5 m away at 90° off the heading |
//!
//! Xu & Tso's robot avoids obstacles with fuzzy behaviours of its own; here
//! that is the shared wall-follow primitive with the counter-less
//! (heading-only) leave rule, steering to whichever target is current. Table
//! 1 alone would drive into the first concave wall (as `pure_fuzzy` does),
//! and the comparison would show the collision model, not the sub-goal rule.
//!
//! Xu & Tso's paper gives the idea (switch to a local target when trapped)
//! but not the rule that places the local target; the one here follows the
//! team prototype and is labelled a reconstruction wherever it is shown.
//!
//! "The goal sector is free": every sonar whose heading lies within 30° of
//! the goal bearing sees nothing within the clip, and (for `zhu_yang`) the
//! goal is less than 90° off the heading. Bug2 needs no heading alignment
//! (ALGORITHM.md §7): where the m-line leaves a thin wall the goal is often
//! behind the robot, and the classic algorithm turns and goes.

use super::wall_follow::{ShiftBearings, desired_bearing, shift_toward, wall_side};
use super::{Controller, Decision, Mode, Observation, SwitchingParams, Telemetry};
use crate::fuzzy::{Flc, FuzzyParams, Grades};
use crate::geometry::{Point, atan2, deg, wrap_angle};
use crate::robot::{P3DX_SONARS, SONAR_COUNT};
use crate::validation::Validator;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Parameters of the wall-following baselines (`zhu_yang`, `bug2`, `bug1`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct WallFollowParams {
    /// The fuzzy controller (the navigator's defaults).
    pub fuzzy: FuzzyParams,
    /// Trigger thresholds, shift rate and shift bearings (the navigator's
    /// defaults; the leave fields are not used).
    pub switching: SwitchingParams,
    /// How much closer than the reference a leave point must be, metres (0.1).
    pub margin: f64,
    /// Bug2: distance from the start–goal line that counts as on it, metres (0.15).
    pub line_tolerance: f64,
}

impl Default for WallFollowParams {
    fn default() -> Self {
        WallFollowParams {
            fuzzy: FuzzyParams::default(),
            switching: SwitchingParams::default(),
            margin: 0.1,
            line_tolerance: 0.15,
        }
    }
}

impl WallFollowParams {
    /// Validates every field.
    pub fn validate(&self, v: &mut Validator) {
        let nav = super::NavigatorParams {
            fuzzy: self.fuzzy,
            switching: self.switching,
            ..Default::default()
        };
        nav.validate(v);
        v.in_range(self.margin, 0.0, 5.0, "/margin", "margin");
        v.in_range(
            self.line_tolerance,
            0.01,
            2.0,
            "/line_tolerance",
            "line_tolerance",
        );
    }
}

/// Which leave rule a [`WallFollower`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leave {
    /// Zhu & Yang's memory state.
    ZhuYang,
    /// Bug2's m-line.
    Bug2,
    /// Bug1's full circuit.
    Bug1,
}

/// Whether the goal sector is free (see the module docs).
fn goal_sector_free(ranges: &[f64; SONAR_COUNT], u_real: f64, goal_ahead: bool) -> bool {
    if goal_ahead && u_real.abs() >= deg(90.0) {
        return false;
    }
    P3DX_SONARS
        .iter()
        .zip(ranges)
        .filter(|(s, _)| (s.heading - u_real).abs() <= deg(30.0))
        .all(|(_, r)| !r.is_finite())
}

fn blocked(g: &Grades, u_real: f64, p: &SwitchingParams) -> bool {
    g.f >= p.trigger_front
        || (u_real <= 0.0 && g.rf >= p.trigger_side_front)
        || (u_real >= 0.0 && g.lf >= p.trigger_side_front)
}

fn sense_for(g: &Grades, u_real: f64) -> i8 {
    let (left, right) = (g.l + g.lf, g.r + g.rf);
    if (left - right).abs() < 1e-9 {
        if u_real >= 0.0 { 1 } else { -1 }
    } else if left > right {
        -1
    } else {
        1
    }
}

/// A go-to-goal fuzzy controller that follows walls with the shared
/// primitive and leaves by one of the Bug-family / memory-state rules.
#[derive(Debug, Clone)]
pub struct WallFollower {
    p: WallFollowParams,
    leave: Leave,
    bearings: ShiftBearings,
    flc: Flc,
    following: bool,
    sense: i8,
    delta: f64,
    turn_sum: f64,
    prev: Option<(Point, f64)>,
    start: Option<Point>,
    hit: Point,
    hit_distance: f64,
    travelled: f64,
    closest: (Point, f64),
    circuit_done: bool,
    entered_at: f64,
    left_at: f64,
}

impl WallFollower {
    /// A baseline with validated parameters.
    pub fn new(p: WallFollowParams, leave: Leave) -> Self {
        WallFollower {
            bearings: ShiftBearings {
                front: p.switching.bearing_front,
                wall_front: p.switching.bearing_wall_front,
                lost: p.switching.bearing_lost,
                close: p.switching.bearing_close,
            },
            flc: Flc::new(p.fuzzy),
            p,
            leave,
            following: false,
            sense: 0,
            delta: 0.0,
            turn_sum: 0.0,
            prev: None,
            start: None,
            hit: Point::origin(),
            hit_distance: f64::INFINITY,
            travelled: 0.0,
            closest: (Point::origin(), f64::INFINITY),
            circuit_done: false,
            entered_at: 0.0,
            left_at: f64::NEG_INFINITY,
        }
    }

    fn may_leave(&mut self, here: Point, goal: Point, d: f64, free: bool, t: f64) -> bool {
        let p = &self.p;
        if t - self.entered_at < p.switching.min_episode_time {
            return false;
        }
        match self.leave {
            Leave::ZhuYang => free && d < self.hit_distance - p.margin,
            Leave::Bug2 => {
                let start = self.start.unwrap_or(here);
                let line = goal - start;
                let len = line.norm();
                let off_line = if len > 0.0 {
                    (here - start).perp(&line).abs() / len
                } else {
                    0.0
                };
                free && off_line <= p.line_tolerance && d < self.hit_distance - p.margin
            }
            Leave::Bug1 => {
                if !self.circuit_done && self.travelled > 1.5 && (here - self.hit).norm() < 0.3 {
                    self.circuit_done = true;
                }
                self.circuit_done && (here - self.closest.0).norm() < 0.3
            }
        }
    }
}

impl Controller for WallFollower {
    fn sensing_range(&self) -> f64 {
        self.flc.params().obstacle_range
    }

    fn decide(&mut self, obs: &Observation<'_>) -> Decision {
        let here = obs.pose.position();
        let heading = obs.pose.theta;
        self.start.get_or_insert(here);
        if let Some((p, h)) = self.prev {
            self.travelled += (here - p).norm();
            self.turn_sum += wrap_angle(heading - h);
        }
        self.prev = Some((here, heading));
        let real_bearing = atan2(obs.goal.y - here.y, obs.goal.x - here.x);
        let u_real = wrap_angle(real_bearing - heading);
        let d = (obs.goal - here).norm();
        let g = self.flc.grades(obs.ranges);
        let sp = self.p.switching;

        if !self.following
            && obs.t - self.left_at >= sp.retrigger_cooldown
            && blocked(&g, u_real, &sp)
        {
            self.following = true;
            self.sense = sense_for(&g, u_real);
            self.delta = 0.0;
            self.turn_sum = 0.0;
            self.hit = here;
            self.hit_distance = d;
            self.travelled = 0.0;
            self.closest = (here, d);
            self.circuit_done = false;
            self.entered_at = obs.t;
        }
        if self.following {
            let desired = desired_bearing(&g, self.sense, &self.bearings);
            self.delta = shift_toward(
                self.delta,
                heading,
                real_bearing,
                desired,
                sp.shift_rate * obs.dt,
            );
            if d < self.closest.1 {
                self.closest = (here, d);
            }
            let (wall_front, _) = wall_side(&g, self.sense);
            let sector = goal_sector_free(obs.ranges, u_real, self.leave == Leave::ZhuYang);
            let free = match self.leave {
                Leave::Bug2 => sector,
                _ => sector && g.f < sp.trigger_front && wall_front < sp.trigger_side_front,
            };
            if self.may_leave(here, obs.goal, d, free, obs.t) {
                self.following = false;
                self.delta = 0.0;
                self.left_at = obs.t;
            }
        }
        let target_angle = wrap_angle(real_bearing + self.delta - heading);
        let prefer = if self.following { self.sense } else { 0 };
        let out = self.flc.infer_preferring(target_angle, &g, prefer);
        Decision {
            v: out.speed,
            omega: out.omega,
            telemetry: Telemetry {
                grades: g,
                mode: if self.following {
                    Mode::Virtual
                } else {
                    Mode::Real
                },
                sense: if self.following { self.sense } else { 0 },
                delta: self.delta,
                turn_sum: self.turn_sum,
                target_angle,
                steer: out.steer,
            },
        }
    }
}

/// Parameters of the Xu & Tso reconstruction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct XuTsoParams {
    /// The fuzzy controller (the navigator's defaults).
    pub fuzzy: FuzzyParams,
    /// |u| beyond which the robot counts as heading away from the goal (90°).
    pub away_angle: f64,
    /// Seconds heading away near obstacles before a sub-goal is placed (3).
    pub trap_time: f64,
    /// Seconds without 0.1 m of progress near obstacles before a sub-goal is placed (15).
    pub no_progress_time: f64,
    /// Distance of the sub-goal from the robot, metres (2.5).
    pub subgoal_distance: f64,
    /// Angle of the sub-goal off the heading, toward the freer side (90°).
    pub subgoal_angle: f64,
    /// Sub-goal reached within this distance, metres (0.3).
    pub subgoal_radius: f64,
    /// A sub-goal is abandoned after this long, seconds (60).
    pub subgoal_timeout: f64,
}

impl Default for XuTsoParams {
    fn default() -> Self {
        XuTsoParams {
            fuzzy: FuzzyParams::default(),
            away_angle: deg(90.0),
            trap_time: 3.0,
            no_progress_time: 15.0,
            subgoal_distance: 2.5,
            subgoal_angle: deg(90.0),
            subgoal_radius: 0.3,
            subgoal_timeout: 60.0,
        }
    }
}

impl XuTsoParams {
    /// Validates every field.
    pub fn validate(&self, v: &mut Validator) {
        self.fuzzy.validate(v, "/fuzzy");
        v.in_range(
            self.away_angle,
            deg(10.0),
            deg(180.0),
            "/away_angle",
            "away_angle",
        );
        v.in_range(self.trap_time, 0.1, 600.0, "/trap_time", "trap_time");
        v.in_range(
            self.no_progress_time,
            1.0,
            3600.0,
            "/no_progress_time",
            "no_progress_time",
        );
        v.in_range(
            self.subgoal_distance,
            0.2,
            50.0,
            "/subgoal_distance",
            "subgoal_distance",
        );
        v.in_range(
            self.subgoal_angle,
            0.0,
            deg(180.0),
            "/subgoal_angle",
            "subgoal_angle",
        );
        v.in_range(
            self.subgoal_radius,
            0.05,
            5.0,
            "/subgoal_radius",
            "subgoal_radius",
        );
        v.in_range(
            self.subgoal_timeout,
            1.0,
            3600.0,
            "/subgoal_timeout",
            "subgoal_timeout",
        );
    }
}

/// Local target switching after Xu & Tso (a reconstruction).
pub struct XuTso {
    p: XuTsoParams,
    avoid: super::GeneticFuzzy,
    flc: Flc,
    subgoal: Option<(Point, f64)>,
    away_for: f64,
    best: f64,
    best_at: f64,
}

fn avoider(fuzzy: FuzzyParams) -> super::GeneticFuzzy {
    let switching = SwitchingParams {
        leave_rule: super::LeaveRule::HeadingOnly,
        ..SwitchingParams::default()
    };
    super::GeneticFuzzy::new(super::NavigatorParams {
        fuzzy,
        switching,
        ..Default::default()
    })
}

impl XuTso {
    /// The reconstruction with validated parameters.
    pub fn new(p: XuTsoParams) -> Self {
        XuTso {
            avoid: avoider(p.fuzzy),
            flc: Flc::new(p.fuzzy),
            p,
            subgoal: None,
            away_for: 0.0,
            best: f64::INFINITY,
            best_at: 0.0,
        }
    }
}

impl Controller for XuTso {
    fn sensing_range(&self) -> f64 {
        self.flc.params().obstacle_range
    }

    fn decide(&mut self, obs: &Observation<'_>) -> Decision {
        let p = self.p;
        let here = obs.pose.position();
        let heading = obs.pose.theta;
        let g = self.flc.grades(obs.ranges);
        let d = (obs.goal - here).norm();
        if d < self.best - 0.1 {
            self.best = d;
            self.best_at = obs.t;
        }
        match self.subgoal {
            None => {
                let u = wrap_angle(atan2(obs.goal.y - here.y, obs.goal.x - here.x) - heading);
                let near_obstacle = g.no < 1.0;
                self.away_for = if u.abs() > p.away_angle && near_obstacle {
                    self.away_for + obs.dt
                } else {
                    0.0
                };
                let stuck = near_obstacle && obs.t - self.best_at > p.no_progress_time;
                if self.away_for >= p.trap_time || stuck {
                    let side = if g.l + g.lf <= g.r + g.rf { 1.0 } else { -1.0 };
                    let (s, c) = crate::geometry::sin_cos(heading + side * p.subgoal_angle);
                    let target = here + crate::geometry::Vector::new(c, s) * p.subgoal_distance;
                    self.subgoal = Some((target, obs.t));
                    self.away_for = 0.0;
                    self.avoid = avoider(p.fuzzy);
                }
            }
            Some((target, since)) => {
                if (target - here).norm() < p.subgoal_radius || obs.t - since > p.subgoal_timeout {
                    self.subgoal = None;
                    self.best = d;
                    self.best_at = obs.t;
                    self.avoid = avoider(p.fuzzy);
                }
            }
        }
        let target = self.subgoal.map_or(obs.goal, |(t, _)| t);
        let mut decision = self.avoid.decide(&Observation {
            goal: target,
            ..*obs
        });
        if self.subgoal.is_some() {
            decision.telemetry.mode = Mode::Virtual;
        }
        decision
    }
}
