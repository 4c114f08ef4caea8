//! The shipped tuned controllers (`data/tuned/*.json`, `culdesac::tuned`)
//! against their recipe (`scripts/tuned_recipe.sh`).
//!
//! A test cannot rerun the recipe's tuning (minutes of CPU); the script does
//! that and diffs. What is checked here, cheaply:
//!
//! - the recipe's settings, at a tiny size, still give the recorded first
//!   generations bit for bit (so the GA, the fitness and the simulator the
//!   recipe relies on have not drifted);
//! - the shipped parameters score exactly the training fitness their
//!   provenance records, on the training set rebuilt from the shared maps
//!   (skipped with a `SKIPPED` line when `../shared/maps` is absent, a
//!   failure when `CI` is set, as in tests/import.rs);
//! - each tuned kind is usable as a kind and equals the shipped parameters.

use culdesac::nav::{ControllerConfig, ControllerKind, ControllerSpec, NavigatorParams};
use culdesac::scenario::ScenarioSpec;
use culdesac::tuning::{NavigationFitness, Tuning, TuningConfig};
use std::io::Write;
use std::path::Path;
use std::process::Command;

const MAPS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/maps");

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"))
}

fn robot(value: &serde_json::Value) -> culdesac::robot::RobotSpec {
    culdesac::validation::from_json_value(value.clone()).expect("a robot override")
}

/// The recipe's GA settings (scripts/tuned_recipe.sh, TUNE_ARGS) with the
/// population, generations and seeds cut down.
fn tiny_recipe() -> TuningConfig {
    TuningConfig {
        population: 4,
        generations: 2,
        seed: 1,
        max_steps: Some(15_000),
        episode_seeds: Some(vec![1]),
        ..TuningConfig::default()
    }
}

