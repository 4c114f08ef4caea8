//! The paper's navigator: fuzzy control toward an actual or a virtual target,
//! switched by the sum of turned angles (§2; ALGORITHM.md §1, §4).
//!
//! The switching rule is the Pledge maze algorithm in smooth fuzzy form:
//! when the way ahead is blocked, the target is shifted — clockwise or
//! counter-clockwise, fixed for the episode — toward the tangent of the wall,
//! and the shift δ keeps integrating as the robot follows the wall. The robot
//! returns to the real target only when nothing is ahead **and** the counter
//! is back at zero (`s·δ ≤ ε`), not merely when the goal direction looks free.
//! That is what gets it out of snails and nested cul-de-sacs: the paper's
//! "−360°, then 180 + 90 + 90° of compensation" (Fig. 2) is δ rising to
//! +360° here (counter-clockwise positive) and coming back.
//!
//! `leave_rule = heading_only` is the ablation that leaves as soon as the
//! virtual target points at the real one again modulo 360° — it loops in the
//! snail, which is why the counter matters.

use super::wall_follow::{ShiftBearings, desired_bearing, shift_toward, wall_side};
use super::{Controller, Decision, Mode, Observation, Telemetry};
use crate::fuzzy::{Flc, FuzzyParams};
use crate::geometry::{atan2, deg, wrap_angle};
use crate::validation::Validator;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// When the navigator goes back to the real target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LeaveRule {
    /// The paper's: the way ahead is free and the turn counter is back at zero (`s·δ ≤ ε`).
    Pledge,
    /// Ablation: the virtual target points at the real one again modulo 360° (`|wrap δ| ≤ ε`).
    HeadingOnly,
}

/// Parameters of the actual–virtual target switch. Radians and seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SwitchingParams {
    /// An episode starts when F reaches this grade (0.01).
    pub trigger_front: f64,
    /// …or when the front-side region on the target's side reaches this grade (0.5).
    pub trigger_side_front: f64,
    /// Largest rate of the target shift (30°/s).
    pub shift_rate: f64,
    /// Shift bearing for F (90°).
    pub bearing_front: f64,
    /// Shift bearing for the wall-side front region (45°).
    pub bearing_wall_front: f64,
    /// Compensation bearing when the wall is lost (45°, applied against the sense).
    pub bearing_lost: f64,
    /// Veer-off bearing when too close to the wall (30°).
    pub bearing_close: f64,
    /// ε of the leave rule (20°).
    pub leave_tolerance: f64,
    /// An episode lasts at least this long… (2 s)
    pub min_episode_time: f64,
    /// …unless |δ| has exceeded this (10°).
    pub min_episode_shift: f64,
    /// No new episode this soon after leaving one (1 s).
    pub retrigger_cooldown: f64,
    /// The leave rule.
    pub leave_rule: LeaveRule,
}

impl Default for SwitchingParams {
    fn default() -> Self {
        SwitchingParams {
            trigger_front: 0.01,
            trigger_side_front: 0.5,
            shift_rate: deg(30.0),
            bearing_front: deg(90.0),
            bearing_wall_front: deg(45.0),
            bearing_lost: deg(45.0),
            bearing_close: deg(30.0),
            leave_tolerance: deg(20.0),
            min_episode_time: 2.0,
            min_episode_shift: deg(10.0),
            retrigger_cooldown: 1.0,
            leave_rule: LeaveRule::Pledge,
        }
    }
}

/// Bounds of the tunable switching fields, `(name, lo, hi)`.
pub const SWITCHING_BOUNDS: [(&str, f64, f64); 11] = [
    ("trigger_front", 0.001, 0.9),
    ("trigger_side_front", 0.05, 1.0),
    ("shift_rate", deg(5.0), deg(180.0)),
    ("bearing_front", deg(30.0), deg(150.0)),
    ("bearing_wall_front", 0.0, deg(90.0)),
    ("bearing_lost", 0.0, deg(90.0)),
    ("bearing_close", 0.0, deg(90.0)),
    ("leave_tolerance", deg(0.5), deg(45.0)),
    ("min_episode_time", 0.0, 20.0),
    ("min_episode_shift", 0.0, deg(90.0)),
    ("retrigger_cooldown", 0.0, 20.0),
];

impl SwitchingParams {
    /// The tunable fields in [`SWITCHING_BOUNDS`] order.
    pub fn values(&self) -> [f64; 11] {
        [
            self.trigger_front,
            self.trigger_side_front,
            self.shift_rate,
            self.bearing_front,
            self.bearing_wall_front,
            self.bearing_lost,
            self.bearing_close,
            self.leave_tolerance,
            self.min_episode_time,
            self.min_episode_shift,
            self.retrigger_cooldown,
        ]
    }

    fn bearings(&self) -> ShiftBearings {
        ShiftBearings {
            front: self.bearing_front,
            wall_front: self.bearing_wall_front,
            lost: self.bearing_lost,
            close: self.bearing_close,
        }
    }
}

