//! The paper's figures, reproduced: outcomes and shapes on the built-in
//! worlds of ALGORITHM.md §6, over several noise seeds (sensor noise is on
//! by default, σ = 5 mm).

use culdesac::builtin;
use culdesac::geometry::{deg, to_deg};
use culdesac::nav::{ControllerConfig, LeaveRule, Mode, NavigatorParams, PureFuzzyParams};
use culdesac::sim::{DEFAULT_MAX_STEPS, EpisodeReport, Outcome, Sample, run_episode};

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn run(world: &str, config: &ControllerConfig, seed: u64) -> (EpisodeReport, Vec<Sample>) {
    let scenario = builtin::builtin(world)
        .expect("built-in")
        .build()
        .expect("valid");
    let mut controller = config.instantiate();
    let mut samples = Vec::new();
    let report = run_episode(
        &scenario,
        controller.as_mut(),
        seed,
        DEFAULT_MAX_STEPS,
        &mut samples,
    );
    (report, samples)
}

fn navigator() -> ControllerConfig {
    ControllerConfig::default()
}

fn heading_only() -> ControllerConfig {
    let mut p = NavigatorParams::default();
    p.switching.leave_rule = LeaveRule::HeadingOnly;
    ControllerConfig::GeneticFuzzy(p)
}

fn delta_range_deg(samples: &[Sample]) -> (f64, f64) {
    let lo = samples
        .iter()
        .map(|s| s.delta)
        .fold(f64::INFINITY, f64::min);
    let hi = samples
        .iter()
        .map(|s| s.delta)
        .fold(f64::NEG_INFINITY, f64::max);
    (to_deg(lo), to_deg(hi))
}

/// The indices of the samples where the mode changes (the first sample in
/// the new mode).
fn switches(samples: &[Sample]) -> Vec<usize> {
    (1..samples.len())
        .filter(|&i| samples[i].mode != samples[i - 1].mode)
        .collect()
}

/// `s·δ` of a virtual sample: how far the counter has turned in the
/// episode's own sense (positive while following the wall, radians).
fn counter(s: &Sample) -> f64 {
    f64::from(s.sense) * s.delta
}

/// The most δ may move in one cycle: the 30°/s shift rate × 0.1 s.
const SHIFT_STEP: f64 = deg(30.0) * 0.1;
/// ε of the leave rule (docs/PAPER.md V6).
const LEAVE_TOLERANCE: f64 = deg(20.0);

