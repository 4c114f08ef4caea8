//! Tuning the navigator with the GA (paper §2: "GA optimization of the
//! functions"): the genome layout ([`genome`]), the fitness ([`fitness`]) and
//! [`TuningConfig`], the validated request shared by `culdesac tune` and
//! `POST /v1/tuning-jobs`.
//!
//! This module joins [`crate::ga`] (which knows nothing of robots) to
//! [`crate::nav`] and [`crate::sim`]. A tuning run is reproducible: the same
//! scenarios, config and seed give the same controller on any thread count,
//! and a run resumed from any saved generation ends where an uninterrupted
//! one does.

pub mod fitness;
pub mod genome;

pub use fitness::{NavigationFitness, episode_score};
pub use genome::{GENES, from_genome, to_genome};

use crate::ga::{Crossover, Ga, GaConfig, GaState, GeneBounds};
use crate::nav::NavigatorParams;
use crate::scenario::Scenario;
use crate::validation::{ValidationErrors, Validator};
use serde::{Deserialize, Serialize};

/// Most scenarios in one tuning run.
pub const MAX_SCENARIOS: usize = 32;
/// Most noise seeds per scenario.
pub const MAX_EPISODE_SEEDS: usize = 8;
/// Largest step limit of one tuning episode.
pub const MAX_TUNING_STEPS: u64 = 100_000;
/// Default step limit of a tuning episode (1500 s simulated).
pub const DEFAULT_TUNING_STEPS: u64 = 15_000;
/// Largest total of episodes one run may evaluate
/// (`population × generations × scenarios × seeds`).
pub const MAX_EPISODES: u64 = 2_000_000;

/// The GA settings of a tuning run; every field but the scenarios has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningConfig {
    /// Individuals per generation (4–512, default 24).
    #[serde(default = "default_population")]
    pub population: usize,
    /// Generations, the initial one included (1–1000, default 20).
    #[serde(default = "default_generations")]
    pub generations: usize,
    /// Seed of the GA (default 0).
    #[serde(default)]
    pub seed: u64,
    /// Tournament size (default 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tournament_size: Option<usize>,
    /// Crossover probability (default 0.9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crossover_rate: Option<f64>,
    /// Per-gene mutation probability (default 0.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mutation_rate: Option<f64>,
    /// Mutation standard deviation as a fraction of each gene's range (default 0.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mutation_sigma: Option<f64>,
    /// Elites kept per generation (default 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elitism: Option<usize>,
    /// BLX-α spread (default 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blx_alpha: Option<f64>,
    /// Step limit of each episode (default 15000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// Noise seeds each genome is evaluated with, per scenario (default [1, 2]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode_seeds: Option<Vec<u64>>,
    /// The planner every episode runs with (default none; `crate::plan`).
    #[serde(default, skip_serializing_if = "crate::plan::is_none")]
    pub planner: crate::plan::PlannerSpec,
}

fn default_population() -> usize {
    24
}
fn default_generations() -> usize {
    20
}

impl Default for TuningConfig {
    fn default() -> Self {
        TuningConfig {
            population: default_population(),
            generations: default_generations(),
            seed: 0,
            tournament_size: None,
            crossover_rate: None,
            mutation_rate: None,
            mutation_sigma: None,
            elitism: None,
            blx_alpha: None,
            max_steps: None,
            episode_seeds: None,
            planner: crate::plan::PlannerSpec::None,
        }
    }
}

impl TuningConfig {
    /// The GA configuration.
    pub fn ga_config(&self) -> GaConfig {
        let d = GaConfig::default();
        GaConfig {
            population: self.population,
            generations: self.generations,
            seed: self.seed,
            tournament_size: self.tournament_size.unwrap_or(d.tournament_size),
            crossover: Crossover::Blx {
                alpha: self.blx_alpha.unwrap_or(0.5),
            },
            crossover_rate: self.crossover_rate.unwrap_or(d.crossover_rate),
            mutation_rate: self.mutation_rate.unwrap_or(d.mutation_rate),
            mutation_sigma: self.mutation_sigma.unwrap_or(d.mutation_sigma),
            elitism: self.elitism.unwrap_or(d.elitism),
        }
    }

