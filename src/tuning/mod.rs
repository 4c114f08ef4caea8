//! Tuning the navigator with the GA (paper §2: "GA optimization of the
//! functions") or CMA-ES: the genome layout ([`genome`]), the fitness
//! ([`fitness`]), the optimiser ([`Tuner`]) and [`TuningConfig`], the
//! validated request shared by `culdesac tune` and `POST /v1/tuning-jobs`.
//!
//! This module joins [`crate::ga`] (which knows nothing of robots) to
//! [`crate::nav`] and [`crate::sim`]. A tuning run is reproducible: the same
//! scenarios, config and seed give the same controller on any thread count,
//! and a run resumed from any saved generation ends where an uninterrupted
//! one does.

pub mod fitness;
pub mod genome;
mod tuner;

pub use fitness::{NavigationFitness, NearContact, episode_score};
pub use genome::{
    EXTENDED_GENES, GENES, GeneSet, from_genome, from_genome_of, to_genome, to_genome_of,
};
pub use tuner::{Tuner, TunerPlan, TunerState};

use crate::ga::{
    Cmaes, CmaesConfig, Crossover, DEFAULT_INITIAL_SIGMA, Ga, GaConfig, GaError, GeneBounds,
    cmaes_default_population,
};
use crate::nav::NavigatorParams;
use crate::scenario::Scenario;
use crate::validation::{ValidationErrors, Validator};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Most scenarios in one tuning job of the service (`POST /v1/tuning-jobs`):
/// a shared server's bound on one job's fitness.
pub const MAX_SCENARIOS: usize = 32;
/// Most scenarios in one tuning run on the user's own machine (`culdesac
/// tune`), where only the user's time is spent: the tuned built-ins' recipe
/// trains on 63 (docs/TUNING.md). The episode total is bounded either way
/// ([`MAX_EPISODES`]).
pub const MAX_LOCAL_SCENARIOS: usize = 256;
/// Most noise seeds per scenario.
pub const MAX_EPISODE_SEEDS: usize = 8;
/// Largest step limit of one tuning episode.
pub const MAX_TUNING_STEPS: u64 = 100_000;
/// Default step limit of a tuning episode (1500 s simulated).
pub const DEFAULT_TUNING_STEPS: u64 = 15_000;
/// Largest total of episodes one run may evaluate
/// (`population × generations × scenarios × seeds`).
pub const MAX_EPISODES: u64 = 2_000_000;

/// Which optimiser a tuning run uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// The genetic algorithm (the default, and the only one before CMA-ES).
    #[default]
    Ga,
    /// CMA-ES (`crate::ga::Cmaes`).
    Cmaes,
}

impl Algorithm {
    /// `"ga"` or `"cmaes"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ga => "ga",
            Self::Cmaes => "cmaes",
        }
    }

    /// Whether this is the GA (the default, left out of stored settings).
    pub fn is_ga(&self) -> bool {
        *self == Self::Ga
    }

    /// The default genomes per generation: the GA's 24, or CMA-ES's
    /// `4 + ⌊3 ln n⌋` = 12 for the 16 genes.
    pub fn default_population(self) -> usize {
        match self {
            Self::Ga => default_population(),
            Self::Cmaes => cmaes_default_population(GENES.len()),
        }
    }
}

impl std::str::FromStr for Algorithm {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "ga" => Ok(Self::Ga),
            "cmaes" => Ok(Self::Cmaes),
            other => Err(format!("unknown algorithm {other:?}: ga or cmaes")),
        }
    }
}

/// CMA-ES settings beyond `population` (λ), `generations` and `seed`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CmaesSettings {
    /// Initial step size σ₀ as a fraction of each gene's range, in (0, 1] (default 0.25).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub initial_sigma: Option<f64>,
    /// μ, the best samples that move the mean, 1 to ⌊population/2⌋ (default ⌊population/2⌋).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 256)]
    pub mu: Option<usize>,
}

