//! The fuzzy wall-follow primitive: the paper's missing "amount of target
//! shift" output (ALGORITHM.md §4), shared by the navigator and by every
//! baseline that follows walls, so that comparisons differ only in when they
//! start, which side they keep and when they leave.
//!
//! Each cycle a desired bearing of the virtual target, relative to the
//! heading, is the grade-weighted average of five consequents (same output
//! sets as the steering, Fig. 5a), for shift sense `s` (+1 counter-clockwise,
//! wall kept on the right; −1 clockwise, wall on the left):
//!
//! | grade | bearing | meaning |
//! |---|---|---|
//! | F | s·`front` | wall ahead: turn away |
//! | WF | s·`wall_front` | wall converging on the followed side |
//! | WS | 0 | wall alongside: hold |
//! | NO | −s·`lost` | wall lost (opening, convex corner): turn back toward it |
//! | max(0, 2·WS − 1) | s·`close` | too close to the wall: veer off |
//!
//! The virtual bearing then moves toward it at a bounded rate ("smooth
//! shift"), which keeps the virtual target within reach of the heading so the
//! accumulated shift δ integrates the real turning.

use crate::fuzzy::Grades;
use crate::geometry::wrap_angle;

/// The consequent bearings of the shift rules, radians (all ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftBearings {
    /// For F.
    pub front: f64,
    /// For the wall-side front region.
    pub wall_front: f64,
    /// For NO (applied with the opposite sense).
    pub lost: f64,
    /// For "too close".
    pub close: f64,
}

/// The followed wall's front and side grades for sense `s`.
#[inline]
pub fn wall_side(grades: &Grades, sense: i8) -> (f64, f64) {
    if sense > 0 {
        (grades.rf, grades.r)
    } else {
        (grades.lf, grades.l)
    }
}

/// The desired virtual bearing relative to the heading (radians).
#[inline]
pub fn desired_bearing(grades: &Grades, sense: i8, b: &ShiftBearings) -> f64 {
    let s = f64::from(sense);
    let (wf, ws) = wall_side(grades, sense);
    let close = (2.0 * ws - 1.0).max(0.0);
    let weights = [grades.f, wf, ws, grades.no, close];
    let bearings = [s * b.front, s * b.wall_front, 0.0, -s * b.lost, s * b.close];
    let den: f64 = weights.iter().sum();
    if den <= 0.0 {
        return 0.0;
    }
    weights
        .iter()
        .zip(bearings)
        .map(|(w, u)| w * u)
        .sum::<f64>()
        / den
}

/// Moves δ so that the virtual bearing `real_bearing + δ` approaches
/// `heading + desired`, by at most `max_step`. Returns the new δ (unwrapped).
#[inline]
pub fn shift_toward(
    delta: f64,
    heading: f64,
    real_bearing: f64,
    desired: f64,
    max_step: f64,
) -> f64 {
    let err = wrap_angle(heading + desired - (real_bearing + delta));
    delta + err.clamp(-max_step, max_step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::deg;

    const B: ShiftBearings = ShiftBearings {
        front: deg(90.0),
        wall_front: deg(45.0),
        lost: deg(45.0),
        close: deg(30.0),
    };

    #[test]
    fn a_wall_ahead_turns_away_in_the_shift_sense() {
        let g = Grades {
            f: 1.0,
            ..Grades::default()
        };
        assert!((desired_bearing(&g, 1, &B) - deg(90.0)).abs() < 1e-12);
        assert!((desired_bearing(&g, -1, &B) + deg(90.0)).abs() < 1e-12);
    }

    #[test]
    fn a_lost_wall_turns_back_toward_it() {
        let g = Grades {
            no: 1.0,
            ..Grades::default()
        };
        assert!((desired_bearing(&g, 1, &B) + deg(45.0)).abs() < 1e-12);
    }

    #[test]
    fn the_shift_is_rate_limited() {
        let d = shift_toward(0.0, 0.0, 0.0, deg(90.0), deg(3.0));
        assert!((d - deg(3.0)).abs() < 1e-12);
    }
}
