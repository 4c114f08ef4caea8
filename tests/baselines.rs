//! Each baseline does what its definition says, on a world made to show it.

use culdesac::builtin;
use culdesac::nav::{ControllerKind, ControllerSpec, Mode};
use culdesac::sim::{Outcome, Sample, run_episode};

fn run(world: &str, kind: ControllerKind, seed: u64) -> (Option<Outcome>, Vec<Sample>) {
    let scenario = builtin::builtin(world).unwrap().build().unwrap();
    let config = ControllerSpec { kind, params: None }.build().unwrap();
    let mut controller = config.instantiate();
    let mut samples = Vec::new();
    let report = run_episode(&scenario, controller.as_mut(), seed, 30_000, &mut samples);
    (report.outcome, samples)
}

/// (start index, leave index) of every wall-following episode.
fn episodes(samples: &[Sample]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, w) in samples.windows(2).enumerate() {
        match (w[0].mode, w[1].mode) {
            (Mode::Real, Mode::Virtual) => start = Some(i + 1),
            (Mode::Virtual, Mode::Real) => {
                if let Some(s) = start.take() {
                    out.push((s, i + 1));
                }
            }
            _ => {}
        }
    }
    out
}

fn goal_distance(world: &str, s: &Sample) -> f64 {
    let g = builtin::builtin(world).unwrap().goal;
    ((s.x - g.x).powi(2) + (s.y - g.y).powi(2)).sqrt()
}

#[test]
fn bug2_leaves_the_wall_on_the_start_goal_line() {
    // long-wall: start (0, 0), goal (0, 4.5): the m-line is x = 0.
    let (outcome, samples) = run("long-wall", ControllerKind::Bug2, 1);
    assert_eq!(outcome, Some(Outcome::ReachedGoal));
    let eps = episodes(&samples);
    assert!(!eps.is_empty());
    for (_, leave) in eps {
        let s = &samples[leave];
        assert!(s.x.abs() <= 0.15 + 0.01, "left the wall at x = {:.3}", s.x);
    }
}

#[test]
fn zhu_yang_follows_the_wall_until_closer_than_at_contact() {
    for world in ["u", "long-wall", "snail"] {
        let (outcome, samples) = run(world, ControllerKind::ZhuYang, 1);
        assert_eq!(outcome, Some(Outcome::ReachedGoal), "{world}");
        let eps = episodes(&samples);
        assert!(!eps.is_empty(), "{world}: the robot never followed a wall");
        for (start, leave) in eps {
            let at_contact = goal_distance(world, &samples[start]);
            let at_leave = goal_distance(world, &samples[leave]);
            assert!(
                at_leave < at_contact - 0.1 + 1e-3,
                "{world}: left at {at_leave:.2} m, contact at {at_contact:.2} m"
            );
        }
    }
}

#[test]
fn bug1_goes_all_the_way_round_before_leaving_at_the_closest_point() {
    let (outcome, samples) = run("u", ControllerKind::Bug1, 1);
    assert_eq!(outcome, Some(Outcome::ReachedGoal));
    let (start, leave) = episodes(&samples)[0];
    let hit = (samples[start].x, samples[start].y);
    let mut travelled = 0.0;
    let mut came_back = false;
    for w in samples[start..leave].windows(2) {
        travelled += ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt();
        if travelled > 1.5 && ((w[1].x - hit.0).powi(2) + (w[1].y - hit.1).powi(2)).sqrt() < 0.3 {
            came_back = true;
        }
    }
    assert!(came_back, "Bug1 left before completing the circuit");
    let closest = samples[start..leave]
        .iter()
        .map(|s| goal_distance("u", s))
        .fold(f64::INFINITY, f64::min);
    assert!(goal_distance("u", &samples[leave]) < closest + 0.3);
}

#[test]
fn the_xu_tso_reconstruction_escapes_a_corner_but_not_the_recursive_u() {
    // The paper (§1.1, Fig. 1b): local target switching fails in a recursive U.
    let (corner, _) = run("corner", ControllerKind::XuTso, 1);
    assert_eq!(corner, Some(Outcome::ReachedGoal));
    for seed in [1, 2, 3] {
        let (nested, _) = run("recursive-u", ControllerKind::XuTso, seed);
        assert_ne!(nested, Some(Outcome::ReachedGoal), "seed {seed}");
    }
}

#[test]
fn the_binary_grades_ablation_still_escapes_but_turns_more() {
    let (outcome, ablation) = run("u", ControllerKind::BinaryGrades, 1);
    assert_eq!(outcome, Some(Outcome::ReachedGoal));
    let (_, graded) = run("u", ControllerKind::GeneticFuzzy, 1);
    let turning = |s: &[Sample]| {
        s.windows(2)
            .map(|w| (w[1].theta - w[0].theta).abs().min(1.0))
            .sum::<f64>()
    };
    assert!(turning(&ablation) > turning(&graded));
}

#[test]
fn every_kind_parses_with_default_params_and_round_trips() {
    for kind in ControllerKind::ALL {
        let config = ControllerSpec { kind, params: None }.build().unwrap();
        assert_eq!(config.kind(), kind);
        assert_eq!(config.to_spec().build().unwrap(), config);
    }
}