/// The settings of a tuning run; every field but the scenarios has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningConfig {
    /// The optimiser (default `ga`; left out when it is the GA, so GA
    /// settings are stored as they always were).
    #[serde(default, skip_serializing_if = "Algorithm::is_ga")]
    pub algorithm: Algorithm,
    /// CMA-ES settings (only with `algorithm: cmaes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cmaes: Option<CmaesSettings>,
    /// Genomes per generation: the GA's population, CMA-ES's λ (4–512,
    /// default 24; [`Algorithm::default_population`] for CMA-ES).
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
    /// Which fields are genes (default `paper`, the 16 of [`GENES`];
    /// `extended` adds the sonar clip and the turn-rate limit). Left out
    /// when it is the default, so older settings read and store as before.
    #[serde(default, skip_serializing_if = "GeneSet::is_paper")]
    pub genes: GeneSet,
    /// A penalty on near-contacts in the fitness (default none; see
    /// [`fitness`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near_contact: Option<NearContact>,
    /// The parameters the run starts from (default: `genetic_fuzzy`'s, the
    /// paper's): every field that is not a gene keeps its value here — the
    /// options such as `memory` among them — and the genes' values are the
    /// GA's first individual (CMA-ES's initial mean), so they must lie
    /// inside the genes' bounds. Left out when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<NavigatorParams>,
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
            algorithm: Algorithm::Ga,
            cmaes: None,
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
            genes: GeneSet::Paper,
            near_contact: None,
            base: None,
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

    /// The CMA-ES configuration (meaningful with `algorithm: cmaes`).
    pub fn cmaes_config(&self) -> CmaesConfig {
        let settings = self.cmaes.clone().unwrap_or_default();
        CmaesConfig {
            population: self.population,
            mu: settings.mu,
            initial_sigma: settings.initial_sigma.unwrap_or(DEFAULT_INITIAL_SIGMA),
            generations: self.generations,
            seed: self.seed,
        }
    }

    /// The GA-only settings that are set, with their pointers.
    fn ga_only_fields(&self) -> Vec<&'static str> {
        let set = [
            ("/tournament_size", self.tournament_size.is_some()),
            ("/crossover_rate", self.crossover_rate.is_some()),
            ("/mutation_rate", self.mutation_rate.is_some()),
            ("/mutation_sigma", self.mutation_sigma.is_some()),
            ("/elitism", self.elitism.is_some()),
            ("/blx_alpha", self.blx_alpha.is_some()),
        ];
        set.into_iter()
            .filter_map(|(pointer, on)| on.then_some(pointer))
            .collect()
    }

    /// Step limit per episode.
    pub fn max_steps(&self) -> u64 {
        self.max_steps.unwrap_or(DEFAULT_TUNING_STEPS)
    }

    /// Noise seeds per scenario.
    pub fn episode_seeds(&self) -> Vec<u64> {
        self.episode_seeds.clone().unwrap_or_else(|| vec![1, 2])
    }

    /// Episodes the whole run may evaluate: population × generations
    /// (plus CMA-ES's initial mean) × scenarios × seeds.
    pub fn episodes(&self, scenario_count: usize) -> u64 {
        let extra = u64::from(self.algorithm == Algorithm::Cmaes);
        (self.population as u64)
            .saturating_mul(self.generations as u64)
            .saturating_add(extra)
            .saturating_mul(scenario_count as u64)
            .saturating_mul(self.episode_seeds().len() as u64)
    }

    /// Validates the settings for `scenario_count` scenarios, at most
    /// `max_scenarios` ([`MAX_SCENARIOS`] for a job of the service,
    /// [`MAX_LOCAL_SCENARIOS`] for the CLI). Pointers name the request's
    /// fields (`/population`, `/blx_alpha`, …).
    pub fn validate(
        &self,
        scenario_count: usize,
        max_scenarios: usize,
    ) -> Result<(), ValidationErrors> {
        let mut v = Validator::new();
        let field_of = |e: &GaError| match e {
            GaError::Invalid { field, .. } => field.to_string(),
            GaError::State(_) => String::new(),
        };
        match self.algorithm {
            Algorithm::Ga => {
                if let Err(e) = self.ga_config().validate() {
                    let field = match field_of(&e).as_str() {
                        "crossover.alpha" => "blx_alpha".to_string(),
                        other => other.to_string(),
                    };
                    v.error(format!("/{field}"), e.to_string());
                }
                v.check(
                    self.cmaes.is_none(),
                    "/cmaes",
                    "cmaes settings apply to \"algorithm\": \"cmaes\" only",
                );
            }
            Algorithm::Cmaes => {
                for pointer in self.ga_only_fields() {
                    v.error(
                        pointer,
                        format!(
                            "{} is a GA setting; it does not apply to \"algorithm\": \"cmaes\"",
                            &pointer[1..]
                        ),
                    );
                }
                if let Err(e) = self.cmaes_config().validate() {
                    let field = match field_of(&e).as_str() {
                        field @ ("mu" | "initial_sigma") => format!("cmaes/{field}"),
                        other => other.to_string(),
                    };
                    v.error(format!("/{field}"), e.to_string());
                }
            }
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
            (1..=max_scenarios).contains(&scenario_count),
            "/scenarios",
            format!("a tuning run uses 1 to {max_scenarios} scenarios, got {scenario_count}"),
        );
        if let Err(e) = self.planner.validate() {
            for f in e.under("/planner").0 {
                v.error(f.pointer, f.message);
            }
        }
        if let Some(nc) = &self.near_contact {
            nc.validate(&mut v, "/near_contact");
        }
        if let Some(base) = &self.base
            && let Err(e) = genome::check_base(base, self.genes)
        {
            for f in e.under("/base").0 {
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

/// A ready-to-run tuning: the optimiser and the fitness it maximises.
pub struct Tuning {
    /// The GA or CMA-ES over the configured genes ([`GENES`] by default).
    pub tuner: Tuner,
    /// The fitness.
    pub fitness: NavigationFitness,
}

impl Tuning {
    /// Validates `config` and prepares the run. Untuned parameters are
    /// `config.base`'s (the defaults without one). The scenario count is checked against the loosest bound,
    /// [`MAX_LOCAL_SCENARIOS`]; the service checks its own at submission.
    pub fn new(
        scenarios: Vec<Scenario>,
        config: &TuningConfig,
    ) -> Result<Tuning, ValidationErrors> {
        config.validate(scenarios.len(), MAX_LOCAL_SCENARIOS)?;
        let bounds: Vec<GeneBounds> = config
            .genes
            .genes()
            .iter()
            .map(|g| GeneBounds::new(g.lo, g.hi))
            .collect();
        let invalid = |e: GaError| ValidationErrors::one("", e.to_string());
        let tuner = match config.algorithm {
            Algorithm::Ga => Tuner::Ga(Ga::new(config.ga_config(), bounds).map_err(invalid)?),
            Algorithm::Cmaes => {
                Tuner::Cmaes(Cmaes::new(config.cmaes_config(), bounds).map_err(invalid)?)
            }
        };
        let fitness = NavigationFitness::new(
            scenarios,
            config.episode_seeds(),
            config.max_steps(),
            config.base.unwrap_or_default(),
        )
        .with_planner(config.planner)
        .with_genes(config.genes)
        .with_near_contact(config.near_contact);
        Ok(Tuning { tuner, fitness })
    }

    /// The initial state, starting from the base parameters (the defaults
    /// without `base`): the GA's first individual, CMA-ES's initial mean
    /// (evaluated in generation 0). Either way a tuned controller never
    /// scores below its base on the training set.
    pub fn initial_state(&self) -> TunerState {
        let defaults = to_genome_of(self.fitness.base(), self.fitness.genes())
            .expect("the defaults lie inside the genes' bounds");
        match &self.tuner {
            Tuner::Ga(ga) => TunerState::Ga(
                ga.initial_state_with(&[defaults])
                    .expect("one valid seed genome"),
            ),
            Tuner::Cmaes(cmaes) => TunerState::Cmaes(
                cmaes
                    .initial_state_at(&defaults)
                    .expect("the defaults lie inside the bounds"),
            ),
        }
    }

    /// The navigator parameters of a genome.
    pub fn params(&self, genome: &[f64]) -> NavigatorParams {
        from_genome_of(genome, self.fitness.base(), self.fitness.genes())
            .expect("GA genomes lie inside the bounds")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scenario_bound_is_the_callers() {
        let config = TuningConfig::default();
        let pointer = |e: ValidationErrors| e.0[0].pointer.clone();
        assert_eq!(
            pointer(config.validate(33, MAX_SCENARIOS).unwrap_err()),
            "/scenarios"
        );
        assert!(config.validate(32, MAX_SCENARIOS).is_ok());
        assert!(config.validate(63, MAX_LOCAL_SCENARIOS).is_ok());
        assert_eq!(
            pointer(
                config
                    .validate(MAX_LOCAL_SCENARIOS + 1, MAX_LOCAL_SCENARIOS)
                    .unwrap_err()
            ),
            "/scenarios"
        );
        assert_eq!(
            pointer(config.validate(0, MAX_LOCAL_SCENARIOS).unwrap_err()),
            "/scenarios"
        );
    }

    #[test]
    fn a_base_keeps_its_untuned_fields_and_seeds_the_first_generation() {
        let mut base = NavigatorParams::default();
        base.memory.seconds = 4.0;
        base.fuzzy.steer_side = crate::geometry::deg(70.0);
        let config = TuningConfig {
            population: 4,
            generations: 1,
            base: Some(base),
            ..TuningConfig::default()
        };
        let scenarios = vec![crate::builtin::builtin("u").unwrap().build().unwrap()];
        let tuning = Tuning::new(scenarios, &config).unwrap();
        let TunerState::Ga(state) = tuning.initial_state() else {
            panic!("the GA")
        };
        let first = tuning.params(&state.population[0]);
        assert_eq!(first, base, "the first individual is the base");
        let other = tuning.params(&state.population[1]);
        assert_eq!(other.memory, base.memory, "an untuned field");
        assert_ne!(other.fuzzy, base.fuzzy);

        // A base outside the genes' bounds (steer_side: 45–90°) or its own
        // is refused at its pointer.
        let refused = |base| {
            TuningConfig {
                base: Some(base),
                ..TuningConfig::default()
            }
            .validate(1, MAX_SCENARIOS)
            .unwrap_err()
        };
        let mut outside = base;
        outside.fuzzy.steer_side = crate::geometry::deg(30.0);
        outside.memory.half_width = 1.0;
        let errors = refused(outside);
        let pointers: Vec<&str> = errors.0.iter().map(|e| e.pointer.as_str()).collect();
        assert_eq!(
            pointers,
            ["/base/memory/half_width"],
            "its own bounds first"
        );
        outside.memory.half_width = 0.2;
        assert_eq!(refused(outside).0[0].pointer, "/base/fuzzy/steer_side");

        // speed_normal is not a gene, but every genome must keep it between
        // speed_low (genes up to 0.05) and speed_high (genes from 0.05).
        let mut fast = NavigatorParams::default();
        fast.fuzzy.speed_normal = 0.08;
        fast.fuzzy.speed_high = 0.1;
        assert_eq!(refused(fast).0[0].pointer, "/base/fuzzy/speed_normal");
    }
}
