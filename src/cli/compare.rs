//! `culdesac compare`: controllers × scenarios × seeds as one table (JSON rows
//! on stdout, optionally Markdown and an SVG grid of the first seed's paths).

use anyhow::{Context, Result, bail};
use clap::Args;
use culdesac::compare::{compare_planned, markdown};
use culdesac::nav::{ControllerConfig, ControllerKind};
use culdesac::plan::PlannerSpec;
use culdesac::render::{GridCell, caption, render_grid};
use culdesac::scenario::{Scenario, ScenarioSpec};
use culdesac::sim::{DEFAULT_MAX_STEPS, MAX_STEPS, Sample, run_planned_episode};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Built-in worlds, comma separated (default: all nine paper worlds).
    #[arg(long, value_delimiter = ',')]
    builtin: Vec<String>,
    /// A JSON file with one scenario or an array of scenarios (added to --builtin).
    #[arg(long)]
    scenarios: Option<PathBuf>,
    /// A controller kind with default parameters; repeat for several. Without --controller
    /// and --controller-file: genetic_fuzzy and pure_fuzzy (the paper's comparison).
    #[arg(long = "controller", value_parser = super::run::parse_kind)]
    controllers: Vec<ControllerKind>,
    /// A controller file (as written by `culdesac tune`, or `{"kind", "params"}`); repeat for several.
    #[arg(long = "controller-file")]
    controller_files: Vec<PathBuf>,
    /// Noise seeds, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    /// Step limit of each episode.
    #[arg(long, default_value_t = DEFAULT_MAX_STEPS)]
    max_steps: u64,
    /// Write the table as Markdown.
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Write a grid of trajectories (rows scenarios, columns controllers; first seed).
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Robot overrides applied to every scenario, as JSON (e.g. '{"beam_rays": 1}').
    #[arg(long)]
    robot_json: Option<String>,
    /// Worker threads (default: all cores). The table does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Planner of every run: none, global, or a planner object as JSON (see `run --help`).
    #[arg(long, value_parser = super::run::parse_planner, default_value = "none")]
    planner: PlannerSpec,
}

pub fn run(args: CompareArgs) -> Result<ExitCode> {
    if args.max_steps == 0 || args.max_steps > MAX_STEPS {
        bail!("--max-steps must be between 1 and {MAX_STEPS}");
    }
    if args.seeds.is_empty() {
        bail!("--seeds needs at least one seed");
    }
    let mut specs: Vec<ScenarioSpec> = Vec::new();
    let names: Vec<String> = if args.builtin.is_empty() && args.scenarios.is_none() {
        culdesac::builtin::NAMES
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        args.builtin.clone()
    };
    for name in &names {
        specs.push(super::run::load_scenario(None, Some(name))?);
    }
    if let Some(path) = &args.scenarios {
        specs.extend(super::tune::read_scenario_list(path)?);
    }
    super::run::apply_robot(&mut specs, args.robot_json.as_deref())?;
    let scenarios: Vec<(String, Scenario)> = specs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let name = s.name.clone().unwrap_or_else(|| format!("scenario-{i}"));
            let built = s
                .build()
                .with_context(|| format!("scenario {name} is invalid"))?;
            Ok((name, built))
        })
        .collect::<Result<_>>()?;
    let mut controllers: Vec<(String, ControllerConfig)> = Vec::new();
    for kind in &args.controllers {
        controllers.push((
            kind.as_str().to_string(),
            super::run::load_controller(*kind, None)?,
        ));
    }
    for path in &args.controller_files {
        let config = super::run::load_controller(ControllerKind::GeneticFuzzy, Some(path))?;
        let label = path
            .file_stem()
            .map_or("file".into(), |s| s.to_string_lossy().into_owned());
        controllers.push((format!("{} ({label})", config.kind().as_str()), config));
    }
    if controllers.is_empty() {
        for kind in [ControllerKind::GeneticFuzzy, ControllerKind::PureFuzzy] {
            controllers.push((
                kind.as_str().to_string(),
                super::run::load_controller(kind, None)?,
            ));
        }
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        pool = pool.num_threads(n.max(1));
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let (rows, _) = compare_planned(
        &scenarios,
        &controllers,
        &args.planner,
        &args.seeds,
        args.max_steps,
        &pool,
    );
    if let Some(path) = &args.markdown {
        std::fs::write(path, markdown(&rows))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.svg {
        let seed = args.seeds[0];
        let mut runs = Vec::new();
        for (si, (sname, scenario)) in scenarios.iter().enumerate() {
            for (label, config) in &controllers {
                let mut samples: Vec<Sample> = Vec::new();
                let mut controller = config.instantiate();
                let report = run_planned_episode(
                    scenario,
                    controller.as_mut(),
                    &args.planner,
                    seed,
                    args.max_steps,
                    &mut samples,
                );
                runs.push((si, format!("{sname} · {label}"), samples, report));
                let _ = sname;
            }
        }
        let cells: Vec<GridCell<'_>> = runs
            .iter()
            .map(|(si, title, samples, report)| GridCell {
                spec: &specs[*si],
                scenario: &scenarios[*si].1,
                samples,
                outcome: report.outcome,
                seed,
                caption: caption(title, report.outcome, &report.metrics),
            })
            .collect();
        std::fs::write(path, render_grid(&cells, controllers.len()))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    super::print_line(&serde_json::to_string_pretty(&rows)?)?;
    Ok(ExitCode::SUCCESS)
}
