//! `culdesac tune`: GA tuning of the navigator from the command line, with a
//! progress bar on a terminal and plain progress lines otherwise. The state
//! after every generation is saved, so `--resume` continues an interrupted
//! run and ends exactly where an uninterrupted one does.

use anyhow::{Context, Result, bail};
use clap::Args;
use culdesac::ga::{GaState, StepError};
use culdesac::scenario::{Scenario, ScenarioSpec};
use culdesac::tuning::{Tuning, TuningConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct TuneArgs {
    /// A JSON file with one scenario or an array of scenarios to train on.
    #[arg(long, conflicts_with = "builtin", required_unless_present = "builtin")]
    scenarios: Option<PathBuf>,
    /// Built-in worlds to train on, comma separated (e.g. u,corner,snail).
    #[arg(long, value_delimiter = ',')]
    builtin: Vec<String>,
    /// Individuals per generation (4–512).
    #[arg(long, default_value_t = 24)]
    population: usize,
    /// Generations, the initial one included (1–1000).
    #[arg(long, default_value_t = 20)]
    generations: usize,
    /// Seed of the GA.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Noise seeds each genome is evaluated with, per scenario.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    episode_seeds: Vec<u64>,
    /// Step limit of each episode.
    #[arg(long, default_value_t = culdesac::tuning::DEFAULT_TUNING_STEPS)]
    max_steps: u64,
    /// Where to write the tuned controller (`{"kind", "params", "tuning"}`), readable by `run --params`.
    #[arg(long)]
    out: PathBuf,
    /// Where to save the GA state after each generation (default: OUT with `.state.json`).
    #[arg(long)]
    state: Option<PathBuf>,
    /// Continue from a saved state (the same scenarios and settings must be given).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Robot overrides applied to every scenario, as JSON (e.g. '{"beam_rays": 1}').
    #[arg(long)]
    robot_json: Option<String>,
    /// Worker threads for fitness evaluation (default: all cores). The result does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
}

/// Reads a JSON file holding one scenario or an array of scenarios.
pub(crate) fn read_scenario_list(path: &Path) -> Result<Vec<ScenarioSpec>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let list = match value {
        serde_json::Value::Array(items) => items,
        one => vec![one],
    };
    list.into_iter()
        .enumerate()
        .map(|(i, v)| {
            culdesac::validation::from_json_value(v)
                .with_context(|| format!("scenario {i} of {}", path.display()))
        })
        .collect()
}

fn load_scenarios(args: &TuneArgs) -> Result<(Vec<String>, Vec<Scenario>)> {
    let mut specs: Vec<ScenarioSpec> = if let Some(path) = &args.scenarios {
        read_scenario_list(path)?
    } else {
        args.builtin
            .iter()
            .map(|name| super::run::load_scenario(None, Some(name)))
            .collect::<Result<_>>()?
    };
    super::run::apply_robot(&mut specs, args.robot_json.as_deref())?;
    let names = specs
        .iter()
        .enumerate()
        .map(|(i, s)| s.name.clone().unwrap_or_else(|| format!("scenario-{i}")))
        .collect();
    let built = specs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.build()
                .with_context(|| format!("scenario {i} is invalid"))
        })
        .collect::<Result<_>>()?;
    Ok((names, built))
}

fn save_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    // Write then rename, so an interrupted save never leaves half a file.
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(value)?)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

pub fn tune(args: TuneArgs) -> Result<ExitCode> {
    let (names, scenarios) = load_scenarios(&args)?;
    let config = TuningConfig {
        population: args.population,
        generations: args.generations,
        seed: args.seed,
        max_steps: Some(args.max_steps),
        episode_seeds: Some(args.episode_seeds.clone()),
        ..TuningConfig::default()
    };
    let tuning = Tuning::new(scenarios, &config).context("invalid tuning settings")?;
    let state_path = args
        .state
        .clone()
        .unwrap_or_else(|| args.out.with_extension("state.json"));
    let mut state: GaState = match &args.resume {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let state: GaState = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a GA state", path.display()))?;
            tuning.ga.check_state(&state).with_context(|| {
                format!("{} does not belong to this tuning run", path.display())
            })?;
            state
        }
        None => tuning.initial_state(),
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let terminal = std::io::stderr().is_terminal();
    let bar = terminal.then(|| {
        let bar = ProgressBar::new(args.generations as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:30} generation {pos}/{len} · {msg} · {elapsed_precise}",
            )
            .expect("valid template"),
        );
        bar.set_position(state.generation() as u64);
        bar
    });
    let defaults_score = tuning.fitness.score_params(tuning.fitness.base());
    let never = || false;
    while !tuning.ga.is_finished(&state) {
        let stats = match tuning.ga.step(&mut state, &tuning.fitness, &pool, &never) {
            Ok(stats) => stats.clone(),
            Err(StepError::Finished) => break,
            Err(e) => bail!("tuning stopped: {e}"),
        };
        save_json(&state_path, &state)?;
        let line = format!(
            "best {:.2} · mean {:.2} · diversity {:.3}",
            stats.best_fitness, stats.mean_fitness, stats.diversity
        );
        match &bar {
            Some(bar) => {
                bar.set_position(state.generation() as u64);
                bar.set_message(line);
            }
            None => eprintln!(
                "generation {}/{}: {line}",
                stats.generation + 1,
                args.generations
            ),
        }
    }
    if let Some(bar) = bar {
        bar.finish();
    }
    let outcome = state
        .outcome()
        .context("the run has no evaluated generation")?;
    let params = tuning.params(&outcome.best_genome);
    let file = serde_json::json!({
        "kind": "genetic_fuzzy",
        "params": params,
        "tuning": {
            "scenarios": names,
            "population": args.population,
            "generations": args.generations,
            "seed": args.seed,
            "episode_seeds": args.episode_seeds,
            "max_steps": args.max_steps,
            "best_fitness": outcome.best_fitness,
            "defaults_fitness": defaults_score,
            "evaluations": outcome.evaluations,
        }
    });
    save_json(&args.out, &file)?;
    println!(
        "{}",
        serde_json::json!({"out": args.out, "best_fitness": outcome.best_fitness, "defaults_fitness": defaults_score})
    );
    Ok(ExitCode::SUCCESS)
}