#[test]
fn the_navigator_reaches_the_goal_in_every_paper_world_for_every_seed() {
    let mut failures = Vec::new();
    for world in builtin::NAMES {
        for seed in SEEDS {
            let (report, _) = run(world, &navigator(), seed);
            if report.outcome != Some(Outcome::ReachedGoal) {
                failures.push(format!("{world} seed {seed}: {:?}", report.outcome));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn pure_fuzzy_control_is_trapped_by_every_concave_obstacle() {
    let pure = ControllerConfig::PureFuzzy(PureFuzzyParams::default());
    for world in ["corner", "u", "loop", "recursive-u", "snail", "long-wall"] {
        for seed in [1, 2, 3] {
            let (report, _) = run(world, &pure, seed);
            assert_ne!(
                report.outcome,
                Some(Outcome::ReachedGoal),
                "{world} seed {seed}"
            );
        }
    }
}

#[test]
fn pure_fuzzy_control_still_reaches_the_goal_in_the_open_and_around_a_convex_box() {
    let pure = ControllerConfig::PureFuzzy(PureFuzzyParams::default());
    for world in ["open", "convex-concave"] {
        let (report, _) = run(world, &pure, 1);
        assert_eq!(report.outcome, Some(Outcome::ReachedGoal), "{world}");
    }
}

/// The sense of the first virtual-target episode: +1 counter-clockwise.
fn first_sense(samples: &[Sample]) -> i8 {
    samples
        .iter()
        .find(|s| s.mode == Mode::Virtual)
        .expect("the snail needs a virtual target")
        .sense
}

// Why the seeds of the snail differ. The robot starts inside facing 95°, the
// goal bearing is 93°: it meets the top wall almost head on, the left and
// right grades are nearly equal when the episode starts, and the 5 mm noise
// tips the sense (docs/PAPER.md V3: turn away from the more occupied side).
// Counter-clockwise (s = +1), it follows the walls the long way round — west,
// south, east, then north to the gap in the east wall — and δ climbs to a
// full turn (Fig. 2) before it comes home outside. Clockwise (s = −1), the
// top wall leads it east straight to the gap: it rounds the wall's end with
// δ at about −110° and leaves as soon as the counter is back. Which seeds
// draw which sense is fixed by the noise draws; with the defaults it is
// seed 4 that turns clockwise.
const CLOCKWISE_SNAIL_SEEDS: [u64; 1] = [4];

#[test]
fn the_heading_only_leave_rule_loops_in_the_snail_where_the_turn_counter_escapes() {
    let mut looped = Vec::new();
    for seed in SEEDS {
        let (ablation, samples) = run("snail", &heading_only(), seed);
        let (pledge, _) = run("snail", &navigator(), seed);
        assert_eq!(
            pledge.outcome,
            Some(Outcome::ReachedGoal),
            "pledge, seed {seed}"
        );
        // The rules differ only in when they leave: after a full
        // counter-clockwise turn the heading is back "on target" with the
        // counter at 360°, and heading-only leaves there, inside the trap,
        // again and again. Clockwise the counter never makes a turn, and
        // both rules leave at the same place and reach the goal.
        if first_sense(&samples) == 1 {
            assert_eq!(ablation.outcome, Some(Outcome::LimitCycle), "seed {seed}");
            looped.push(seed);
        } else {
            assert_eq!(ablation.outcome, Some(Outcome::ReachedGoal), "seed {seed}");
        }
    }
    let expected: Vec<u64> = SEEDS
        .into_iter()
        .filter(|s| !CLOCKWISE_SNAIL_SEEDS.contains(s))
        .collect();
    assert_eq!(looped, expected);
}

#[test]
fn in_the_snail_a_counter_clockwise_shift_climbs_to_a_full_turn_before_the_exit() {
    // Fig. 2: −360° in the paper's clockwise-positive convention is +360° here.
    let mut clockwise = Vec::new();
    for seed in SEEDS {
        let (report, samples) = run("snail", &navigator(), seed);
        assert_eq!(report.outcome, Some(Outcome::ReachedGoal), "seed {seed}");
        let (low, peak) = delta_range_deg(&samples);
        let leave = switches(&samples)
            .into_iter()
            .rfind(|&i| samples[i].mode == Mode::Real)
            .expect("the robot leaves the virtual target");
        let at_leave = to_deg(counter(&samples[leave - 1]));
        if first_sense(&samples) == 1 {
            assert!(
                (320.0..=400.0).contains(&peak) && low > -30.0,
                "seed {seed}: δ in {low:.0}°..{peak:.0}°"
            );
        } else {
            clockwise.push(seed);
            assert!(
                (-180.0..=-60.0).contains(&low) && peak < 30.0,
                "seed {seed}: δ in {low:.0}°..{peak:.0}°"
            );
        }
        // …and the counter comes back down before the robot heads for the
        // goal (the last leave).
        assert!(
            at_leave <= 23.0,
            "seed {seed}: left at s·δ = {at_leave:.0}°"
        );
    }
    assert_eq!(clockwise, CLOCKWISE_SNAIL_SEEDS);
}

#[test]
fn in_the_dead_end_the_shift_swings_clockwise_to_about_minus_280_degrees_and_back() {
    // Fig. 6 and Fig. 8: a clockwise excursion of −250…−300°, compensated on the way out.
    for seed in SEEDS {
        let (report, samples) = run("dead-end", &navigator(), seed);
        assert_eq!(report.outcome, Some(Outcome::ReachedGoal), "seed {seed}");
        let (low, high) = delta_range_deg(&samples);
        assert!(
            (-320.0..=-230.0).contains(&low),
            "seed {seed}: δ bottoms at {low:.0}°"
        );
        assert!(high < 60.0, "seed {seed}: δ peaks at {high:.0}°");
    }
}

#[test]
fn the_navigator_switches_to_a_virtual_target_only_where_there_is_an_obstacle() {
    let (report, samples) = run("open", &navigator(), 1);
    assert_eq!(report.outcome, Some(Outcome::ReachedGoal));
    assert_eq!(report.metrics.virtual_episodes, 0);
    assert!(samples.iter().all(|s| s.delta == 0.0));
    let (report, _) = run("u", &navigator(), 1);
    assert!(report.metrics.virtual_episodes >= 1);
}

#[test]
fn the_counter_starts_at_zero_on_taking_a_virtual_target_and_is_back_near_zero_on_leaving_it() {
    // docs/PAPER.md V2 and V5: an episode starts with δ = 0 (and the turn
    // sum at 0), and the navigator goes back to the real target only when
    // the counter is home, s·δ ≤ ε = 20°. A sample records δ after that
    // cycle's shift (at most 3°), and the cycle that leaves resets δ to 0
    // before it is recorded. So at every switch:
    //   real → virtual: the first virtual sample has |δ| ≤ 3°, turn sum 0;
    //   virtual → real: the first real sample has δ = 0, and the last
    //   virtual one s·δ ≤ 20° + 3° (the leaving cycle moved δ by ≤ 3°).
    let slack = 1e-12;
    for world in ["corner", "u", "loop", "recursive-u", "snail", "dead-end"] {
        for seed in SEEDS {
            let (_, samples) = run(world, &navigator(), seed);
            let mut leaves = 0;
            for i in switches(&samples) {
                let (before, after) = (&samples[i - 1], &samples[i]);
                let at = format!("{world} seed {seed}, t = {:.1} s", after.t);
                match after.mode {
                    Mode::Virtual => {
                        assert_ne!(after.sense, 0, "{at}");
                        assert!(after.delta.abs() <= SHIFT_STEP + slack, "{at}");
                        assert_eq!(after.turn_sum, 0.0, "{at}");
                    }
                    Mode::Real => {
                        leaves += 1;
                        assert_eq!(after.delta, 0.0, "{at}");
                        assert!(
                            counter(before) <= LEAVE_TOLERANCE + SHIFT_STEP + slack,
                            "{at}: left with s·δ = {:.1}°",
                            to_deg(counter(before))
                        );
                    }
                }
            }
            assert!(
                leaves >= 1,
                "{world} seed {seed} never left a virtual target"
            );
        }
    }
    // The check tells the leave rules apart: the heading-only ablation
    // leaves the snail with the counter a whole turn from home.
    let (_, samples) = run("snail", &heading_only(), 1);
    let worst = switches(&samples)
        .into_iter()
        .filter(|&i| samples[i].mode == Mode::Real)
        .map(|i| counter(&samples[i - 1]))
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        worst > deg(300.0),
        "heading-only left at s·δ ≤ {:.0}°",
        to_deg(worst)
    );
}
