//! Failure detectors (ALGORITHM.md §8), each a small state machine fed once
//! per step:
//!
//! - **stall**: the robot stayed within [`STALL_RADIUS`] of one point for
//!   [`STALL_WINDOW`] seconds (whatever it commanded).
//! - **limit cycle**: a discretised state — a [`CELL`] × [`CELL`] square and a
//!   45° heading bin centred on the axes — was passed through on at least
//!   [`MIN_ENTRIES`] separate passes while the best distance to the goal did
//!   not improve by [`PROGRESS`] over the last [`NO_PROGRESS_TRAVEL`] metres
//!   driven. A pass counts only after [`LAP`] metres driven since the robot
//!   was last in that state, so wobbling across a cell boundary while
//!   following a wall is one pass, not many. (The prototype used 300 s at
//!   50 mm/s; a distance keeps the rule independent of speed.) Pass counts
//!   restart whenever progress is made.

use crate::geometry::{PI, Point};
use std::collections::HashMap;

/// Seconds without leaving the stall radius before a stall is declared.
pub const STALL_WINDOW: f64 = 60.0;
/// Metres.
pub const STALL_RADIUS: f64 = 0.05;
/// Side of a limit-cycle state cell, metres.
pub const CELL: f64 = 0.25;
/// Heading bins per turn.
pub const HEADING_BINS: f64 = 8.0;
/// Separate passes through one state that make a cycle.
pub const MIN_ENTRIES: u32 = 3;
/// Metres driven away from a state before coming back counts as a new pass.
pub const LAP: f64 = 1.0;
/// Goal-distance improvement that counts as progress, metres.
pub const PROGRESS: f64 = 0.1;
/// Metres driven without progress before a cycle can be declared.
pub const NO_PROGRESS_TRAVEL: f64 = 15.0;

/// Stall detector.
#[derive(Debug, Clone)]
pub struct StallDetector {
    anchor: Point,
    since: f64,
}

impl StallDetector {
    /// Starts at `p`, time `t`.
    pub fn new(p: Point, t: f64) -> Self {
        StallDetector {
            anchor: p,
            since: t,
        }
    }

    /// Feeds a position; returns true when stalled.
    pub fn update(&mut self, p: Point, t: f64) -> bool {
        if (p - self.anchor).norm() > STALL_RADIUS {
            self.anchor = p;
            self.since = t;
        }
        t - self.since >= STALL_WINDOW
    }
}

/// Limit-cycle detector.
#[derive(Debug, Clone)]
pub struct CycleDetector {
    best_distance: f64,
    travel: f64,
    travel_since_progress: f64,
    /// Per state: passes so far, and the odometer when last inside it.
    passes: HashMap<(i64, i64, u8), (u32, f64)>,
    most_entries: u32,
}

impl CycleDetector {
    /// Starts with the initial goal distance.
    pub fn new(goal_distance: f64) -> Self {
        CycleDetector {
            best_distance: goal_distance,
            travel: 0.0,
            travel_since_progress: 0.0,
            passes: HashMap::new(),
            most_entries: 0,
        }
    }

    /// Feeds the pose after a step of length `moved`; returns true on a cycle.
    pub fn update(&mut self, p: Point, theta: f64, goal_distance: f64, moved: f64) -> bool {
        self.travel += moved;
        self.travel_since_progress += moved;
        if goal_distance < self.best_distance - PROGRESS {
            self.best_distance = goal_distance;
            self.travel_since_progress = 0.0;
            self.passes.clear();
            self.most_entries = 0;
        }
        let bins = HEADING_BINS as i64;
        let bin = ((theta + PI / HEADING_BINS) / (2.0 * PI) * HEADING_BINS).floor() as i64;
        let state = (
            (p.x / CELL).floor() as i64,
            (p.y / CELL).floor() as i64,
            bin.rem_euclid(bins) as u8,
        );
        let travel = self.travel;
        let (count, last_seen) = self.passes.entry(state).or_insert((0, f64::NEG_INFINITY));
        if travel - *last_seen >= LAP {
            *count += 1;
            self.most_entries = self.most_entries.max(*count);
        }
        *last_seen = travel;
        self.travel_since_progress >= NO_PROGRESS_TRAVEL && self.most_entries >= MIN_ENTRIES
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standing_still_for_a_minute_is_a_stall() {
        let mut d = StallDetector::new(Point::new(0.0, 0.0), 0.0);
        assert!(!d.update(Point::new(0.01, 0.0), 30.0));
        assert!(d.update(Point::new(0.02, 0.0), 60.0));
    }

    #[test]
    fn circling_without_progress_is_a_limit_cycle_and_progress_is_not() {
        let mut d = CycleDetector::new(10.0);
        let mut cycled = false;
        for k in 0..2000 {
            let a = k as f64 * 0.05;
            let p = Point::new(libm::cos(a), libm::sin(a));
            cycled |= d.update(p, a + PI / 2.0, 10.0, 0.05);
        }
        assert!(cycled);
        let mut d = CycleDetector::new(100.0);
        for k in 0..2000 {
            let p = Point::new(0.0, k as f64 * 0.05);
            assert!(!d.update(p, 0.0, 100.0 - k as f64 * 0.05, 0.05));
        }
    }
}
