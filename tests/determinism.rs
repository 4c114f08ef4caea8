//! Determinism as a tested contract: the same scenario, controller and seed
//! give the same trajectory, byte for byte, on any thread; a golden checksum
//! pins it across changes. If a change is *meant* to alter trajectories,
//! update the checksums and say so in CHANGELOG.md.

use culdesac::builtin;
use culdesac::nav::ControllerConfig;
use culdesac::robot::RobotSpec;
use culdesac::scenario::ScenarioSpec;
use culdesac::sim::{Sample, run_episode};

/// FNV-1a, 64 bits: tiny, stable, good enough to notice any changed byte.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn ndjson(spec: &ScenarioSpec, seed: u64) -> Vec<u8> {
    let scenario = spec.build().expect("valid");
    let mut controller = ControllerConfig::default().instantiate();
    let mut samples: Vec<Sample> = Vec::new();
    run_episode(&scenario, controller.as_mut(), seed, 30_000, &mut samples);
    let mut out = Vec::new();
    for s in &samples {
        serde_json::to_writer(&mut out, s).expect("serialise");
        out.push(b'\n');
    }
    out
}

#[test]
fn the_same_inputs_give_the_same_bytes_on_any_number_of_threads() {
    let spec = builtin::builtin("dead-end").expect("built-in");
    let reference = ndjson(&spec, 3);
    let from_threads: Vec<Vec<u8>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4).map(|_| scope.spawn(|| ndjson(&spec, 3))).collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("thread"))
            .collect()
    });
    for bytes in from_threads {
        assert!(
            bytes == reference,
            "a thread produced a different trajectory"
        );
    }
}

#[test]
fn the_noise_seed_changes_the_trajectory() {
    let spec = builtin::builtin("u").expect("built-in");
    assert_ne!(ndjson(&spec, 1), ndjson(&spec, 2));
}

#[test]
fn golden_trajectories_are_unchanged() {
    // (world, seed, robot overrides, samples, FNV-1a of the NDJSON)
    let single_ray_round_robin = RobotSpec {
        beam_rays: Some(1),
        round_robin: Some(true),
        ..RobotSpec::default()
    };
    let cases = [
        ("snail", 7, None, GOLDEN[0]),
        ("dead-end", 3, None, GOLDEN[1]),
        ("recursive-u", 1, Some(single_ray_round_robin), GOLDEN[2]),
    ];
    let mut report = Vec::new();
    for (world, seed, robot, expected) in cases {
        let mut spec = builtin::builtin(world).expect("built-in");
        spec.robot = robot;
        let bytes = ndjson(&spec, seed);
        let lines = bytes.iter().filter(|&&b| b == b'\n').count();
        report.push((world, lines, fnv1a(&bytes), expected));
    }
    let ok = report
        .iter()
        .all(|(_, lines, hash, (el, eh))| lines == el && hash == eh);
    assert!(
        ok,
        "trajectories changed; (world, samples, hash, expected (samples, hash)):\n{report:#?}"
    );
}

const GOLDEN: [(usize, u64); 3] = [
    (4903, 17_756_108_001_666_781_534),
    (5301, 749_895_065_131_314_781),
    (3379, 10_400_761_581_823_097_898),
];
