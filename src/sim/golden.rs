//! Golden checksums of whole trajectories: the guard that lets the hot loop
//! be optimised without changing a single bit of what it produces.
//!
//! Every built-in world × seeds 1–3 × both sonar models (single ray, 5-ray
//! cone) × both controllers, plus round-robin firing and a grid-and-disc
//! world, is run with a `Vec<Sample>` observer. Two FNV-1a hashes are
//! pinned: one of the NDJSON (`serde_json` per sample, what clients see) and
//! one of the raw IEEE bits of every sample field and every metric (stricter:
//! the wire rounds to 1e-6). The same episodes are also run with the `()`
//! observer, which must report identical metrics. If a change to behaviour is
//! intended, the new values are printed by the failing assertion.

use super::{EpisodeReport, ObserveFn, Outcome, Sample, run_episode};
use crate::builtin;
use crate::nav::{ControllerConfig, PureFuzzyParams};
use crate::robot::RobotSpec;
use crate::scenario::ScenarioSpec;
use crate::world::{GridSpec, ObstacleSpec};
use std::ops::ControlFlow;

/// 64-bit FNV-1a: tiny, stable across Rust versions (unlike `DefaultHasher`).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f(&mut self, x: f64) {
        self.bytes(&x.to_bits().to_le_bytes());
    }
}

fn hash_sample_bits(h: &mut Fnv, s: &Sample) {
    for x in [s.t, s.x, s.y, s.theta, s.v, s.omega] {
        h.f(x);
    }
    for r in s.ranges {
        h.f(r.unwrap_or(-1.0));
    }
    let g = s.grades;
    for x in [g.r, g.rf, g.f, g.lf, g.l, g.no] {
        h.f(x);
    }
    h.bytes(&[s.mode as u8, s.sense as u8]);
    for x in [s.delta, s.turn_sum, s.target_angle, s.steer, s.clearance] {
        h.f(x);
    }
}

fn hash_report(h: &mut Fnv, r: &EpisodeReport) {
    h.bytes(r.outcome.map_or("none", |o| o.as_str()).as_bytes());
    let m = r.metrics;
    h.bytes(&m.steps.to_le_bytes());
    h.bytes(&m.virtual_episodes.to_le_bytes());
    for x in [
        m.time_s,
        m.path_length_m,
        m.total_turn_rad,
        m.min_clearance_m,
        m.mean_clearance_m,
        m.stall_time_s,
        m.effort_m,
        m.max_abs_delta_rad,
        m.final_goal_distance_m,
    ] {
        h.f(x);
    }
}

/// A small grid maze with a disc in it: covers grid rectangles and circles.
fn grid_and_disc() -> ScenarioSpec {
    let rows = [
        "################",
        "#..............#",
        "#..............#",
        "#....######....#",
        "#.........#....#",
        "#.........#....#",
        "#..............#",
        "#..............#",
        "################",
    ];
    let mut spec = builtin::builtin("open").expect("built in");
    spec.name = Some("grid".into());
    spec.world.grid = Some(GridSpec {
        cell: 0.5,
        origin: [-4.0, -1.0],
        rows: rows.iter().map(|r| r.to_string()).collect(),
    });
    spec.world.obstacles = vec![ObstacleSpec::Circle {
        center: [1.5, 1.2],
        radius: 0.3,
    }];
    spec.start.x = -2.5;
    spec.start.y = -0.2;
    spec.start.theta = 0.3;
    spec.goal.x = 2.0;
    spec.goal.y = 2.3;
    spec
}

fn cases() -> Vec<(ScenarioSpec, ControllerConfig, u64)> {
    let robots = [
        None,
        Some(RobotSpec {
            beam_rays: Some(1),
            ..RobotSpec::default()
        }),
    ];
    let controllers = [
        ControllerConfig::default(),
        ControllerConfig::PureFuzzy(PureFuzzyParams::default()),
    ];
    let mut worlds = builtin::all();
    worlds.push(grid_and_disc());
    let mut out = Vec::new();
    for world in &worlds {
        for robot in &robots {
            for controller in &controllers {
                for seed in 1..=3 {
                    let mut spec = world.clone();
                    spec.robot = robot.clone();
                    out.push((spec, controller.clone(), seed));
                }
            }
        }
    }
    for name in ["snail", "dead-end"] {
        let mut spec = builtin::builtin(name).expect("built in");
        spec.robot = Some(RobotSpec {
            round_robin: Some(true),
            ..RobotSpec::default()
        });
        out.push((spec, ControllerConfig::default(), 7));
    }
    out
}

const MAX_STEPS: u64 = 30_000;

#[test]
fn trajectories_match_the_golden_checksums() {
    let mut ndjson = Fnv::new();
    let mut bits = Fnv::new();
    let mut steps = 0;
    for (spec, controller, seed) in cases() {
        let scenario = spec.build().expect("valid");
        let mut samples: Vec<Sample> = Vec::new();
        let report = run_episode(
            &scenario,
            controller.instantiate().as_mut(),
            seed,
            MAX_STEPS,
            &mut samples,
        );
        for s in &samples {
            ndjson.bytes(serde_json::to_string(s).expect("serialises").as_bytes());
            ndjson.bytes(b"\n");
            hash_sample_bits(&mut bits, s);
        }
        hash_report(&mut bits, &report);
        assert_eq!(samples.len() as u64, report.metrics.steps + 1);
        steps += report.metrics.steps;

        // Observing nothing changes nothing.
        let quiet = run_episode(
            &scenario,
            controller.instantiate().as_mut(),
            seed,
            MAX_STEPS,
            &mut (),
        );
        assert_eq!(
            quiet, report,
            "{:?} seed {seed}: the () observer diverged",
            spec.name
        );
    }
    let got = (ndjson.0, bits.0, steps);
    assert_eq!(
        got,
        (0x32ee_996d_1b04_1efe, 0x5306_030a_20f8_415b, 182_080),
        "golden trajectories changed: (ndjson, bits, steps) = ({:#018x}, {:#018x}, {})",
        got.0,
        got.1,
        got.2
    );
}

#[test]
fn an_observer_that_stops_early_sees_the_same_prefix() {
    let scenario = builtin::builtin("snail")
        .expect("built in")
        .build()
        .expect("valid");
    let controller = ControllerConfig::default();
    let mut all: Vec<Sample> = Vec::new();
    run_episode(
        &scenario,
        controller.instantiate().as_mut(),
        2,
        MAX_STEPS,
        &mut all,
    );
    let mut seen: Vec<Sample> = Vec::new();
    let mut stop = ObserveFn(|s: &Sample| {
        seen.push(s.clone());
        if seen.len() == 500 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    let report = run_episode(
        &scenario,
        controller.instantiate().as_mut(),
        2,
        MAX_STEPS,
        &mut stop,
    );
    assert_eq!(report.outcome, None::<Outcome>);
    assert_eq!(report.metrics.steps, 499);
    assert_eq!(seen[..], all[..500]);
}
