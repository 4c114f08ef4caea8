//! `culdesac tune`: GA or CMA-ES tuning of the navigator from the command line, with a
//! progress bar on a terminal and plain progress lines otherwise. The state
//! after every generation is saved, so `--resume` continues an interrupted
//! run and ends exactly where an uninterrupted one does.

use anyhow::{Context, Result, bail};
use clap::Args;
use culdesac::ga::StepError;
use culdesac::nav::NavigatorParams;
use culdesac::scenario::{Scenario, ScenarioSpec};
use culdesac::tuning::{
    Algorithm, CmaesSettings, GeneSet, NearContact, TunerState, Tuning, TuningConfig,
};
use culdesac::validation::from_json_str;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("training").required(true).multiple(false))]
pub struct TuneArgs {
    /// A JSON file with one scenario or an array of scenarios to train on.
    #[arg(long, group = "training")]
    scenarios: Option<PathBuf>,
    /// Built-in worlds to train on, comma separated (e.g. u,corner,snail).
    #[arg(long, value_delimiter = ',', group = "training")]
    builtin: Vec<String>,
    /// The optimiser: ga or cmaes.
    #[arg(long, default_value = "ga")]
    algorithm: Algorithm,
    /// Genomes per generation (4–512): the GA's population (default 24), CMA-ES's λ (default 12).
    #[arg(long)]
    population: Option<usize>,
    /// CMA-ES: initial step size as a fraction of each gene's range, in (0, 1] (default 0.25).
    #[arg(long)]
    initial_sigma: Option<f64>,
    /// CMA-ES: the best samples that move the mean, 1 to population/2 (default population/2).
    #[arg(long)]
    mu: Option<usize>,
    /// Generations, the initial one included (1–1000).
    #[arg(long, default_value_t = 20)]
    generations: usize,
    /// Seed of the GA or CMA-ES.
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
    /// Where to save the tuning state after each generation (default: OUT with `.state.json`).
    #[arg(long)]
    state: Option<PathBuf>,
    /// Continue from a saved state. The state records the scenarios and settings it was made
    /// with; resuming with others is refused.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Robot overrides applied to every scenario, as JSON (e.g. '{"beam_rays": 1}').
    #[arg(long)]
    robot_json: Option<String>,
    /// Worker threads for fitness evaluation (default: all cores). The result does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Planner of every episode: none, global, or a planner object as JSON (see `run --help`).
    #[arg(long, value_parser = super::run::parse_planner, default_value = "none")]
    planner: culdesac::plan::PlannerSpec,
    /// Which fields are genes: paper (the 16 of the paper's reading) or extended (also the sonar
    /// clip obstacle_range, 0.30–0.80 m, and max_turn_rate, 30–100°/s).
    #[arg(long, default_value = "paper")]
    genes: GeneSet,
    /// Near-contact penalty: clearance in metres (0, 0.5] below which each episode loses up to
    /// --near-contact-weight (default: no penalty).
    #[arg(long, requires = "near_contact_weight")]
    near_contact_clearance: Option<f64>,
    /// Near-contact penalty of a run that touched, 0 to 400 (with --near-contact-clearance).
    #[arg(long, requires = "near_contact_clearance")]
    near_contact_weight: Option<f64>,
    /// Parameters to start from, as a JSON params object (e.g. '{"memory": {"seconds": 4}}';
    /// default: the defaults). Fields that are not genes keep these values; the genes' values
    /// seed the first generation.
    #[arg(long)]
    base_json: Option<String>,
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

/// The state file `tune` saves after each generation: the GA state and what
/// it was made from, so that `--resume` with other scenarios or settings is
/// refused instead of mixing fitness values of two different problems.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    made_from: MadeFrom,
    /// The GA's or CMA-ES's state, read by the tuner of `made_from`.
    state: serde_json::Value,
}

