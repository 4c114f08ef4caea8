//! The fuzzy logic controller of the paper (§2.1–2.2): 18 rules (Table 1),
//! zero-order Sugeno outputs (Eq. 1 and 2), written by hand — an inference is
//! a few dozen multiply-adds, about 50 ns.
//!
//! Readings of the paper (ALGORITHM.md §3; the project's `docs/PAPER.md`):
//! - Target direction `u` (relative to the heading, CCW positive) has three
//!   grades: `ur = clamp(−u/s)`, `uf = max(0, 1 − |u|/s)`, `ul = clamp(u/s)`
//!   with `s = target_saturation` (90°), saturating beyond ±s. Near ±180°
//!   the side is kept from the previous cycle (hysteresis) so it does not chatter.
//! - Obstacle position is not one averaged angle but per-sonar proximity
//!   `p_i = clamp((r_max − d_i)/(r_max − d_min))`, region grade
//!   `max_i W[i][region]·p_i` with the paper's sonar groups as weights
//!   (1 = core, `overlap_weight` = overlap) and `NO = 1 − max_i p_i`.
//!   `binary_grades` replaces `p_i` by seen/not-seen (an ablation).
//! - Steering and speed labels are separate enums (the paper's "L" means left
//!   in one column and low in the other). Steering output is a heading
//!   set-point relative to the current heading, re-issued every cycle:
//!   `ω = clamp(Y / heading_time_constant, ±max_turn_rate)`.
//! - Rule 9 (`uf & F → straight, low`) drives into a wall dead ahead; with
//!   `front_tiebreak` it turns toward the freer side instead (or, while the
//!   navigator follows a wall, away from it: see [`Flc::infer_preferring`]).

use crate::geometry::{PI, deg};
use crate::robot::SONAR_COUNT;
use crate::validation::Validator;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Obstacle regions, in the order of the paper: R, RF, F, LF, L.
pub const REGIONS: usize = 5;
/// Region index: right.
pub const R: usize = 0;
/// Region index: right-front.
pub const RF: usize = 1;
/// Region index: front.
pub const F: usize = 2;
/// Region index: left-front.
pub const LF: usize = 3;
/// Region index: left.
pub const L: usize = 4;

/// Parameters of the fuzzy controller. Angles in radians, distances in
/// metres, speeds in m/s, times in seconds. Every field has a default (see
/// [`FuzzyParams::default`]) and bounds ([`FuzzyParams::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FuzzyParams {
    /// The sonar clip `r_max`: beyond it nothing is seen (paper: 0.30 m).
    pub obstacle_range: f64,
    /// Distance at which proximity saturates at 1 (`d_min`, 0.10 m: the sonar's minimum range).
    pub proximity_floor: f64,
    /// Weight of a sonar in a neighbouring region (0.5).
    pub overlap_weight: f64,
    /// Target angle at which `ur`/`ul` saturate (90°).
    pub target_saturation: f64,
    /// Half-width of the band around ±180° where the target side is held (20°).
    pub side_hysteresis: f64,
    /// `|c_rf| = |c_lf|`: steering for the front-side labels (25°).
    pub steer_front_side: f64,
    /// `|c_r| = |c_l|`: steering for the side labels (60°).
    pub steer_side: f64,
    /// `v_l` (0.025 m/s).
    pub speed_low: f64,
    /// `v_n` (0.05 m/s, the paper's 50 mm/s).
    pub speed_normal: f64,
    /// `v_h` (0.08 m/s).
    pub speed_high: f64,
    /// `T_h`: ω = Y / T_h (0.75 s).
    pub heading_time_constant: f64,
    /// Turn-rate limit of the controller (60°/s).
    pub max_turn_rate: f64,
    /// Rule 9 turns toward the freer side instead of driving straight.
    pub front_tiebreak: bool,
    /// Seen/not-seen grades instead of graded proximity (ablation).
    pub binary_grades: bool,
}

impl Default for FuzzyParams {
    fn default() -> Self {
        FuzzyParams {
            obstacle_range: 0.30,
            proximity_floor: 0.10,
            overlap_weight: 0.5,
            target_saturation: deg(90.0),
            side_hysteresis: deg(20.0),
            steer_front_side: deg(25.0),
            steer_side: deg(60.0),
            speed_low: 0.025,
            speed_normal: 0.05,
            speed_high: 0.08,
            heading_time_constant: 0.75,
            max_turn_rate: deg(60.0),
            front_tiebreak: true,
            binary_grades: false,
        }
    }
}

