//! [`Ga`]: a validated configuration with its bounds, and the generation
//! loop (`initial_state`, `step`, `run`).

use std::ops::ControlFlow;

use rayon::ThreadPool;

use super::bounds::{GeneBounds, validate_bounds};
use super::config::{Crossover, GaConfig};
use super::error::{GaError, StepError};
use super::fitness::{CancelFlag, Fitness, evaluate_all, finite_or_invalid};
use super::operators::{blx_alpha, gaussian_mutation, sbx, tournament};
use super::random::Draws;
use super::random::RngPosition;
use super::state::{GaOutcome, GaState, GenerationStats};

/// A genetic algorithm ready to run: a validated [`GaConfig`] and the
/// bounds of every gene. It holds no run state (see [`GaState`]), so one
/// `Ga` can drive any number of runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Ga {
    config: GaConfig,
    bounds: Vec<GeneBounds>,
}

impl Ga {
    /// Validates `config` and `bounds` (one interval per gene).
    pub fn new(config: GaConfig, bounds: Vec<GeneBounds>) -> Result<Self, GaError> {
        config.validate()?;
        validate_bounds(&bounds)?;
        Ok(Self { config, bounds })
    }

    /// The configuration.
    pub fn config(&self) -> &GaConfig {
        &self.config
    }

    /// The bounds, one per gene.
    pub fn bounds(&self) -> &[GeneBounds] {
        &self.bounds
    }

    /// A fresh run: `population` genomes drawn uniformly inside the bounds,
    /// not yet evaluated (generation 0 is evaluated by the first
    /// [`step`](Self::step)).
    pub fn initial_state(&self) -> GaState {
        self.fill_initial_population(Vec::new())
    }

    /// Like [`initial_state`](Self::initial_state), but the population
    /// starts with `seed_genomes` (e.g. the current default parameters) and
    /// only the rest is drawn at random. With elitism ≥ 1 the run can then
    /// never end worse than the best seed genome.
    ///
    /// Each seed genome must have one value per gene, inside its bounds;
    /// there may be at most `population` of them.
    pub fn initial_state_with(&self, seed_genomes: &[Vec<f64>]) -> Result<GaState, GaError> {
        if seed_genomes.len() > self.config.population {
            return Err(GaError::invalid(
                "seed_genomes",
                format!("at most population = {} genomes", self.config.population),
                format!("{} genomes", seed_genomes.len()),
            ));
        }
        for (index, genome) in seed_genomes.iter().enumerate() {
            self.check_genome(genome)
                .map_err(|(detail, allowed, got)| {
                    GaError::invalid(format!("seed_genomes[{index}]{detail}"), allowed, got)
                })?;
        }
        Ok(self.fill_initial_population(seed_genomes.to_vec()))
    }

    fn fill_initial_population(&self, mut population: Vec<Vec<f64>>) -> GaState {
        let mut draws = Draws::start(self.config.seed);
        while population.len() < self.config.population {
            let genome = self
                .bounds
                .iter()
                .map(|gene| (gene.lo + draws.unit() * gene.width()).clamp(gene.lo, gene.hi))
                .collect();
            population.push(genome);
        }
        GaState {
            rng: draws.position(),
            population,
            fitness: Vec::new(),
            history: Vec::new(),
        }
    }

    /// Whether `state` has all `config.generations` generations.
    pub fn is_finished(&self, state: &GaState) -> bool {
        state.generation() >= self.config.generations
    }

    /// Checks that `state` (typically loaded from storage) was produced by
    /// a GA with this seed, population size and bounds, and is internally
    /// consistent. [`step`](Self::step) and [`run`](Self::run) call it.
    ///
    /// A state may be continued with a larger `generations` than it was
    /// started with; that equals a run configured that way from the start.
    pub fn check_state(&self, state: &GaState) -> Result<(), GaError> {
        let mismatch = |what: String| Err(GaError::State(what));
        if state.rng.seed != self.config.seed {
            return mismatch(format!(
                "it was seeded with {}, this GA with {}",
                state.rng.seed, self.config.seed
            ));
        }
        if state.population.len() != self.config.population {
            return mismatch(format!(
                "it has {} individuals, this GA {}",
                state.population.len(),
                self.config.population
            ));
        }
        for (index, genome) in state.population.iter().enumerate() {
            if let Err((detail, allowed, got)) = self.check_genome(genome) {
                return mismatch(format!(
                    "population[{index}]{detail} must be {allowed}, got {got}"
                ));
            }
        }
        let expected_scores = if state.history.is_empty() {
            0
        } else {
            state.population.len()
        };
        if state.fitness.len() != expected_scores {
            return mismatch(format!(
                "it has {} fitness values after {} generations, expected {expected_scores}",
                state.fitness.len(),
                state.history.len()
            ));
        }
        if let Some(score) = state.fitness.iter().find(|score| !score.is_finite()) {
            return mismatch(format!("fitness value {score} is not finite"));
        }
        for (index, stats) in state.history.iter().enumerate() {
            if stats.generation != index || stats.best_genome.len() != self.bounds.len() {
                return mismatch(format!("history[{index}] is not generation {index}"));
            }
        }
        Ok(())
    }