/// Everything that decides a tuning run's generations, except the thread
/// count (which does not). The generation count is not in it: the state
/// after generation g is the same whatever count the run was started with,
/// so a run may be resumed to go on for more generations.
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MadeFrom {
    /// Left out for the GA, so state files saved before CMA-ES still resume.
    #[serde(default, skip_serializing_if = "Algorithm::is_ga")]
    algorithm: Algorithm,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cmaes: Option<CmaesSettings>,
    scenario_names: Vec<String>,
    /// SHA-256 of the scenarios' JSON, robot overrides applied: two files
    /// with the same names but other walls differ here.
    scenarios_sha256: String,
    population: usize,
    seed: u64,
    episode_seeds: Vec<u64>,
    max_steps: u64,
    /// Absent for the map-less default (so older state files still resume).
    #[serde(default, skip_serializing_if = "culdesac::plan::is_none")]
    planner: culdesac::plan::PlannerSpec,
    /// Absent for the default gene set.
    #[serde(default, skip_serializing_if = "GeneSet::is_paper")]
    genes: GeneSet,
    /// Absent without a near-contact penalty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    near_contact: Option<NearContact>,
    /// Absent when the run starts from the defaults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    base: Option<NavigatorParams>,
}

impl MadeFrom {
    /// The fields in which `self` (the saved run) and `now` differ.
    fn differences(&self, now: &MadeFrom) -> Vec<String> {
        let mut out = Vec::new();
        let mut field = |name: &str, saved: String, given: String| {
            if saved != given {
                out.push(format!("{name}: saved {saved}, given {given}"));
            }
        };
        field(
            "algorithm",
            self.algorithm.name().to_owned(),
            now.algorithm.name().to_owned(),
        );
        field(
            "CMA-ES settings",
            format!("{:?}", self.cmaes),
            format!("{:?}", now.cmaes),
        );
        field(
            "scenarios",
            format!("{:?}", self.scenario_names),
            format!("{:?}", now.scenario_names),
        );
        if self.scenario_names == now.scenario_names {
            field(
                "scenario contents (SHA-256)",
                self.scenarios_sha256.clone(),
                now.scenarios_sha256.clone(),
            );
        }
        field(
            "population",
            self.population.to_string(),
            now.population.to_string(),
        );
        field("seed", self.seed.to_string(), now.seed.to_string());
        field(
            "episode seeds",
            format!("{:?}", self.episode_seeds),
            format!("{:?}", now.episode_seeds),
        );
        field(
            "max steps",
            self.max_steps.to_string(),
            now.max_steps.to_string(),
        );
        field(
            "planner",
            format!("{:?}", self.planner),
            format!("{:?}", now.planner),
        );
        field(
            "genes",
            self.genes.name().to_owned(),
            now.genes.name().to_owned(),
        );
        field(
            "near-contact penalty",
            format!("{:?}", self.near_contact),
            format!("{:?}", now.near_contact),
        );
        field(
            "base parameters",
            format!("{:?}", self.base),
            format!("{:?}", now.base),
        );
        out
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Reads a state saved by `tune` and checks that it was made from `now`.
fn read_state(path: &Path, now: &MadeFrom) -> Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let file: StateFile = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a state saved by `culdesac tune` (states saved before the run's settings were recorded cannot be resumed)",
            path.display()
        )
    })?;
    let differences = file.made_from.differences(now);
    if !differences.is_empty() {
        bail!(
            "{} was saved by another tuning run; resume with the same scenarios and settings, or start afresh:\n  {}",
            path.display(),
            differences.join("\n  ")
        );
    }
    Ok(file.state)
}

