//! Determinism as a tested contract: the same scenario, controller and seed
//! give the same trajectory, byte for byte, on any thread; a golden checksum
//! pins it across changes. If a change is *meant* to alter trajectories,
//! update the checksums and say so in CHANGELOG.md.

use culdesac::builtin;
use culdesac::jobs::CHUNK_SAMPLES;
use culdesac::nav::ControllerConfig;
use culdesac::robot::RobotSpec;
use culdesac::scenario::ScenarioSpec;
use culdesac::sim::{Sample, run_episode};
use culdesac::store::codec;

/// FNV-1a, 64 bits: tiny, stable, good enough to notice any changed byte.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn samples(spec: &ScenarioSpec, seed: u64) -> Vec<Sample> {
    let scenario = spec.build().expect("valid");
    let mut controller = ControllerConfig::default().instantiate();
    let mut samples: Vec<Sample> = Vec::new();
    run_episode(&scenario, controller.as_mut(), seed, 30_000, &mut samples);
    samples
}

fn ndjson(spec: &ScenarioSpec, seed: u64) -> Vec<u8> {
    let samples = samples(spec, seed);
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

/// (world, seed, robot overrides, expected (samples, FNV-1a of the NDJSON))
type GoldenCase = (&'static str, u64, Option<RobotSpec>, (usize, u64));

fn golden_cases() -> [GoldenCase; 3] {
    let single_ray_round_robin = RobotSpec {
        beam_rays: Some(1),
        round_robin: Some(true),
        ..RobotSpec::default()
    };
    [
        ("snail", 7, None, GOLDEN[0]),
        ("dead-end", 3, None, GOLDEN[1]),
        ("recursive-u", 1, Some(single_ray_round_robin), GOLDEN[2]),
    ]
}

#[test]
fn golden_trajectories_are_unchanged() {
    let mut report = Vec::new();
    for (world, seed, robot, expected) in golden_cases() {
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

/// What the service stores (issue 17's compact chunks of 256 samples, the
/// worker's chunking) reads back as exactly the golden text.
#[test]
fn golden_trajectories_survive_storage_byte_for_byte() {
    for (world, seed, robot, (lines, hash)) in golden_cases() {
        let mut spec = builtin::builtin(world).expect("built-in");
        spec.robot = robot;
        let samples = samples(&spec, seed);
        let mut served = Vec::new();
        let mut stored = 0;
        for chunk in samples.chunks(CHUNK_SAMPLES) {
            let bytes = codec::encode(chunk);
            assert_eq!(codec::format_of(&bytes).unwrap(), codec::FORMAT_COLUMNS);
            stored += bytes.len();
            served.extend_from_slice(&codec::to_ndjson(&bytes).expect("decodes"));
        }
        assert_eq!(samples.len(), lines, "{world}");
        assert_eq!(fnv1a(&served), hash, "{world}: the served text changed");
        assert!(served == ndjson(&spec, seed), "{world}");
        assert!(
            stored * 8 < served.len(),
            "{world}: {stored} bytes stored for {} of text",
            served.len()
        );
    }
}
