//! Pure fuzzy control: Table 1 alone, always steering to the real target —
//! the controller the paper says limit-cycles in concave obstacles (§1).
//! With `front_tiebreak` (on by default) rule 9 turns toward the freer side,
//! so the robot shows the classic trap instead of a head-on collision.

use super::{Controller, Decision, Mode, Observation, Telemetry};
use crate::fuzzy::{Flc, FuzzyParams};
use crate::geometry::{atan2, wrap_angle};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Parameters of pure fuzzy control.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PureFuzzyParams {
    /// The fuzzy controller.
    pub fuzzy: FuzzyParams,
}

/// Pure fuzzy control for one episode.
#[derive(Debug, Clone)]
pub struct PureFuzzy {
    flc: Flc,
    turn_sum: f64,
    prev_heading: Option<f64>,
}

impl PureFuzzy {
    /// A controller with validated parameters.
    pub fn new(params: PureFuzzyParams) -> Self {
        PureFuzzy {
            flc: Flc::new(params.fuzzy),
            turn_sum: 0.0,
            prev_heading: None,
        }
    }
}

impl Controller for PureFuzzy {
    fn sensing_range(&self) -> f64 {
        self.flc.params().obstacle_range
    }

    fn decide(&mut self, obs: &Observation<'_>) -> Decision {
        let heading = obs.pose.theta;
        if let Some(prev) = self.prev_heading {
            self.turn_sum += wrap_angle(heading - prev);
        }
        self.prev_heading = Some(heading);
        let bearing = atan2(obs.goal.y - obs.pose.y, obs.goal.x - obs.pose.x);
        let u = wrap_angle(bearing - heading);
        let g = self.flc.grades(obs.ranges);
        let out = self.flc.infer(u, &g);
        Decision {
            v: out.speed,
            omega: out.omega,
            telemetry: Telemetry {
                grades: g,
                mode: Mode::Real,
                sense: 0,
                delta: 0.0,
                turn_sum: self.turn_sum,
                target_angle: u,
                steer: out.steer,
            },
        }
    }
}
