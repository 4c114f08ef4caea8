//! The `culdesac` binary, run as a user would.

use std::path::Path;
use std::process::{Command, Output};

fn culdesac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args(args)
        .output()
        .expect("run culdesac")
}

fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

#[test]
fn run_on_a_builtin_prints_the_outcome_and_metrics() {
    let v = stdout_json(&culdesac(&["run", "--builtin", "u", "--seed", "2"]));
    assert_eq!(v["outcome"], "reached_goal");
    assert!(v["metrics"]["steps"].as_u64().unwrap() > 100);
    assert!(v["metrics"]["path_length_m"].as_f64().unwrap() > 4.0);
}

#[test]
fn run_writes_a_trajectory_and_a_picture() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("t.ndjson");
    let svg = dir.path().join("t.svg");
    let v = stdout_json(&culdesac(&[
        "run",
        "--builtin",
        "corner",
        "--trajectory",
        traj.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]));
    let lines = std::fs::read_to_string(&traj).unwrap();
    let steps = v["metrics"]["steps"].as_u64().unwrap() as usize;
    assert_eq!(
        lines.lines().count(),
        steps + 1,
        "one sample per step plus the final state"
    );
    let first: serde_json::Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    for field in [
        "t",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "ranges",
        "grades",
        "mode",
        "sense",
        "delta",
        "turn_sum",
        "target_angle",
        "steer",
    ] {
        assert!(first.get(field).is_some(), "sample lacks {field}");
    }
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(picture.starts_with("<svg") && picture.contains("reached_goal"));
}

#[test]
fn a_scenario_file_with_a_typo_fails_with_a_pointer_and_a_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    std::fs::write(
        &path,
        r#"{"world":{"obstacles":[{"type":"circle","center":[2,2],"radius":-1}]},"start":{"x":0,"y":0,"theta":0},"goal":{"x":4,"y":4}}"#,
    )
    .unwrap();
    let out = culdesac(&["run", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/world/obstacles/0/radius"), "{err}");
}

#[test]
fn an_unknown_builtin_and_a_missing_file_are_clear_errors() {
    let out = culdesac(&["run", "--builtin", "maze"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("snail"));
    let out = culdesac(&["run", "/nonexistent/scenario.json"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
}

fn tune(dir: &Path, name: &str, generations: &str, extra: &[&str]) -> serde_json::Value {
    let out_file = dir.join(name);
    let mut args = vec![
        "tune",
        "--builtin",
        "u,corner",
        "--population",
        "6",
        "--generations",
        generations,
        "--seed",
        "9",
        "--episode-seeds",
        "1",
        "--max-steps",
        "4000",
        "--out",
        out_file.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    stdout_json(&culdesac(&args));
    serde_json::from_str(&std::fs::read_to_string(out_file).unwrap()).unwrap()
}

/// The paper worlds `tune` (above) never sees: it trains on `u` and `corner`.
const UNSEEN: &str = "open,loop,recursive-u,snail,dead-end,convex-concave,long-wall";

#[test]
fn tune_writes_a_controller_that_run_accepts_and_that_does_not_lose_to_the_defaults_on_worlds_it_never_saw()
 {
    let dir = tempfile::tempdir().unwrap();
    let controller = tune(dir.path(), "c.json", "3", &[]);
    let tuning = &controller["tuning"];
    // The elitism invariant, true by construction: the defaults are
    // individual 0 of the first generation and the best is never lost, so
    // the training fitness cannot fall below theirs.
    assert!(tuning["best_fitness"].as_f64() >= tuning["defaults_fitness"].as_f64());
    assert_eq!(tuning["scenarios"], serde_json::json!(["u", "corner"]));
    let path = dir.path().join("c.json");
    let v = stdout_json(&culdesac(&[
        "run",
        "--builtin",
        "u",
        "--params",
        path.to_str().unwrap(),
    ]));
    assert_eq!(v["outcome"], "reached_goal", "{v}");
    // What tuning cannot guarantee: on the seven paper worlds it never saw,
    // three seeds each, the tuned controller still reaches the goal every
    // time and scores at least as well as the defaults on average.
    let rows = stdout_json(&culdesac(&[
        "compare",
        "--builtin",
        UNSEEN,
        "--controller",
        "genetic_fuzzy",
        "--controller-file",
        path.to_str().unwrap(),
        "--seeds",
        "1,2,3",
    ]));
    let rows = rows.as_array().unwrap();
    let (defaults, tuned): (Vec<_>, Vec<_>) = rows
        .iter()
        .partition(|r| r["controller"] == "genetic_fuzzy");
    assert_eq!((defaults.len(), tuned.len()), (7, 7), "{rows:?}");
    let mean = |rows: &[&serde_json::Value]| {
        rows.iter()
            .map(|r| r["mean_score"].as_f64().unwrap())
            .sum::<f64>()
            / rows.len() as f64
    };
    for r in &tuned {
        assert_eq!(r["success_rate"], 1.0, "{r}");
    }
    assert!(
        mean(&tuned) >= mean(&defaults),
        "tuned {:.2} < defaults {:.2} on unseen worlds",
        mean(&tuned),
        mean(&defaults)
    );
}

#[test]
fn tune_resumed_from_a_saved_state_ends_where_an_uninterrupted_run_does() {
    let dir = tempfile::tempdir().unwrap();
    let full = tune(dir.path(), "full.json", "4", &["--threads", "2"]);
    // Interrupted after 2 of 4 generations: the state saved then…
    let state = dir.path().join("partial.state.json");
    tune(
        dir.path(),
        "partial.json",
        "2",
        &["--state", state.to_str().unwrap(), "--threads", "1"],
    );
    // …resumed with the full settings finishes exactly like the uninterrupted run.
    let resumed = tune(
        dir.path(),
        "resumed.json",
        "4",
        &["--resume", state.to_str().unwrap(), "--threads", "1"],
    );
    assert_eq!(resumed["params"], full["params"]);
    assert_eq!(
        resumed["tuning"]["best_fitness"],
        full["tuning"]["best_fitness"]
    );
}