fn load_scenarios(args: &TuneArgs) -> Result<(Vec<String>, Vec<Scenario>, String)> {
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
    let digest = sha256_hex(&serde_json::to_vec(&specs)?);
    Ok((names, built, digest))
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
    let (names, scenarios, scenarios_sha256) = load_scenarios(&args)?;
    let population = args
        .population
        .unwrap_or_else(|| args.algorithm.default_population());
    let cmaes = (args.initial_sigma.is_some() || args.mu.is_some()).then_some(CmaesSettings {
        initial_sigma: args.initial_sigma,
        mu: args.mu,
    });
    let near_contact = match (args.near_contact_clearance, args.near_contact_weight) {
        (Some(clearance), Some(weight)) => Some(NearContact { clearance, weight }),
        _ => None,
    };
    let base: Option<NavigatorParams> = args
        .base_json
        .as_deref()
        .map(from_json_str)
        .transpose()
        .context("--base-json is not a valid parameters object")?
        // The defaults given as a base are no base: the run is the same.
        .filter(|b| *b != NavigatorParams::default());
    let made_from = MadeFrom {
        algorithm: args.algorithm,
        cmaes: cmaes.clone(),
        scenario_names: names.clone(),
        scenarios_sha256,
        population,
        seed: args.seed,
        episode_seeds: args.episode_seeds.clone(),
        max_steps: args.max_steps,
        planner: args.planner,
        genes: args.genes,
        near_contact,
        base,
    };
    let config = TuningConfig {
        algorithm: args.algorithm,
        cmaes: cmaes.clone(),
        population,
        generations: args.generations,
        seed: args.seed,
        max_steps: Some(args.max_steps),
        episode_seeds: Some(args.episode_seeds.clone()),
        planner: args.planner,
        genes: args.genes,
        near_contact,
        base,
        ..TuningConfig::default()
    };
    let tuning = Tuning::new(scenarios, &config).context("invalid tuning settings")?;
    let state_path = args
        .state
        .clone()
        .unwrap_or_else(|| args.out.with_extension("state.json"));
    let mut state: TunerState = match &args.resume {
        Some(path) => {
            let saved = read_state(path, &made_from)?;
            tuning
                .tuner
                .state_from_json(saved)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("{} does not belong to this tuning run", path.display()))?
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
    let defaults_score = tuning.fitness.score_params(&NavigatorParams::default());
    let base_scored = base.map(|b| (b, tuning.fitness.score_params(&b)));
    let never = || false;
    while !tuning.tuner.is_finished(&state) {
        let stats = match tuning
            .tuner
            .step(&mut state, &tuning.fitness, &pool, &never)
        {
            Ok(stats) => stats,
            Err(StepError::Finished) => break,
            Err(e) => bail!("tuning stopped: {e}"),
        };
        // The shape of `StateFile`, written from borrows.
        save_json(
            &state_path,
            &serde_json::json!({"made_from": &made_from, "state": &state}),
        )?;
        let mut line = format!(
            "best {:.2} · mean {:.2} · diversity {:.3}",
            stats.best_fitness, stats.mean_fitness, stats.diversity
        );
        if let Some(sigma) = stats.sigma {
            line.push_str(&format!(" · sigma {sigma:.4}"));
        }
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
    let mut file = serde_json::json!({
        "kind": "genetic_fuzzy",
        "params": params,
        "tuning": {
            "scenarios": names,
            "population": population,
            "generations": args.generations,
            "seed": args.seed,
            "episode_seeds": args.episode_seeds,
            "max_steps": args.max_steps,
            "best_fitness": outcome.best_fitness,
            "defaults_fitness": defaults_score,
            "evaluations": outcome.evaluations,
        }
    });
    if !args.planner.is_none() {
        file["tuning"]["planner"] = serde_json::to_value(args.planner)?;
    }
    if !args.genes.is_paper() {
        file["tuning"]["genes"] = serde_json::to_value(args.genes)?;
    }
    if let Some(nc) = near_contact {
        file["tuning"]["near_contact"] = serde_json::to_value(nc)?;
    }
    if let Some((base, score)) = base_scored {
        file["tuning"]["base"] = serde_json::to_value(base)?;
        file["tuning"]["base_fitness"] = serde_json::json!(score);
    }
    if args.algorithm == Algorithm::Cmaes {
        file["tuning"]["algorithm"] = serde_json::json!("cmaes");
        let resolved = config.cmaes_config();
        file["tuning"]["cmaes"] = serde_json::json!({
            "initial_sigma": resolved.initial_sigma,
            "mu": resolved.mu(),
            "final_sigma": state.sigma(),
        });
    }
    save_json(&args.out, &file)?;
    let mut line = serde_json::json!({"out": args.out, "best_fitness": outcome.best_fitness, "defaults_fitness": defaults_score});
    if let Some((_, score)) = base_scored {
        line["base_fitness"] = serde_json::json!(score);
    }
    super::print_line(&line.to_string())?;
    Ok(ExitCode::SUCCESS)
}
