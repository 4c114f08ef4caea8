//! [`GaState`]: everything a run needs to continue, as one serialisable
//! value; [`GenerationStats`], the per-generation record; [`GaOutcome`].

use serde::{Deserialize, Serialize};

use super::bounds::GeneBounds;
use super::random::RngPosition;

/// The complete state of a run after its last completed generation.
///
/// It is plain data: saving it (e.g. `serde_json::to_string`) and loading
/// it later continues the run exactly where it stopped, bit for bit. All
/// numbers in it are finite, so its JSON form is exact.
///
/// Before generation 0 is evaluated (fresh from
/// [`Ga::initial_state`](super::Ga::initial_state)) it holds the initial
/// population and no fitness values; afterwards, the population of the last
/// completed generation with its fitness values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaState {
    pub(crate) rng: RngPosition,
    pub(crate) population: Vec<Vec<f64>>,
    /// Empty before generation 0 is evaluated, else one per individual.
    pub(crate) fitness: Vec<f64>,
    /// One entry per completed generation, in order.
    pub(crate) history: Vec<GenerationStats>,
}

impl GaState {
    /// The number of completed generations, which is also the index of the
    /// next generation to evaluate.
    pub fn generation(&self) -> usize {
        self.history.len()
    }

    /// The current population: the initial one before generation 0 is
    /// evaluated, else that of the last completed generation.
    pub fn population(&self) -> &[Vec<f64>] {
        &self.population
    }

    /// Fitness of each individual of [`population`](Self::population), in
    /// the same order; empty before generation 0 is evaluated.
    pub fn fitness(&self) -> &[f64] {
        &self.fitness
    }

    /// The statistics of every completed generation, in order.
    pub fn history(&self) -> &[GenerationStats] {
        &self.history
    }

    /// The statistics of the last completed generation.
    pub fn latest(&self) -> Option<&GenerationStats> {
        self.history.last()
    }

    /// The statistics of the earliest generation that holds the best
    /// genome found so far (its `best_genome` and `best_fitness`).
    pub fn best(&self) -> Option<&GenerationStats> {
        best_of(&self.history)
    }

    /// The best genome found so far, or `None` before generation 0 is
    /// evaluated.
    pub fn outcome(&self) -> Option<GaOutcome> {
        outcome_of(&self.history)
    }
}

/// The earliest generation of `history` holding its best genome.
pub(crate) fn best_of(history: &[GenerationStats]) -> Option<&GenerationStats> {
    history.iter().reduce(|best, candidate| {
        if candidate.best_fitness > best.best_fitness {
            candidate
        } else {
            best
        }
    })
}

/// The outcome of a run whose completed generations are `history`.
pub(crate) fn outcome_of(history: &[GenerationStats]) -> Option<GaOutcome> {
    let best = best_of(history)?;
    Some(GaOutcome {
        best_genome: best.best_genome.clone(),
        best_fitness: best.best_fitness,
        found_in_generation: best.generation,
        generations: history.len(),
        evaluations: history.last().map_or(0, |latest| latest.evaluations),
    })
}

/// What happened in one generation; reported to the progress callback and
/// kept in [`GaState::history`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerationStats {
    /// The generation's index; 0 is the initial population.
    pub generation: usize,
    /// The highest fitness in this generation (with elitism ≥ 1 it is also
    /// the best so far, and never decreases).
    pub best_fitness: f64,
    /// The mean fitness of this generation.
    pub mean_fitness: f64,
    /// Mean over genes of the population standard deviation of that gene,
    /// divided by the gene's range `hi - lo`: 0 when all individuals are
    /// equal, at most 0.5, about 0.29 for a uniform random population.
    pub diversity: f64,
    /// The genome with `best_fitness` (the first one, if tied).
    pub best_genome: Vec<f64>,
    /// Fitness evaluations so far, this generation included (elites are
    /// not re-evaluated).
    pub evaluations: u64,
    /// CMA-ES only: the step size `σ` this generation's samples were drawn
    /// with, as a fraction of each gene's range. Absent for the GA (whose
    /// states and events are unchanged by it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
}

impl GenerationStats {
    /// Summarises an evaluated population; `fitness` is finite and as long
    /// as `population`, which is not empty.
    pub(crate) fn of(
        generation: usize,
        population: &[Vec<f64>],
        fitness: &[f64],
        bounds: &[GeneBounds],
        evaluations: u64,
    ) -> Self {
        let count = fitness.len() as f64;
        let mut best = 0;
        for (index, &score) in fitness.iter().enumerate() {
            if score > fitness[best] {
                best = index;
            }
        }
        // Summing score/count cannot overflow where summing scores could;
        // the clamp absorbs rounding when every score is near ±f64::MAX.
        let mean_fitness = fitness
            .iter()
            .map(|score| score / count)
            .sum::<f64>()
            .clamp(f64::MIN, f64::MAX);
        Self {
            generation,
            best_fitness: fitness[best],
            mean_fitness,
            diversity: diversity(population, bounds),
            best_genome: population[best].clone(),
            evaluations,
            sigma: None,
        }
    }
}

/// See [`GenerationStats::diversity`].
fn diversity(population: &[Vec<f64>], bounds: &[GeneBounds]) -> f64 {
    let count = population.len() as f64;
    let spread_sum: f64 = bounds
        .iter()
        .enumerate()
        .map(|(gene, range)| {
            let scaled = |genome: &Vec<f64>| (genome[gene] - range.lo) / range.width();
            let mean = population.iter().map(scaled).sum::<f64>() / count;
            let variance = population
                .iter()
                .map(|genome| (scaled(genome) - mean).powi(2))
                .sum::<f64>()
                / count;
            variance.sqrt()
        })
        .sum();
    spread_sum / bounds.len() as f64
}

/// The result of a run: the best genome found and what it cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaOutcome {
    /// The best genome found (the earliest, if tied).
    pub best_genome: Vec<f64>,
    /// Its fitness.
    pub best_fitness: f64,
    /// The generation it was first found in.
    pub found_in_generation: usize,
    /// Completed generations.
    pub generations: usize,
    /// Fitness evaluations performed.
    pub evaluations: u64,
}
