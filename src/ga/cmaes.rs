//! CMA-ES, the second optimiser: the covariance matrix adaptation evolution
//! strategy (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016; the
//! `(μ/μ_W, λ)` algorithm of its appendix A with positive weights only),
//! over the same bounded genomes, [`Fitness`] and [`CancelFlag`] as the GA,
//! and with the same guarantees.
//!
//! # The search space
//!
//! CMA-ES works in coordinates normalised by the bounds: gene `i` is
//! `y_i = (x_i − lo_i) / (hi_i − lo_i)`, so every coordinate lives in
//! `[0, 1]` and one `σ` means the same fraction of every gene's range. A
//! generation samples `λ` points `x_k = m + σ·B·D·z_k` with `z_k ~ N(0, I)`
//! and `C = B·D²·Bᵀ`.
//!
//! # Bounds: mirror for evaluation, penalise for ranking
//!
//! A sample outside `[0, 1]ⁿ` is **mirrored** back inside (the GA's
//! [`GeneBounds::reflect`]) and that point is what the fitness sees, what
//! the statistics report and what a run can return: every genome handed
//! out is inside its bounds. The distribution is updated with the
//! *unrepaired* sample (so the update is the textbook one, with the steps
//! that were actually drawn), ranked by
//! `f(mirror(x)) − s·‖x − mirror(x)‖²`, where `s` is the spread (max − min)
//! of the generation's finite fitness values (1 if they are all equal).
//! Why this method:
//!
//! * mirroring, as in the GA, does not pile samples up on a bound the way
//!   clamping does, and a bound is still reachable exactly;
//! * without the penalty a sample far outside would rank as well as its
//!   mirror image inside, the mean could wander out of the box, and `σ`
//!   would grow along the bounded coordinates (nothing would hold it back);
//! * scaling the penalty by the generation's own spread keeps the ranking
//!   invariant under `f ↦ a·f + b` (`a > 0`), as CMA-ES itself is, with no
//!   weight to tune and no extra state to save: a sample 0.1 of a range
//!   outside loses 1% of the spread, one a whole range outside all of it.
//!
//! Hansen's own boundary handling (the tutorial's appendix B, pycma's
//! `BoundPenalty`) adapts a penalty weight per coordinate across
//! generations; it would add state and parameters for little gain on a
//! 16-gene box where the optimum is mostly inside.
//!
//! # Generations
//!
//! `generations` counts generation 0, as for the GA. Generation 0 evaluates
//! the initial mean (e.g. the current defaults; the centre of the box
//! otherwise) and then `λ` samples; only the samples update the
//! distribution, but the mean competes for the best genome, so a tuned
//! result never scores below its starting point. Every later generation
//! evaluates `λ` samples: a run costs `1 + generations · λ` evaluations.
//! [`GenerationStats`] of a generation are those of its evaluated (mirrored)
//! genomes, with `sigma` the step size they were drawn with.
//!
//! # Determinism contract
//!
//! As the GA's: all randomness is the seeded ChaCha8 stream of the GA
//! (`Draws`: Box–Muller normals with `libm`), drawn on the calling thread in
//! a fixed order (sample by sample, coordinate by coordinate); fitness
//! values are computed anywhere and put back by index; the state after a
//! generation ([`CmaesState`]: mean, `σ`, `C`, the paths `p_σ` and `p_c`,
//! the history and the RNG position) is plain data whose JSON round trip is
//! exact, so a resumed run is bit for bit an uninterrupted one.
//!
//! `B` and `D` are not stored: [`Cmaes::plan`] recomputes them from `C` with
//! nalgebra's `SymmetricEigen`, a fixed sequence of IEEE operations (no
//! threads, no run-time CPU dispatch: the products around it are plain
//! loops here, not nalgebra's `matrixmultiply` path), so the same bits of
//! `C` give the same `B` and `D` in the same binary. That is what resuming
//! relies on; across platforms it also holds wherever the standard
//! library's `sqrt`/`hypot` agree (`sqrt` is exact everywhere), which is not
//! promised.
//!
//! # Limits
//!
//! | item | allowed | default |
//! |---|---|---|
//! | `population` (λ) | 4..=512 | `4 + ⌊3 ln n⌋` (12 for 16 genes) |
//! | `mu` (μ, parents) | 1..=⌊λ/2⌋ | `⌊λ/2⌋` |
//! | `initial_sigma` (fraction of each range) | (0, 1] | 0.25 |
//! | `generations` | 1..=1000 | 20 |
//! | `seed` | any `u64` | 0 |
//!
//! `σ` is kept in `[1e-12, 1e3]` and the eigenvalues of `C` at least
//! `1e-300`, so the state stays finite however the fitness behaves.