    /// `Err((path suffix, allowed, got))` for a genome of the wrong length
    /// or with a gene outside its bounds.
    fn check_genome(&self, genome: &[f64]) -> Result<(), (String, String, String)> {
        if genome.len() != self.bounds.len() {
            return Err((
                String::new(),
                format!("a genome of {} genes", self.bounds.len()),
                format!("{} genes", genome.len()),
            ));
        }
        for (gene, (value, range)) in genome.iter().zip(&self.bounds).enumerate() {
            if !range.contains(*value) {
                return Err((
                    format!("[{gene}]"),
                    format!("in [{}, {}]", range.lo, range.hi),
                    value.to_string(),
                ));
            }
        }
        Ok(())
    }

    /// Advances `state` by one generation and returns its statistics.
    ///
    /// Generation 0 evaluates the initial population. Every later
    /// generation keeps the `elitism` best individuals of the previous one
    /// (with their fitness) and fills the rest with children: two parents
    /// by tournament, crossover with probability `crossover_rate` (else
    /// copies), Gaussian mutation, and evaluation of the children on `pool`.
    ///
    /// It is exactly [`plan`](Self::plan), [`evaluate`](super::evaluate) of
    /// the plan's genomes, and [`reduce`](Self::reduce); callers that
    /// evaluate elsewhere (in chunks, on other machines) call those three
    /// themselves and get the same generation.
    ///
    /// If `cancel` is set before or during the generation, returns
    /// [`StepError::Cancelled`] and leaves `state` untouched.
    pub fn step<'s, F, C>(
        &self,
        state: &'s mut GaState,
        fitness: &F,
        pool: &ThreadPool,
        cancel: &C,
    ) -> Result<&'s GenerationStats, StepError>
    where
        F: Fitness + ?Sized,
        C: CancelFlag + ?Sized,
    {
        let plan = self.plan(state)?;
        if cancel.is_cancelled() {
            return Err(StepError::Cancelled);
        }
        // Nothing in `state` changes until the generation's evaluations are
        // all done, so a cancellation (or a panicking fitness) leaves it at
        // the last completed generation.
        let scores =
            evaluate_all(plan.genomes(), fitness, pool, cancel).ok_or(StepError::Cancelled)?;
        self.reduce(state, plan, &scores)
    }

    /// The first half of a generation: the genomes it must evaluate, in
    /// order (the whole initial population for generation 0, else the
    /// children bred from the last completed generation), with what
    /// [`reduce`](Self::reduce) needs to finish it. Pure: `state` is not
    /// changed and the same state always gives the same plan, so any
    /// process holding the state (a checkpoint) plans the same genomes.
    pub fn plan(&self, state: &GaState) -> Result<GenerationPlan, StepError> {
        self.check_state(state).map_err(StepError::InvalidState)?;
        if self.is_finished(state) {
            return Err(StepError::Finished);
        }
        let generation = state.generation();
        if generation == 0 {
            return Ok(GenerationPlan {
                generation,
                genomes: state.population.clone(),
                elites: Vec::new(),
                elite_fitness: Vec::new(),
                rng_after: state.rng,
            });
        }
        let mut draws = Draws::at(state.rng);
        let (elites, elite_fitness) = self.elites(state);
        let genomes = self.breed(&state.population, &state.fitness, &mut draws);
        Ok(GenerationPlan {
            generation,
            genomes,
            elites,
            elite_fitness,
            rng_after: draws.position(),
        })
    }

    /// The second half of a generation: given the fitness of every genome
    /// of `plan` (in the plan's order, however and wherever they were
    /// computed), moves `state` to the completed generation and returns its
    /// statistics. A non-finite score is recorded as
    /// [`INVALID_FITNESS`](super::INVALID_FITNESS).
    ///
    /// Fails with [`StepError::InvalidState`], leaving `state` untouched,
    /// if `plan` was not made from `state` (another generation) or
    /// `scores` does not hold one value per planned genome.
    pub fn reduce<'s>(
        &self,
        state: &'s mut GaState,
        plan: GenerationPlan,
        scores: &[f64],
    ) -> Result<&'s GenerationStats, StepError> {
        let invalid = |what: String| Err(StepError::InvalidState(GaError::State(what)));
        if plan.generation != state.generation() {
            return invalid(format!(
                "the plan is for generation {}, the state is before generation {}",
                plan.generation,
                state.generation()
            ));
        }
        if scores.len() != plan.genomes.len() {
            return invalid(format!(
                "{} fitness values for {} planned genomes",
                scores.len(),
                plan.genomes.len()
            ));
        }
        let generation = plan.generation;
        let evaluations_before = state.latest().map_or(0, |latest| latest.evaluations);
        let evaluated = plan.genomes.len();
        let GenerationPlan {
            genomes,
            mut elites,
            mut elite_fitness,
            rng_after,
            ..
        } = plan;
        elites.extend(genomes);
        elite_fitness.extend(scores.iter().map(|&score| finite_or_invalid(score)));
        state.rng = rng_after;
        state.population = elites;
        state.fitness = elite_fitness;
        let stats = GenerationStats::of(
            generation,
            &state.population,
            &state.fitness,
            &self.bounds,
            evaluations_before + evaluated as u64,
        );
        state.history.push(stats);
        Ok(&state.history[generation])
    }

    /// The `elitism` fittest individuals and their fitness, fittest first
    /// (ties in population order).
    fn elites(&self, state: &GaState) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut ranking: Vec<usize> = (0..state.population.len()).collect();
        ranking.sort_by(|&a, &b| state.fitness[b].total_cmp(&state.fitness[a]));
        ranking
            .into_iter()
            .take(self.config.elitism)
            .map(|index| (state.population[index].clone(), state.fitness[index]))
            .unzip()
    }

    /// `population - elitism` children of `parents`, drawing from `draws`
    /// in a fixed order: per pair, two tournaments, the crossover coin, the
    /// crossover's draws, then each kept child's mutation draws.
    fn breed(&self, parents: &[Vec<f64>], fitness: &[f64], draws: &mut Draws) -> Vec<Vec<f64>> {
        let config = &self.config;
        let wanted = config.population - config.elitism;
        let mut children = Vec::with_capacity(wanted);
        while children.len() < wanted {
            let first = &parents[tournament(fitness, config.tournament_size, draws)];
            let second = &parents[tournament(fitness, config.tournament_size, draws)];
            let pair = if draws.unit() < config.crossover_rate {
                match config.crossover {
                    Crossover::Blx { alpha } => {
                        blx_alpha(first, second, alpha, &self.bounds, draws)
                    }
                    Crossover::Sbx { eta } => sbx(first, second, eta, &self.bounds, draws),
                }
            } else {
                [first.clone(), second.clone()]
            };
            for mut child in pair.into_iter().take(wanted - children.len()) {
                gaussian_mutation(
                    &mut child,
                    config.mutation_rate,
                    config.mutation_sigma,
                    &self.bounds,
                    draws,
                );
                children.push(child);
            }
        }
        children
    }

    /// Steps `state` until it is finished, calling `on_generation` with each
    /// completed generation's statistics and the state (the moment to save
    /// it). The callback returns `ControlFlow::Break(())` to stop at that
    /// safe point, which yields [`StepError::Stopped`] unless the run was
    /// finished anyway.
    ///
    /// On any error, `state` is at its last completed generation and can be
    /// resumed by calling `run` again; the result equals an uninterrupted
    /// run's. A state that is already finished returns its outcome at once.
    pub fn run<F, C>(
        &self,
        state: &mut GaState,
        fitness: &F,
        pool: &ThreadPool,
        cancel: &C,
        mut on_generation: impl FnMut(&GenerationStats, &GaState) -> ControlFlow<()>,
    ) -> Result<GaOutcome, StepError>
    where
        F: Fitness + ?Sized,
        C: CancelFlag + ?Sized,
    {
        while !self.is_finished(state) {
            self.step(state, fitness, pool, cancel)?;
            if let Some(latest) = state.latest()
                && on_generation(latest, state).is_break()
                && !self.is_finished(state)
            {
                return Err(StepError::Stopped);
            }
        }
        self.check_state(state).map_err(StepError::InvalidState)?;
        state.outcome().ok_or_else(|| {
            StepError::InvalidState(GaError::State("no generation was evaluated".into()))
        })
    }
}

/// One generation between [`Ga::plan`] and [`Ga::reduce`]: the genomes to
/// evaluate and what the GA keeps meanwhile (the elites with their fitness,
/// the random number generator after breeding). Plain data; the genomes
/// may be evaluated in any order, in any number of pieces, anywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerationPlan {
    generation: usize,
    genomes: Vec<Vec<f64>>,
    elites: Vec<Vec<f64>>,
    elite_fitness: Vec<f64>,
    rng_after: RngPosition,
}

impl GenerationPlan {
    /// The index of the generation this plan completes.
    pub fn generation(&self) -> usize {
        self.generation
    }

    /// The genomes to evaluate, in the order [`Ga::reduce`] wants their
    /// fitness.
    pub fn genomes(&self) -> &[Vec<f64>] {
        &self.genomes
    }
}
