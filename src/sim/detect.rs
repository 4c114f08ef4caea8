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
//!
//! Both run every step, so the cycle detector is written for that: the robot
//! stays in one state for many steps (a 0.25 m cell at a few cm per step), so
//! the record of the current state is held outside the map and the map is
//! touched only when the state changes; the map hashes its small integer keys
//! with a multiply–rotate hash instead of SipHash (no untrusted keys here, and
//! the map is never iterated, so the hasher cannot affect any result).

use crate::geometry::{PI, Point, floor_to_i64};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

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

/// A discretised state: cell column, cell row, heading bin.
type State = (i64, i64, u8);
/// Passes through a state so far, and the odometer when last inside it.
type Passes = (u32, f64);

/// A never-inside record.
const NEW_STATE: Passes = (0, f64::NEG_INFINITY);

/// FxHash-style hasher for [`State`] keys: one rotate, xor and multiply per
/// word. Deterministic (no random seed), which is fine: keys are cell indices
/// computed by the simulator, not attacker-chosen.
#[derive(Debug, Clone, Copy, Default)]
struct StateHasher(u64);

impl StateHasher {
    #[inline]
    fn add(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

impl Hasher for StateHasher {
    #[inline]
    fn finish(&self) -> u64 {
        // The multiply leaves the low bits weakest; hashbrown indexes buckets
        // with them, so bring the well-mixed high bits down.
        self.0.rotate_left(26)
    }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.add(u64::from(b));
        }
    }
    #[inline]
    fn write_u8(&mut self, i: u8) {
        self.add(u64::from(i));
    }
    #[inline]
    fn write_i64(&mut self, i: i64) {
        self.add(i as u64);
    }
}

/// Limit-cycle detector.
#[derive(Debug, Clone)]
pub struct CycleDetector {
    best_distance: f64,
    travel: f64,
    travel_since_progress: f64,
    /// Per state left behind: its passes. The state the robot is in lives in
    /// `current` instead; together they are the whole record.
    passes: HashMap<State, Passes, BuildHasherDefault<StateHasher>>,
    /// The state of the last update and its record.
    current: Option<(State, Passes)>,
    most_entries: u32,
}

impl CycleDetector {
    /// Starts with the initial goal distance.
    pub fn new(goal_distance: f64) -> Self {
        CycleDetector {
            best_distance: goal_distance,
            travel: 0.0,
            travel_since_progress: 0.0,
            passes: HashMap::default(),
            current: None,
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
            self.current = None;
            self.most_entries = 0;
        }
        let bins = HEADING_BINS as i64;
        let bin = floor_to_i64((theta + PI / HEADING_BINS) / (2.0 * PI) * HEADING_BINS);
        let state = (
            floor_to_i64(p.x / CELL),
            floor_to_i64(p.y / CELL),
            bin.rem_euclid(bins) as u8,
        );
        let travel = self.travel;
        let record = match &mut self.current {
            Some((s, record)) if *s == state => record,
            current => {
                if let Some((s, record)) = current.take() {
                    self.passes.insert(s, record);
                }
                let record = self.passes.remove(&state).unwrap_or(NEW_STATE);
                &mut current.insert((state, record)).1
            }
        };
        let (count, last_seen) = (&mut record.0, &mut record.1);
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

    /// The detector as first written: every update through a SipHash map.
    struct Reference {
        best_distance: f64,
        travel: f64,
        travel_since_progress: f64,
        passes: std::collections::HashMap<(i64, i64, u8), (u32, f64)>,
        most_entries: u32,
    }

    impl Reference {
        fn update(&mut self, p: Point, theta: f64, goal_distance: f64, moved: f64) -> bool {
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

    #[test]
    fn the_cached_detector_answers_exactly_like_the_plain_map() {
        // Random walks mixing tiny steps, cell crossings, lap-long jumps inside
        // one cell's neighbourhood, heading spins and occasional progress.
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for walk in 0..40 {
            let mut fast = CycleDetector::new(50.0);
            let mut slow = Reference {
                best_distance: 50.0,
                travel: 0.0,
                travel_since_progress: 0.0,
                passes: Default::default(),
                most_entries: 0,
            };
            let (mut px, mut py, mut theta, mut goal) = (0.0, 0.0, 0.0, 50.0);
            for step in 0..20_000 {
                let moved = match (next() * 10.0) as u32 {
                    0 => 1.5 * next(), // may exceed a lap without leaving the cell
                    1 => 0.0,
                    _ => 0.01 * next(),
                };
                let a = next() * 2.0 * PI;
                px = (px + moved * libm::cos(a)) % 3.0;
                py = (py + moved * libm::sin(a)) % 3.0;
                theta = crate::geometry::wrap_angle(theta + (next() - 0.5) * 0.8);
                if next() < 0.001 {
                    goal -= 0.2;
                }
                let p = Point::new(px, py);
                assert_eq!(
                    fast.update(p, theta, goal, moved),
                    slow.update(p, theta, goal, moved),
                    "walk {walk}, step {step}"
                );
                assert_eq!(
                    fast.most_entries, slow.most_entries,
                    "walk {walk}, step {step}"
                );
            }
        }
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