use std::ops::{ControlFlow, RangeInclusive};

use nalgebra::{DMatrix, SymmetricEigen};
use rayon::ThreadPool;
use serde::{Deserialize, Serialize};

use super::bounds::{GeneBounds, validate_bounds};
use super::config::{GENERATIONS_LIMITS, POPULATION_LIMITS};
use super::error::{GaError, StepError};
use super::fitness::{CancelFlag, Fitness, INVALID_FITNESS, evaluate_all, finite_or_invalid};
use super::random::{Draws, RngPosition};
use super::state::{GaOutcome, GenerationStats, best_of, outcome_of};

/// Allowed initial step sizes, as a fraction of each gene's range (the
/// lower end is excluded).
pub const INITIAL_SIGMA_LIMITS: RangeInclusive<f64> = 0.0..=1.0;
/// The default initial step size: a quarter of each gene's range.
pub const DEFAULT_INITIAL_SIGMA: f64 = 0.25;
/// `σ` never leaves this range.
const SIGMA_RANGE: RangeInclusive<f64> = 1e-12..=1e3;
/// The smallest eigenvalue of `C` used for sampling.
const MIN_EIGENVALUE: f64 = 1e-300;

/// Hansen's default population size for `genes` coordinates:
/// `4 + ⌊3 ln n⌋`, at least the smallest allowed (4).
pub fn default_population(genes: usize) -> usize {
    let n = genes.max(1) as f64;
    (4 + libm::floor(3.0 * libm::log(n)) as usize)
        .clamp(*POPULATION_LIMITS.start(), *POPULATION_LIMITS.end())
}

/// The parameters of a CMA-ES run. Everything else (the weights, the
/// learning rates `c_σ`, `d_σ`, `c_c`, `c_1`, `c_μ`) follows from `n`, `λ`
/// and `μ` by the tutorial's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmaesConfig {
    /// λ, the samples per generation (4..=512).
    pub population: usize,
    /// μ, the best samples that move the mean (1..=⌊λ/2⌋); `None` is ⌊λ/2⌋.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<usize>,
    /// The initial step size, as a fraction of each gene's range, in (0, 1].
    pub initial_sigma: f64,
    /// Generations, generation 0 included (1..=1000).
    pub generations: usize,
    /// Seed of the run's only random number generator.
    pub seed: u64,
}

impl CmaesConfig {
    /// The tutorial's defaults for `genes` coordinates: λ = 4 + ⌊3 ln n⌋,
    /// μ = ⌊λ/2⌋, σ₀ = 0.25, 20 generations, seed 0.
    pub fn for_genes(genes: usize) -> Self {
        Self {
            population: default_population(genes),
            mu: None,
            initial_sigma: DEFAULT_INITIAL_SIGMA,
            generations: 20,
            seed: 0,
        }
    }

    /// μ, the default filled in.
    pub fn mu(&self) -> usize {
        self.mu.unwrap_or(self.population / 2)
    }

