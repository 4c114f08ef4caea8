//! The paper's figures, reproduced: outcomes and shapes on the built-in
//! worlds of ALGORITHM.md §6, over several noise seeds (sensor noise is on
//! by default, σ = 5 mm).

use culdesac::builtin;
use culdesac::geometry::to_deg;
use culdesac::nav::{ControllerConfig, LeaveRule, NavigatorParams, PureFuzzyParams};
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

#[test]
fn the_heading_only_leave_rule_loops_in_the_snail_where_the_turn_counter_escapes() {
    let mut looped = 0;
    for seed in SEEDS {
        let (ablation, _) = run("snail", &heading_only(), seed);
        let (pledge, _) = run("snail", &navigator(), seed);
        assert_eq!(
            pledge.outcome,
            Some(Outcome::ReachedGoal),
            "pledge, seed {seed}"
        );
        if ablation.outcome == Some(Outcome::LimitCycle) {
            looped += 1;
        }
    }
    assert!(
        looped >= 3,
        "the heading-only rule looped in only {looped} of 5 seeds"
    );
}

#[test]
fn in_the_snail_the_shift_climbs_to_a_full_counter_clockwise_turn_before_the_exit() {
    // Fig. 2: −360° in the paper's clockwise-positive convention is +360° here.
    let mut full_turns = 0;
    for seed in SEEDS {
        let (report, samples) = run("snail", &navigator(), seed);
        assert_eq!(report.outcome, Some(Outcome::ReachedGoal));
        let (_, peak) = delta_range_deg(&samples);
        if (320.0..=400.0).contains(&peak) {
            full_turns += 1;
            // …and the counter comes back down before the robot heads for the goal.
            let last = samples.last().expect("samples");
            assert!(
                to_deg(last.delta).abs() < 30.0,
                "seed {seed}: δ ends at {}",
                to_deg(last.delta)
            );
        }
    }
    assert!(
        full_turns >= 3,
        "only {full_turns} of 5 seeds escaped the snail by a full turn"
    );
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