/// The inclusive bounds of each tunable field, `(name, lo, hi)`; the GA's
/// genome uses the same table.
pub const FUZZY_BOUNDS: [(&str, f64, f64); 12] = [
    ("obstacle_range", 0.15, 1.0),
    ("proximity_floor", 0.0, 0.14),
    ("overlap_weight", 0.0, 1.0),
    ("target_saturation", deg(20.0), deg(180.0)),
    ("side_hysteresis", 0.0, deg(60.0)),
    ("steer_front_side", deg(1.0), deg(90.0)),
    ("steer_side", deg(2.0), deg(120.0)),
    ("speed_low", 0.005, 0.5),
    ("speed_normal", 0.01, 0.8),
    ("speed_high", 0.01, 1.0),
    ("heading_time_constant", 0.2, 10.0),
    ("max_turn_rate", deg(5.0), deg(180.0)),
];

impl FuzzyParams {
    /// The tunable fields in [`FUZZY_BOUNDS`] order.
    pub fn values(&self) -> [f64; 12] {
        [
            self.obstacle_range,
            self.proximity_floor,
            self.overlap_weight,
            self.target_saturation,
            self.side_hysteresis,
            self.steer_front_side,
            self.steer_side,
            self.speed_low,
            self.speed_normal,
            self.speed_high,
            self.heading_time_constant,
            self.max_turn_rate,
        ]
    }

    /// Checks every field against its bounds and the orderings
    /// (`proximity_floor < obstacle_range`, `speed_low ≤ speed_normal ≤ speed_high`,
    /// `steer_front_side ≤ steer_side`). Pointers are `{prefix}/{field}`.
    pub fn validate(&self, v: &mut Validator, prefix: &str) {
        for ((name, lo, hi), value) in FUZZY_BOUNDS.iter().zip(self.values()) {
            v.in_range(value, *lo, *hi, &format!("{prefix}/{name}"), name);
        }
        v.check(
            self.proximity_floor < self.obstacle_range,
            format!("{prefix}/proximity_floor"),
            "proximity_floor must be below obstacle_range",
        );
        v.check(
            self.speed_low <= self.speed_normal && self.speed_normal <= self.speed_high,
            format!("{prefix}/speed_normal"),
            "speeds must be ordered: speed_low ≤ speed_normal ≤ speed_high",
        );
        v.check(
            self.steer_front_side <= self.steer_side,
            format!("{prefix}/steer_front_side"),
            "steer_front_side must not exceed steer_side",
        );
    }
}

/// The paper's sonar groups (ALGORITHM.md §3): `W[i][region]` for S0 (left)
/// … S7 (right), with `o` the overlap weight.
pub fn region_weights(o: f64) -> [[f64; REGIONS]; SONAR_COUNT] {
    //  R    RF   F    LF   L
    [
        [0.0, 0.0, 0.0, o, 1.0], // S0 +90
        [0.0, 0.0, 0.0, 1.0, o], // S1 +50
        [0.0, 0.0, o, 1.0, 0.0], // S2 +30
        [0.0, 0.0, 1.0, o, 0.0], // S3 +10
        [0.0, o, 1.0, 0.0, 0.0], // S4 −10
        [0.0, 1.0, o, 0.0, 0.0], // S5 −30
        [o, 1.0, 0.0, 0.0, 0.0], // S6 −50
        [1.0, o, 0.0, 0.0, 0.0], // S7 −90
    ]
}

/// Obstacle grades: the five regions and NO (no obstacle).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Grades {
    /// Right.
    pub r: f64,
    /// Right-front.
    pub rf: f64,
    /// Front.
    pub f: f64,
    /// Left-front.
    pub lf: f64,
    /// Left.
    pub l: f64,
    /// No obstacle.
    pub no: f64,
}

impl Grades {
    /// Region grades as an array in R, RF, F, LF, L order.
    #[inline]
    pub fn regions(&self) -> [f64; REGIONS] {
        [self.r, self.rf, self.f, self.lf, self.l]
    }
}

/// Steering labels of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Steer {
    Right,
    RightFront,
    Front,
    LeftFront,
    Left,
}

/// Speed labels of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Speed {
    Low,
    Normal,
    High,
}

use Speed::*;
use Steer::*;

/// Table 1: `[target][obstacle]` for target ur, uf, ul and obstacle R, RF, F,
/// LF, L, NO. Rule numbers are `6·target + obstacle + 1`.
const TABLE_1: [[(Steer, Speed); 6]; 3] = [
    // ur
    [
        (Front, Low),
        (LeftFront, Low),
        (Right, Low),
        (Right, Normal),
        (Right, High),
        (Right, High),
    ],
    // uf
    [
        (Front, Normal),
        (LeftFront, Low),
        (Front, Low), // rule 9
        (RightFront, Low),
        (Front, Normal),
        (Front, High),
    ],
    // ul
    [
        (Left, High),
        (Left, Normal),
        (Left, Low),
        (RightFront, Low),
        (Front, Low),
        (Left, High),
    ],
];