    /// Checks every field against its limit; the error names the first
    /// offending field (`population`, `mu`, `initial_sigma`, `generations`).
    pub fn validate(&self) -> Result<(), GaError> {
        let count = |field: &str, value: usize, allowed: RangeInclusive<usize>| {
            if allowed.contains(&value) {
                Ok(())
            } else {
                Err(GaError::invalid(
                    field,
                    format!("in {}..={}", allowed.start(), allowed.end()),
                    value,
                ))
            }
        };
        count("population", self.population, POPULATION_LIMITS)?;
        count("mu", self.mu(), 1..=self.population / 2)?;
        count("generations", self.generations, GENERATIONS_LIMITS)?;
        if !(self.initial_sigma > *INITIAL_SIGMA_LIMITS.start()
            && self.initial_sigma <= *INITIAL_SIGMA_LIMITS.end())
        {
            return Err(GaError::invalid(
                "initial_sigma",
                "in (0, 1]",
                self.initial_sigma,
            ));
        }
        Ok(())
    }
}

/// The strategy parameters derived from `n`, `λ`, `μ` (tutorial, table 1).
#[derive(Clone, Debug, PartialEq)]
struct Strategy {
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    /// E‖N(0, I)‖ ≈ √n (1 − 1/(4n) + 1/(21n²)).
    chi_n: f64,
}

impl Strategy {
    fn new(n: usize, lambda: usize, mu: usize) -> Self {
        let nf = n as f64;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| libm::log((lambda as f64 + 1.0) / 2.0) - libm::log(i as f64))
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3) * (nf + 1.3) + mu_eff);
        let c_mu = (1.0 - c_1)
            .min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0) * (nf + 2.0) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Self {
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
        }
    }
}

/// A CMA-ES ready to run: a validated [`CmaesConfig`] and the bounds of
/// every gene. Like [`Ga`](super::Ga) it holds no run state.
#[derive(Clone, Debug, PartialEq)]
pub struct Cmaes {
    config: CmaesConfig,
    bounds: Vec<GeneBounds>,
    strategy: Strategy,
}

/// The complete state of a CMA-ES run after its last completed generation,
/// in normalised coordinates; plain data, like [`GaState`](super::GaState).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmaesState {
    pub(crate) rng: RngPosition,
    /// The distribution's mean `m`.
    pub(crate) mean: Vec<f64>,
    /// The step size `σ`.
    pub(crate) sigma: f64,
    /// The covariance matrix `C`, row by row (symmetric).
    pub(crate) covariance: Vec<Vec<f64>>,
    /// The evolution path of `σ`, `p_σ`.
    pub(crate) path_sigma: Vec<f64>,
    /// The evolution path of `C`, `p_c`.
    pub(crate) path_c: Vec<f64>,
    /// One entry per completed generation, in order.
    pub(crate) history: Vec<GenerationStats>,
}

impl CmaesState {
    /// Completed generations (the index of the next one).
    pub fn generation(&self) -> usize {
        self.history.len()
    }

    /// The current step size `σ` (a fraction of each gene's range).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The current mean, in normalised coordinates (`[0, 1]` is the box;
    /// the mean may stray slightly outside, it is never evaluated after
    /// generation 0).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The covariance matrix `C`, row by row, in normalised coordinates.
    pub fn covariance(&self) -> &[Vec<f64>] {
        &self.covariance
    }

    /// The statistics of every completed generation, in order.
    pub fn history(&self) -> &[GenerationStats] {
        &self.history
    }

    /// The statistics of the last completed generation.
    pub fn latest(&self) -> Option<&GenerationStats> {
        self.history.last()
    }

    /// The earliest generation holding the best genome found so far.
    pub fn best(&self) -> Option<&GenerationStats> {
        best_of(&self.history)
    }

    /// The best genome found so far, or `None` before generation 0.
    pub fn outcome(&self) -> Option<GaOutcome> {
        outcome_of(&self.history)
    }
}

/// One generation between [`Cmaes::plan`] and [`Cmaes::reduce`]: the
/// genomes to evaluate (mirrored into the bounds, in the genes' units) and
/// the unrepaired samples the update needs. Plain data.
#[derive(Clone, Debug, PartialEq)]
pub struct CmaesPlan {
    generation: usize,
    genomes: Vec<Vec<f64>>,
    /// 1 in generation 0 (the mean comes first), else 0.
    leading: usize,
    /// Per sample: `y_k = B D z_k`, the step before `σ`.
    steps: Vec<Vec<f64>>,
    /// Per sample: `B z_k = C^{-1/2} y_k`.
    whitened: Vec<Vec<f64>>,
    /// Per sample: `‖x_k − mirror(x_k)‖²`, normalised.
    excursion: Vec<f64>,
    rng_after: RngPosition,
}