/// Everything the navigator is parameterised by; the GA tunes these.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NavigatorParams {
    /// The fuzzy controller.
    pub fuzzy: FuzzyParams,
    /// The target switch.
    pub switching: SwitchingParams,
}

impl NavigatorParams {
    /// Validates every field (pointers `/fuzzy/...`, `/switching/...`).
    pub fn validate(&self, v: &mut Validator) {
        self.fuzzy.validate(v, "/fuzzy");
        for ((name, lo, hi), value) in SWITCHING_BOUNDS.iter().zip(self.switching.values()) {
            v.in_range(value, *lo, *hi, &format!("/switching/{name}"), name);
        }
    }
}

/// The navigator's state for one episode.
#[derive(Debug, Clone)]
pub struct GeneticFuzzy {
    p: SwitchingParams,
    bearings: ShiftBearings,
    flc: Flc,
    mode: Mode,
    sense: i8,
    delta: f64,
    episode_max_shift: f64,
    turn_sum: f64,
    prev_heading: Option<f64>,
    entered_at: f64,
    left_at: f64,
}

impl GeneticFuzzy {
    /// A navigator with validated parameters.
    pub fn new(params: NavigatorParams) -> Self {
        GeneticFuzzy {
            p: params.switching,
            bearings: params.switching.bearings(),
            flc: Flc::new(params.fuzzy),
            mode: Mode::Real,
            sense: 0,
            delta: 0.0,
            episode_max_shift: 0.0,
            turn_sum: 0.0,
            prev_heading: None,
            entered_at: 0.0,
            left_at: f64::NEG_INFINITY,
        }
    }
}

impl Controller for GeneticFuzzy {
    fn sensing_range(&self) -> f64 {
        self.flc.params().obstacle_range
    }

    fn decide(&mut self, obs: &Observation<'_>) -> Decision {
        let p = self.p;
        let heading = obs.pose.theta;
        if let Some(prev) = self.prev_heading {
            self.turn_sum += wrap_angle(heading - prev);
        }
        self.prev_heading = Some(heading);
        let real_bearing = atan2(obs.goal.y - obs.pose.y, obs.goal.x - obs.pose.x);
        let g = self.flc.grades(obs.ranges);
        let u_real = wrap_angle(real_bearing - heading);

        if self.mode == Mode::Real && obs.t - self.left_at >= p.retrigger_cooldown {
            let blocked = g.f >= p.trigger_front
                || (u_real <= 0.0 && g.rf >= p.trigger_side_front)
                || (u_real >= 0.0 && g.lf >= p.trigger_side_front);
            if blocked {
                let (left, right) = (g.l + g.lf, g.r + g.rf);
                self.sense = if (left - right).abs() < 1e-9 {
                    if u_real >= 0.0 { 1 } else { -1 }
                } else if left > right {
                    -1 // clockwise: keep the wall on the left
                } else {
                    1 // counter-clockwise: keep the wall on the right
                };
                self.mode = Mode::Virtual;
                self.delta = 0.0;
                self.episode_max_shift = 0.0;
                self.turn_sum = 0.0;
                self.entered_at = obs.t;
            }
        }

        if self.mode == Mode::Virtual {
            let desired = desired_bearing(&g, self.sense, &self.bearings);
            self.delta = shift_toward(
                self.delta,
                heading,
                real_bearing,
                desired,
                p.shift_rate * obs.dt,
            );
            self.episode_max_shift = self.episode_max_shift.max(self.delta.abs());
            let (wall_front, _) = wall_side(&g, self.sense);
            let way_free = g.f < p.trigger_front && wall_front < p.trigger_side_front;
            let counter_home = match p.leave_rule {
                LeaveRule::Pledge => f64::from(self.sense) * self.delta <= p.leave_tolerance,
                LeaveRule::HeadingOnly => wrap_angle(self.delta).abs() <= p.leave_tolerance,
            };
            let long_enough = obs.t - self.entered_at >= p.min_episode_time
                || self.episode_max_shift > p.min_episode_shift;
            if way_free && counter_home && long_enough {
                self.mode = Mode::Real;
                self.delta = 0.0;
                self.left_at = obs.t;
            }
        }

        let target_angle = wrap_angle(real_bearing + self.delta - heading);
        let prefer = if self.mode == Mode::Virtual {
            self.sense
        } else {
            0
        };
        let out = self.flc.infer_preferring(target_angle, &g, prefer);
        Decision {
            v: out.speed,
            omega: out.omega,
            telemetry: Telemetry {
                grades: g,
                mode: self.mode,
                sense: if self.mode == Mode::Virtual {
                    self.sense
                } else {
                    0
                },
                delta: self.delta,
                turn_sum: self.turn_sum,
                target_angle,
                steer: out.steer,
            },
        }
    }
}