/// The output of one inference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzyOutput {
    /// Steering set-point `Y`, radians relative to the heading (Eq. 1).
    pub steer: f64,
    /// Linear speed (Eq. 2), m/s.
    pub speed: f64,
    /// Turn rate command `clamp(Y / T_h, ±max_turn_rate)`, rad/s.
    pub omega: f64,
}

/// The fuzzy controller with its precomputed tables and the target-side memory.
#[derive(Debug, Clone)]
pub struct Flc {
    params: FuzzyParams,
    weights: [[f64; REGIONS]; SONAR_COUNT],
    /// Side of the target last cycle: +1 left, −1 right.
    last_side: f64,
}

impl Flc {
    /// A controller with validated parameters.
    pub fn new(params: FuzzyParams) -> Self {
        Flc {
            weights: region_weights(params.overlap_weight),
            params,
            last_side: 1.0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &FuzzyParams {
        &self.params
    }

    /// Obstacle grades from the eight ranges (∞ = no echo).
    #[inline]
    pub fn grades(&self, ranges: &[f64; SONAR_COUNT]) -> Grades {
        let p = &self.params;
        let span = p.obstacle_range - p.proximity_floor;
        let mut g = [0.0_f64; REGIONS];
        let mut pmax: f64 = 0.0;
        for (i, &d) in ranges.iter().enumerate() {
            if d >= p.obstacle_range {
                continue;
            }
            let prox = if p.binary_grades {
                1.0
            } else {
                ((p.obstacle_range - d) / span).clamp(0.0, 1.0)
            };
            pmax = pmax.max(prox);
            for (gr, w) in g.iter_mut().zip(&self.weights[i]) {
                *gr = (*gr).max(*w * prox);
            }
        }
        Grades {
            r: g[R],
            rf: g[RF],
            f: g[F],
            lf: g[LF],
            l: g[L],
            no: 1.0 - pmax,
        }
    }

    /// The target grades `[ur, uf, ul]` for a target angle `u` ∈ (−π, π],
    /// holding the previous side inside the ±180° hysteresis band.
    #[inline]
    pub fn target_grades(&mut self, u: f64) -> [f64; 3] {
        let p = &self.params;
        let mut u = u;
        if u.abs() > PI - p.side_hysteresis && u.signum() != self.last_side && u != 0.0 {
            u = self.last_side * u.abs();
        }
        if u != 0.0 {
            self.last_side = u.signum();
        }
        let s = p.target_saturation;
        [
            (-u / s).clamp(0.0, 1.0),
            (1.0 - u.abs() / s).max(0.0),
            (u / s).clamp(0.0, 1.0),
        ]
    }

    /// One inference: Table 1 with `min` as AND, Eq. 1 and Eq. 2.
    #[inline]
    pub fn infer(&mut self, u: f64, grades: &Grades) -> FuzzyOutput {
        self.infer_preferring(u, grades, 0)
    }

    /// Like [`Flc::infer`], with the rule-9 tie-break forced toward `side`
    /// (+1 left, −1 right) when `side ≠ 0`, instead of toward the freer side.
    /// The navigator passes its shift sense while it follows a wall, so the
    /// tie-break never fights the virtual target.
    #[inline]
    pub fn infer_preferring(&mut self, u: f64, grades: &Grades, side: i8) -> FuzzyOutput {
        let target = self.target_grades(u);
        let p = &self.params;
        let obstacle = [
            grades.r, grades.rf, grades.f, grades.lf, grades.l, grades.no,
        ];
        let tiebreak = match side {
            s if s > 0 => Left,
            s if s < 0 => Right,
            _ if grades.l + grades.lf <= grades.r + grades.rf => Left,
            _ => Right,
        };
        let (mut num, mut vnum, mut den) = (0.0, 0.0, 0.0);
        for (t, row) in TABLE_1.iter().enumerate() {
            if target[t] <= 0.0 {
                continue;
            }
            for (o, &(steer, speed)) in row.iter().enumerate() {
                let w = target[t].min(obstacle[o]);
                if w <= 0.0 {
                    continue;
                }
                let steer = if p.front_tiebreak && t == 1 && o == F {
                    tiebreak
                } else {
                    steer
                };
                num += w * self.steer_constant(steer);
                vnum += w * self.speed_constant(speed);
                den += w;
            }
        }
        let (steer, speed) = if den > 0.0 {
            (num / den, vnum / den)
        } else {
            (0.0, p.speed_normal)
        };
        let omega = (steer / p.heading_time_constant).clamp(-p.max_turn_rate, p.max_turn_rate);
        FuzzyOutput {
            steer,
            speed,
            omega,
        }
    }

    #[inline]
    fn steer_constant(&self, s: Steer) -> f64 {
        let p = &self.params;
        match s {
            Right => -p.steer_side,
            RightFront => -p.steer_front_side,
            Front => 0.0,
            LeftFront => p.steer_front_side,
            Left => p.steer_side,
        }
    }

    #[inline]
    fn speed_constant(&self, s: Speed) -> f64 {
        let p = &self.params;
        match s {
            Low => p.speed_low,
            Normal => p.speed_normal,
            High => p.speed_high,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NONE: [f64; 8] = [f64::INFINITY; 8];

    #[test]
    fn a_free_way_and_a_target_ahead_go_straight_at_high_speed() {
        let mut flc = Flc::new(FuzzyParams::default());
        let g = flc.grades(&NONE);
        assert_eq!(g.no, 1.0);
        let out = flc.infer(0.0, &g);
        assert_eq!(out.steer, 0.0);
        assert_eq!(out.speed, FuzzyParams::default().speed_high);
    }

    #[test]
    fn rule_8_alone_steers_left_front_at_low_speed() {
        // Table 1, rule 8: uf & RF → LF, low. Without overlap weights S5
        // (−30°, the core RF sonar) is seen in RF only, so rule 8 is the one
        // rule that fires and Eq. 1 and 2 return its constants.
        let p = FuzzyParams {
            overlap_weight: 0.0,
            ..FuzzyParams::default()
        };
        let mut flc = Flc::new(p);
        let mut ranges = NONE;
        ranges[5] = p.proximity_floor;
        let g = flc.grades(&ranges);
        assert_eq!(
            [g.r, g.rf, g.f, g.lf, g.l, g.no],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(flc.target_grades(0.0), [0.0, 1.0, 0.0]);
        let out = flc.infer(0.0, &g);
        assert_eq!(out.steer, deg(25.0), "c_lf");
        assert_eq!(out.speed, 0.025, "v_l");
        assert_eq!(
            out.omega,
            deg(25.0) / 0.75,
            "Y / T_h, under the 60°/s limit"
        );
    }

    #[test]
    fn rules_8_and_9_mix_for_an_obstacle_right_front_seen_by_the_overlap() {
        // The paper's example with its overlap weight 0.5: S5 grades RF 1
        // and F 0.5, so rule 8 (LF, low) weighs 1 and rule 9 (its tie-break
        // toward the freer side: left, 60°; low) weighs 0.5.
        let p = FuzzyParams::default();
        let mut flc = Flc::new(p);
        let mut ranges = NONE;
        ranges[5] = p.proximity_floor;
        let g = flc.grades(&ranges);
        assert_eq!((g.rf, g.f, g.no), (1.0, 0.5, 0.0));
        let out = flc.infer(0.0, &g);
        let mixed = (1.0 * deg(25.0) + 0.5 * deg(60.0)) / 1.5;
        assert!(
            (out.steer - mixed).abs() < 1e-12,
            "{} vs {mixed}",
            out.steer
        );
        assert!((out.speed - p.speed_low).abs() < 1e-12);
    }

    #[test]
    fn the_table_is_left_right_symmetric() {
        let p = FuzzyParams {
            front_tiebreak: false,
            ..FuzzyParams::default()
        };
        let mut a = Flc::new(p);
        let mut b = Flc::new(p);
        for case in 0..50 {
            let mut r = NONE;
            for (i, x) in r.iter_mut().enumerate() {
                let v = ((case * 7 + i * 13) % 11) as f64 / 30.0;
                *x = if v < 0.3 { v } else { f64::INFINITY };
            }
            let mut mirrored = r;
            mirrored.reverse();
            let u = (case as f64 - 25.0) / 10.0;
            let oa = a.infer(u, &a.grades(&r));
            let ob = b.infer(-u, &b.grades(&mirrored));
            assert!((oa.steer + ob.steer).abs() < 1e-12, "case {case}");
            assert!((oa.speed - ob.speed).abs() < 1e-12, "case {case}");
        }
    }

    #[test]
    fn near_180_degrees_the_target_side_is_held() {
        let mut flc = Flc::new(FuzzyParams::default());
        assert_eq!(flc.target_grades(deg(170.0))[2], 1.0); // left
        assert_eq!(flc.target_grades(deg(-175.0))[2], 1.0); // still left
        assert_eq!(flc.target_grades(deg(-150.0))[0], 1.0); // out of the band: right
    }

    #[test]
    fn binary_grades_see_any_echo_as_full_proximity() {
        let p = FuzzyParams {
            binary_grades: true,
            ..FuzzyParams::default()
        };
        let flc = Flc::new(p);
        let mut r = NONE;
        r[0] = 0.29;
        assert_eq!(flc.grades(&r).l, 1.0);
    }
}