impl CmaesPlan {
    /// The index of the generation this plan completes.
    pub fn generation(&self) -> usize {
        self.generation
    }

    /// The genomes to evaluate, in the order [`Cmaes::reduce`] wants their
    /// fitness.
    pub fn genomes(&self) -> &[Vec<f64>] {
        &self.genomes
    }
}

const UNIT: GeneBounds = GeneBounds::new(0.0, 1.0);

impl Cmaes {
    /// Validates `config` and `bounds`.
    pub fn new(config: CmaesConfig, bounds: Vec<GeneBounds>) -> Result<Self, GaError> {
        config.validate()?;
        validate_bounds(&bounds)?;
        let strategy = Strategy::new(bounds.len(), config.population, config.mu());
        Ok(Self {
            config,
            bounds,
            strategy,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CmaesConfig {
        &self.config
    }

    /// The bounds, one per gene.
    pub fn bounds(&self) -> &[GeneBounds] {
        &self.bounds
    }

    fn genes(&self) -> usize {
        self.bounds.len()
    }

    /// A fresh run whose mean is the centre of the box.
    pub fn initial_state(&self) -> CmaesState {
        self.fresh(vec![0.5; self.genes()])
    }

    /// A fresh run whose mean is `genome` (e.g. the current defaults),
    /// which must have one value per gene, inside its bounds.
    pub fn initial_state_at(&self, genome: &[f64]) -> Result<CmaesState, GaError> {
        if genome.len() != self.genes() {
            return Err(GaError::invalid(
                "mean",
                format!("a genome of {} genes", self.genes()),
                format!("{} genes", genome.len()),
            ));
        }
        for (gene, (value, range)) in genome.iter().zip(&self.bounds).enumerate() {
            if !range.contains(*value) {
                return Err(GaError::invalid(
                    format!("mean[{gene}]"),
                    format!("in [{}, {}]", range.lo, range.hi),
                    value,
                ));
            }
        }
        let normalised = genome
            .iter()
            .zip(&self.bounds)
            .map(|(value, range)| ((value - range.lo) / range.width()).clamp(0.0, 1.0))
            .collect();
        Ok(self.fresh(normalised))
    }

    fn fresh(&self, mean: Vec<f64>) -> CmaesState {
        let n = self.genes();
        let covariance = (0..n)
            .map(|row| (0..n).map(|col| f64::from(row == col)).collect())
            .collect();
        CmaesState {
            rng: Draws::start(self.config.seed).position(),
            mean,
            sigma: self.config.initial_sigma,
            covariance,
            path_sigma: vec![0.0; n],
            path_c: vec![0.0; n],
            history: Vec::new(),
        }
    }

    /// Whether `state` has all `config.generations` generations.
    pub fn is_finished(&self, state: &CmaesState) -> bool {
        state.generation() >= self.config.generations
    }

    /// Checks that `state` (typically loaded from storage) belongs to a
    /// CMA-ES with this seed and genome length and is finite and
    /// consistent. [`plan`](Self::plan) and [`run`](Self::run) call it.
    pub fn check_state(&self, state: &CmaesState) -> Result<(), GaError> {
        let mismatch = |what: String| Err(GaError::State(what));
        let n = self.genes();
        if state.rng.seed != self.config.seed {
            return mismatch(format!(
                "it was seeded with {}, this CMA-ES with {}",
                state.rng.seed, self.config.seed
            ));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if state.mean.len() != n || state.path_sigma.len() != n || state.path_c.len() != n {
            return mismatch(format!("its vectors do not all have {n} coordinates"));
        }
        if state.covariance.len() != n || state.covariance.iter().any(|row| row.len() != n) {
            return mismatch(format!("its covariance matrix is not {n}×{n}"));
        }
        if !(finite(&state.mean)
            && finite(&state.path_sigma)
            && finite(&state.path_c)
            && state.covariance.iter().all(|row| finite(row)))
        {
            return mismatch("it holds a value that is not finite".into());
        }
        if !SIGMA_RANGE.contains(&state.sigma) {
            return mismatch(format!("sigma {} is outside [1e-12, 1e3]", state.sigma));
        }
        for row in 0..n {
            for col in 0..row {
                if state.covariance[row][col].to_bits() != state.covariance[col][row].to_bits() {
                    return mismatch("its covariance matrix is not symmetric".into());
                }
            }
        }
        for (index, stats) in state.history.iter().enumerate() {
            if stats.generation != index || stats.best_genome.len() != n || stats.sigma.is_none() {
                return mismatch(format!("history[{index}] is not generation {index}"));
            }
        }
        Ok(())
    }

    /// The first half of a generation: the genomes to evaluate (generation
    /// 0: the mean, then λ samples; later: λ samples), with what
    /// [`reduce`](Self::reduce) needs. Pure: the same state always gives
    /// the same plan.
    pub fn plan(&self, state: &CmaesState) -> Result<CmaesPlan, StepError> {
        self.check_state(state).map_err(StepError::InvalidState)?;
        if self.is_finished(state) {
            return Err(StepError::Finished);
        }
        let n = self.genes();
        let (basis, scales) = eigen(&state.covariance);
        let mut draws = Draws::at(state.rng);
        let generation = state.generation();
        let leading = usize::from(generation == 0);
        let mut genomes = Vec::with_capacity(self.config.population + leading);
        if leading == 1 {
            genomes.push(self.to_genes(&state.mean));
        }
        let mut steps = Vec::with_capacity(self.config.population);
        let mut whitened = Vec::with_capacity(self.config.population);
        let mut excursion = Vec::with_capacity(self.config.population);
        for _ in 0..self.config.population {
            let z: Vec<f64> = (0..n).map(|_| draws.standard_normal()).collect();
            let scaled: Vec<f64> = z.iter().zip(&scales).map(|(z, d)| z * d).collect();
            let step = mat_vec(&basis, &scaled);
            let white = mat_vec(&basis, &z);
            let mut outside = 0.0;
            let point: Vec<f64> = state
                .mean
                .iter()
                .zip(&step)
                .map(|(m, y)| {
                    let x = m + state.sigma * y;
                    let inside = UNIT.reflect(x);
                    outside += (x - inside) * (x - inside);
                    inside
                })
                .collect();
            genomes.push(self.to_genes(&point));
            steps.push(step);
            whitened.push(white);
            excursion.push(if outside.is_finite() {
                outside
            } else {
                f64::MAX
            });
        }
        Ok(CmaesPlan {
            generation,
            genomes,
            leading,
            steps,
            whitened,
            excursion,
            rng_after: draws.position(),
        })
    }

    /// Normalised coordinates (inside `[0, 1]`) to genes inside the bounds.
    fn to_genes(&self, point: &[f64]) -> Vec<f64> {
        point
            .iter()
            .zip(&self.bounds)
            .map(|(y, range)| (range.lo + y * range.width()).clamp(range.lo, range.hi))
            .collect()
    }

    /// The second half of a generation: given the fitness of every genome
    /// of `plan` in its order, updates the mean, the paths, `C` and `σ`, and
    /// returns the generation's statistics. Fails, leaving `state`
    /// untouched, for a plan of another generation or the wrong number of
    /// scores.
    pub fn reduce<'s>(
        &self,
        state: &'s mut CmaesState,
        plan: CmaesPlan,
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
        let n = self.genes();
        let s = &self.strategy;
        let fitness: Vec<f64> = scores.iter().map(|&f| finite_or_invalid(f)).collect();
        let samples = &fitness[plan.leading..];
        let ranking = self.rank(samples, &plan.excursion);
        let weighted = |vectors: &[Vec<f64>]| -> Vec<f64> {
            let mut sum = vec![0.0; n];
            for (w, &k) in s.weights.iter().zip(&ranking) {
                for (acc, v) in sum.iter_mut().zip(&vectors[k]) {
                    *acc += w * v;
                }
            }
            sum
        };
        let step_w = weighted(&plan.steps);
        let white_w = weighted(&plan.whitened);
        let sigma = state.sigma;

        let mean: Vec<f64> = state
            .mean
            .iter()
            .zip(&step_w)
            .map(|(m, y)| m + sigma * y)
            .collect();
        let cs = (s.c_sigma * (2.0 - s.c_sigma) * s.mu_eff).sqrt();
        let path_sigma: Vec<f64> = state
            .path_sigma
            .iter()
            .zip(&white_w)
            .map(|(p, w)| (1.0 - s.c_sigma) * p + cs * w)
            .collect();
        let norm_sigma = norm(&path_sigma);
        let updates = (plan.generation + 1) as f64;
        let correction = (1.0 - libm::pow(1.0 - s.c_sigma, 2.0 * updates)).sqrt();
        let h_sigma = norm_sigma / correction < (1.4 + 2.0 / (n as f64 + 1.0)) * s.chi_n;
        let cc = (s.c_c * (2.0 - s.c_c) * s.mu_eff).sqrt();
        let path_c: Vec<f64> = state
            .path_c
            .iter()
            .zip(&step_w)
            .map(|(p, y)| (1.0 - s.c_c) * p + if h_sigma { cc * y } else { 0.0 })
            .collect();
        let delta = if h_sigma { 0.0 } else { s.c_c * (2.0 - s.c_c) };
        let keep = 1.0 - s.c_1 - s.c_mu + s.c_1 * delta;
        let mut covariance = state.covariance.clone();
        for (row, cells) in covariance.iter_mut().enumerate() {
            for (col, cell) in cells.iter_mut().enumerate() {
                let mut rank_mu = 0.0;
                for (w, &k) in s.weights.iter().zip(&ranking) {
                    rank_mu += w * (plan.steps[k][row] * plan.steps[k][col]);
                }
                *cell = keep * *cell + s.c_1 * (path_c[row] * path_c[col]) + s.c_mu * rank_mu;
            }
        }
        let new_sigma = sigma * libm::exp((s.c_sigma / s.d_sigma) * (norm_sigma / s.chi_n - 1.0));
        let new_sigma = if new_sigma.is_finite() {
            new_sigma.clamp(*SIGMA_RANGE.start(), *SIGMA_RANGE.end())
        } else {
            *SIGMA_RANGE.end()
        };
        let consistent = mean
            .iter()
            .chain(&path_sigma)
            .chain(&path_c)
            .all(|x| x.is_finite())
            && covariance.iter().flatten().all(|x| x.is_finite());
        if !consistent {
            return invalid("the update overflowed; the state is left as it was".into());
        }

        let evaluations_before = state.latest().map_or(0, |latest| latest.evaluations);
        let mut stats = GenerationStats::of(
            plan.generation,
            &plan.genomes,
            &fitness,
            &self.bounds,
            evaluations_before + plan.genomes.len() as u64,
        );
        stats.sigma = Some(sigma);
        state.rng = plan.rng_after;
        state.mean = mean;
        state.sigma = new_sigma;
        state.covariance = covariance;
        state.path_sigma = path_sigma;
        state.path_c = path_c;
        state.history.push(stats);
        Ok(&state.history[plan.generation])
    }

    /// The samples' indices, best first, by fitness minus the excursion
    /// penalty (see the module docs); ties keep sample order.
    fn rank(&self, fitness: &[f64], excursion: &[f64]) -> Vec<usize> {
        let valid = fitness.iter().copied().filter(|&f| f != INVALID_FITNESS);
        let (lo, hi) = valid.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
            (lo.min(f), hi.max(f))
        });
        let spread = if hi > lo && (hi - lo).is_finite() {
            hi - lo
        } else {
            1.0
        };
        let penalised: Vec<f64> = fitness
            .iter()
            .zip(excursion)
            .map(|(f, d)| (f - spread * d).max(f64::MIN))
            .collect();
        let mut ranking: Vec<usize> = (0..fitness.len()).collect();
        ranking.sort_by(|&a, &b| penalised[b].total_cmp(&penalised[a]));
        ranking
    }

    /// One generation: [`plan`](Self::plan), [`evaluate`](super::evaluate)
    /// on `pool`, [`reduce`](Self::reduce). A cancel before or during it
    /// returns [`StepError::Cancelled`] and leaves `state` untouched.
    pub fn step<'s, F, C>(
        &self,
        state: &'s mut CmaesState,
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
        let scores =
            evaluate_all(plan.genomes(), fitness, pool, cancel).ok_or(StepError::Cancelled)?;
        self.reduce(state, plan, &scores)
    }