    /// Step limit per episode.
    pub fn max_steps(&self) -> u64 {
        self.max_steps.unwrap_or(DEFAULT_TUNING_STEPS)
    }

    /// Noise seeds per scenario.
    pub fn episode_seeds(&self) -> Vec<u64> {
        self.episode_seeds.clone().unwrap_or_else(|| vec![1, 2])
    }

    /// Episodes the whole run evaluates: population × generations ×
    /// scenarios × seeds.
    pub fn episodes(&self, scenario_count: usize) -> u64 {
        (self.population as u64)
            .saturating_mul(self.generations as u64)
            .saturating_mul(scenario_count as u64)
            .saturating_mul(self.episode_seeds().len() as u64)
    }

    /// Validates the settings for `scenario_count` scenarios. Pointers name
    /// the request's fields (`/population`, `/blx_alpha`, …).
    pub fn validate(&self, scenario_count: usize) -> Result<(), ValidationErrors> {
        let mut v = Validator::new();
        if let Err(e) = self.ga_config().validate() {
            let (field, message) = match &e {
                crate::ga::GaError::Invalid { field, .. } => (field.to_string(), e.to_string()),
                other => (String::new(), other.to_string()),
            };
            let field = if field == "crossover.alpha" {
                "blx_alpha".to_string()
            } else {
                field
            };
            v.error(format!("/{field}"), message);
        }
        let steps = self.max_steps();
        v.check(
            (1..=MAX_TUNING_STEPS).contains(&steps),
            "/max_steps",
            format!("max_steps must be between 1 and {MAX_TUNING_STEPS}, got {steps}"),
        );
        let seeds = self.episode_seeds();
        v.check(
            (1..=MAX_EPISODE_SEEDS).contains(&seeds.len()),
            "/episode_seeds",
            format!(
                "episode_seeds holds 1 to {MAX_EPISODE_SEEDS} seeds, got {}",
                seeds.len()
            ),
        );
        v.check(
            (1..=MAX_SCENARIOS).contains(&scenario_count),
            "/scenarios",
            format!("a tuning run uses 1 to {MAX_SCENARIOS} scenarios, got {scenario_count}"),
        );
        if let Err(e) = self.planner.validate() {
            for f in e.under("/planner").0 {
                v.error(f.pointer, f.message);
            }
        }
        let episodes = self.episodes(scenario_count);
        v.check(
            episodes <= MAX_EPISODES,
            "/generations",
            format!(
                "population × generations × scenarios × seeds = {episodes} episodes, more than the limit of {MAX_EPISODES}"
            ),
        );
        v.finish()
    }
}

/// A ready-to-run tuning: the GA and the fitness it maximises.
pub struct Tuning {
    /// The GA over [`GENES`].
    pub ga: Ga,
    /// The fitness.
    pub fitness: NavigationFitness,
}

impl Tuning {
    /// Validates `config` and prepares the run. Untuned parameters are the defaults.
    pub fn new(
        scenarios: Vec<Scenario>,
        config: &TuningConfig,
    ) -> Result<Tuning, ValidationErrors> {
        config.validate(scenarios.len())?;
        let bounds: Vec<GeneBounds> = GENES.iter().map(|g| GeneBounds::new(g.lo, g.hi)).collect();
        let ga = Ga::new(config.ga_config(), bounds)
            .map_err(|e| ValidationErrors::one("", e.to_string()))?;
        let fitness = NavigationFitness::new(
            scenarios,
            config.episode_seeds(),
            config.max_steps(),
            NavigatorParams::default(),
        )
        .with_planner(config.planner);
        Ok(Tuning { ga, fitness })
    }

    /// The initial state, with the default parameters as the first individual
    /// (so a tuned controller never scores below the defaults on the training set).
    pub fn initial_state(&self) -> GaState {
        let defaults =
            to_genome(self.fitness.base()).expect("the defaults lie inside the genes' bounds");
        self.ga
            .initial_state_with(&[defaults])
            .expect("one valid seed genome")
    }

    /// The navigator parameters of a genome.
    pub fn params(&self, genome: &[f64]) -> NavigatorParams {
        from_genome(genome, self.fitness.base()).expect("GA genomes lie inside the bounds")
    }
}