#[test]
fn the_recipe_at_a_tiny_size_gives_the_recorded_generations() {
    let rays1 = robot(&serde_json::json!({"beam_rays": 1}));
    let scenarios = ["u", "trap-0"]
        .iter()
        .map(|name| {
            let mut spec = culdesac::builtin::builtin(name).unwrap();
            spec.robot = Some(rays1.clone());
            spec.build().unwrap()
        })
        .collect();
    let tuning = Tuning::new(scenarios, &tiny_recipe()).unwrap();
    let mut state = tuning.initial_state();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let outcome = tuning
        .tuner
        .run(&mut state, &tuning.fitness, &pool, &|| false, |_, _| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    let bests: Vec<u64> = state
        .history()
        .iter()
        .map(|g| g.best_fitness.to_bits())
        .collect();
    let genome: Vec<u64> = outcome.best_genome.iter().map(|x| x.to_bits()).collect();
    assert_eq!(bests, RECORDED_BESTS, "best fitness per generation");
    assert_eq!(genome, RECORDED_GENOME, "best genome");
}

/// Recorded at the commit that added this test (see its message).
const RECORDED_BESTS: [u64; 2] = [4651771932370615043, 4651791885458661506];
const RECORDED_GENOME: [u64; 16] = [
    4594182973521329037,
    4604907316973512932,
    4612859389860956910,
    4595663589479906588,
    4607431589606022114,
    4584077033065786254,
    4591130396715342534,
    4601272184110185549,
    4597607541855058332,
    4599834199448401844,
    4609873436734982384,
    4603426917270604682,
    4601349785106323008,
    4598394924797172024,
    4602856072785478823,
    4615007370237479469,
];

#[test]
fn each_tuned_kind_is_the_shipped_parameters_and_takes_overrides() {
    for (kind, id) in [
        (ControllerKind::GeneticFuzzyTuned, "genetic_fuzzy_tuned"),
        (
            ControllerKind::GeneticFuzzyTunedRay1,
            "genetic_fuzzy_tuned_ray1",
        ),
    ] {
        assert_eq!(kind.as_str(), id);
        assert_eq!(ControllerKind::from_name(id), Some(kind));
        let shipped = culdesac::tuned::get(id).unwrap();
        assert_ne!(shipped.params, NavigatorParams::default(), "{id}");
        let spec: ControllerSpec = serde_json::from_value(serde_json::json!({"kind": id})).unwrap();
        let config = spec.build().unwrap();
        assert_eq!(config.kind(), kind);
        assert_eq!(
            config.params_json(),
            serde_json::to_value(shipped.params).unwrap()
        );
        // An override changes that field only, on top of the tuned values.
        let spec: ControllerSpec = serde_json::from_value(
            serde_json::json!({"kind": id, "params": {"fuzzy": {"speed_low": 0.02}}}),
        )
        .unwrap();
        let mut expected = shipped.params;
        expected.fuzzy.speed_low = 0.02;
        assert_eq!(config_params(&spec.build().unwrap()), expected);
        // A misspelt override is still refused at its pointer.
        let spec: ControllerSpec = serde_json::from_value(
            serde_json::json!({"kind": id, "params": {"fuzzy": {"speed_lo": 0.02}}}),
        )
        .unwrap();
        assert_eq!(
            spec.build().unwrap_err().first().pointer,
            "/params/fuzzy/speed_lo"
        );
        // The complete parameters round-trip through the spec an episode stores.
        assert_eq!(config.to_spec().build().unwrap(), config);
    }
}

fn config_params(config: &ControllerConfig) -> NavigatorParams {
    match config {
        ControllerConfig::GeneticFuzzyTuned(p) | ControllerConfig::GeneticFuzzyTunedRay1(p) => *p,
        other => panic!("not a tuned config: {other:?}"),
    }
}

#[test]
fn the_shipped_parameters_score_their_recorded_training_fitness() {
    if !Path::new(MAPS).exists() {
        assert!(!in_ci(), "CI is set, but {MAPS} is absent");
        let _ = std::io::stderr().write_all(
            format!("SKIPPED the_shipped_parameters_score_their_recorded_training_fitness: {MAPS} is absent\n")
                .as_bytes(),
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let status = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/tuned_sets.py"
        ))
        .arg(dir.path())
        .args(["--culdesac", env!("CARGO_BIN_EXE_culdesac"), "--maps", MAPS])
        .status()
        .expect("python3 runs");
    assert!(status.success());
    for shipped in culdesac::tuned::all() {
        let p = &shipped.provenance;
        let t = &p["tuning"];
        let set = p["training_set"].as_str().expect("provenance.training_set");
        let text = std::fs::read_to_string(dir.path().join(format!("{set}.json"))).unwrap();
        let train: Vec<ScenarioSpec> = serde_json::from_str(&text).unwrap();
        let names: Vec<&str> = train.iter().map(|s| s.name.as_deref().unwrap()).collect();
        let recorded: Vec<&str> = t["scenarios"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        assert_eq!(names, recorded, "{}: the training set", shipped.id);
        let overrides = robot(&p["robot"]);
        let scenarios = train
            .iter()
            .map(|s| {
                let mut s = s.clone();
                s.robot = Some(overrides.clone());
                s.build().unwrap()
            })
            .collect();
        let seeds: Vec<u64> = serde_json::from_value(t["episode_seeds"].clone()).unwrap();
        let fitness = NavigationFitness::new(
            scenarios,
            seeds,
            t["max_steps"].as_u64().unwrap(),
            NavigatorParams::default(),
        );
        // Fields the recipe set after the GA (`provenance.set`) are in the
        // shipped parameters; without them, the parameters are the GA's
        // winner and score its training fitness.
        let tuned = match p.get("set") {
            Some(set) => unset(&shipped.params, set),
            None => shipped.params,
        };
        assert_eq!(
            fitness.score_params(&tuned).to_bits(),
            t["best_fitness"].as_f64().unwrap().to_bits(),
            "{}: the training fitness of the GA's winner",
            shipped.id
        );
        assert_eq!(
            fitness.score_params(&NavigatorParams::default()).to_bits(),
            t["defaults_fitness"].as_f64().unwrap().to_bits(),
            "{}: the defaults' training fitness",
            shipped.id
        );
    }
}

/// `params` with every field named in `set` (a nested object) back at its
/// default, after checking that `params` holds `set`'s values there.
fn unset(params: &NavigatorParams, set: &serde_json::Value) -> NavigatorParams {
    fn walk(at: &mut serde_json::Value, default: &serde_json::Value, set: &serde_json::Value) {
        for (key, value) in set.as_object().expect("provenance.set is an object") {
            if value.is_object() {
                walk(&mut at[key], &default[key], value);
            } else {
                match (at[key].as_f64(), value.as_f64()) {
                    (Some(shipped), Some(set)) => assert_eq!(shipped, set, "{key}"),
                    _ => assert_eq!(at[key], *value, "{key}"),
                }
                at[key] = default[key].clone();
            }
        }
    }
    let mut at = serde_json::to_value(params).unwrap();
    let default = serde_json::to_value(NavigatorParams::default()).unwrap();
    walk(&mut at, &default, set);
    serde_json::from_value(at).unwrap()
}