    /// Steps `state` until it is finished, like [`Ga::run`](super::Ga::run).
    pub fn run<F, C>(
        &self,
        state: &mut CmaesState,
        fitness: &F,
        pool: &ThreadPool,
        cancel: &C,
        mut on_generation: impl FnMut(&GenerationStats, &CmaesState) -> ControlFlow<()>,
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

/// `B` (columns are eigenvectors) and `D` (square roots of the
/// eigenvalues, at least `√MIN_EIGENVALUE`) of the symmetric `C`.
fn eigen(covariance: &[Vec<f64>]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let n = covariance.len();
    let matrix = DMatrix::from_fn(n, n, |row, col| covariance[row][col]);
    let decomposition = SymmetricEigen::new(matrix);
    let basis = (0..n)
        .map(|row| {
            (0..n)
                .map(|col| decomposition.eigenvectors[(row, col)])
                .collect()
        })
        .collect();
    let scales = decomposition
        .eigenvalues
        .iter()
        .map(|&value| {
            if value.is_finite() {
                value.max(MIN_EIGENVALUE).sqrt()
            } else {
                MIN_EIGENVALUE.sqrt()
            }
        })
        .collect();
    (basis, scales)
}

/// `matrix · vector`, summed in index order.
fn mat_vec(matrix: &[Vec<f64>], vector: &[f64]) -> Vec<f64> {
    matrix
        .iter()
        .map(|row| row.iter().zip(vector).map(|(a, b)| a * b).sum())
        .collect()
}

fn norm(vector: &[f64]) -> f64 {
    vector.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    fn sphere(genome: &[f64]) -> f64 {
        -genome.iter().map(|x| (x - 1.0) * (x - 1.0)).sum::<f64>()
    }

    fn rosenbrock(genome: &[f64]) -> f64 {
        -genome
            .windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum::<f64>()
    }

    fn solve(
        f: fn(&[f64]) -> f64,
        genes: usize,
        generations: usize,
        seed: u64,
        threads: usize,
    ) -> CmaesState {
        let config = CmaesConfig {
            generations,
            seed,
            ..CmaesConfig::for_genes(genes)
        };
        let cmaes = Cmaes::new(config, vec![GeneBounds::new(-5.0, 5.0); genes]).unwrap();
        let mut state = cmaes.initial_state();
        cmaes
            .run(&mut state, &f, &pool(threads), &|| false, |_, _| {
                ControlFlow::Continue(())
            })
            .unwrap();
        state
    }

    #[test]
    fn the_defaults_follow_the_tutorial() {
        assert_eq!(default_population(16), 12);
        assert_eq!(default_population(2), 6);
        assert_eq!(default_population(1), 4);
        let s = Strategy::new(16, 12, 6);
        assert!((s.weights.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(s.weights.windows(2).all(|w| w[0] > w[1]));
        // μ_eff of λ = 12, μ = 6 is about 3.73 (tutorial: μ_eff ≈ λ/4).
        assert!((s.mu_eff - 3.729).abs() < 0.01, "{}", s.mu_eff);
        assert!(s.c_1 + s.c_mu <= 1.0);
        assert!((s.chi_n - 3.938).abs() < 0.01, "{}", s.chi_n);
    }

    #[test]
    fn a_ten_dimensional_sphere_converges_with_a_shrinking_step() {
        // 1 + 150 · 10 = 1501 evaluations; the optimum (1, …, 1) is off
        // centre. A random search of the same budget in [-5, 5]¹⁰ does not
        // get below 1 (its best distance² is about 25).
        for seed in 0..4 {
            let state = solve(sphere, 10, 150, seed, 2);
            let best = state.outcome().unwrap().best_fitness;
            assert!(best > -1e-6, "seed {seed}: {best}");
            assert!(state.sigma < 1e-2, "seed {seed}: sigma {}", state.sigma);
        }
    }

    #[test]
    fn rosenbrock_in_four_dimensions_reaches_its_curved_valley_floor() {
        // The curved valley: 1 + 400 · 8 evaluations to reach the optimum
        // (1, 1, 1, 1) from the centre of [-5, 5]⁴ within 0.1 per gene.
        for seed in 0..4 {
            let state = solve(rosenbrock, 4, 400, seed, 2);
            let best = state.outcome().unwrap().best_fitness;
            assert!(best > -1e-3, "seed {seed}: {best}");
            let genome = state.outcome().unwrap().best_genome;
            assert!(genome.iter().all(|x| (x - 1.0).abs() < 0.1), "{genome:?}");
        }
    }

    #[test]
    fn runs_are_bit_identical_on_one_and_three_threads_and_differ_by_seed() {
        let one = serde_json::to_string(&solve(rosenbrock, 5, 30, 9, 1)).unwrap();
        let three = serde_json::to_string(&solve(rosenbrock, 5, 30, 9, 3)).unwrap();
        assert_eq!(one, three);
        let other = serde_json::to_string(&solve(rosenbrock, 5, 30, 10, 3)).unwrap();
        assert_ne!(one, other);
    }

    #[test]
    fn every_evaluated_genome_is_inside_the_bounds_even_with_the_optimum_outside() {
        // The optimum (1, …, 1) lies outside [-5, -3]: the search presses
        // on the bound, and the penalty keeps the mean near the box.
        let config = CmaesConfig {
            generations: 60,
            initial_sigma: 1.0,
            ..CmaesConfig::for_genes(3)
        };
        let cmaes = Cmaes::new(config, vec![GeneBounds::new(-5.0, -3.0); 3]).unwrap();
        let mut state = cmaes.initial_state();
        let seen = std::sync::Mutex::new(Vec::new());
        let f = |g: &[f64]| {
            seen.lock().unwrap().push(g.to_vec());
            sphere(g)
        };
        let outcome = cmaes
            .run(&mut state, &f, &pool(2), &|| false, |_, _| {
                ControlFlow::Continue(())
            })
            .unwrap();
        let seen = seen.into_inner().unwrap();
        assert_eq!(seen.len() as u64, outcome.evaluations);
        assert!(seen.iter().flatten().all(|x| (-5.0..=-3.0).contains(x)));
        assert!(
            outcome.best_genome.iter().all(|x| *x > -3.01),
            "{outcome:?}"
        );
        assert!(
            state.mean.iter().all(|m| (0.8..1.2).contains(m)),
            "{:?}",
            state.mean
        );
    }

    #[test]
    fn bad_settings_name_their_field() {
        let message = |edit: fn(&mut CmaesConfig)| {
            let mut config = CmaesConfig::for_genes(16);
            edit(&mut config);
            config.validate().unwrap_err().to_string()
        };
        assert_eq!(
            message(|c| c.population = 3),
            "population must be in 4..=512, got 3"
        );
        assert_eq!(message(|c| c.mu = Some(7)), "mu must be in 1..=6, got 7");
        assert_eq!(message(|c| c.mu = Some(0)), "mu must be in 1..=6, got 0");
        assert_eq!(
            message(|c| c.initial_sigma = 0.0),
            "initial_sigma must be in (0, 1], got 0"
        );
        assert_eq!(
            message(|c| c.initial_sigma = f64::NAN),
            "initial_sigma must be in (0, 1], got NaN"
        );
        assert_eq!(
            message(|c| c.generations = 0),
            "generations must be in 1..=1000, got 0"
        );
    }
}
