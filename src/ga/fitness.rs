//! What the GA optimises ([`Fitness`]), how it is told to stop
//! ([`CancelFlag`]), and the parallel evaluation of one generation.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::ThreadPool;
use rayon::prelude::*;

/// The fitness recorded for an evaluation that returned NaN or ±∞: the
/// lowest finite `f64`, so such a genome loses every comparison with a
/// genome that evaluated to a finite value, and states stay finite (and so
/// exactly representable in JSON).
pub const INVALID_FITNESS: f64 = f64::MIN;

/// A function to maximise over genomes. Higher is better.
///
/// The contract that makes a run reproducible: `evaluate` must be a pure
/// function of `genome` (same genome, same bits), whatever thread it runs
/// on and in whatever order genomes are evaluated. Any randomness it needs
/// (noise, random worlds) must be seeded from the genome or fixed up front.
///
/// Closures `Fn(&[f64]) -> f64 + Sync` are fitness functions.
///
/// To abort a long evaluation when a run is cancelled, capture the same
/// [`CancelFlag`] and return early with any value: once the flag is seen
/// set, the generation is discarded, so that value is never used. A panic
/// in `evaluate` propagates out of [`Ga::step`](super::Ga::step) with the
/// state unchanged.
pub trait Fitness: Sync {
    /// The fitness of `genome`, whose genes are inside their bounds. A
    /// non-finite result is recorded as [`INVALID_FITNESS`].
    fn evaluate(&self, genome: &[f64]) -> f64;
}

impl<F> Fitness for F
where
    F: Fn(&[f64]) -> f64 + Sync,
{
    fn evaluate(&self, genome: &[f64]) -> f64 {
        self(genome)
    }
}

/// A cooperative cancellation signal, checked between generations and
/// before each evaluation. Once it reports `true` it must keep doing so for
/// the rest of the step.
///
/// Implemented by [`AtomicBool`] and by closures `Fn() -> bool + Sync`
/// (e.g. `&|| token.is_cancelled()`, or `&|| false` for never).
pub trait CancelFlag: Sync {
    /// Whether the run should stop.
    fn is_cancelled(&self) -> bool;
}

impl CancelFlag for AtomicBool {
    fn is_cancelled(&self) -> bool {
        self.load(Ordering::Acquire)
    }
}

impl<F> CancelFlag for F
where
    F: Fn() -> bool + Sync,
{
    fn is_cancelled(&self) -> bool {
        self()
    }
}

/// The fitness of every genome, in the order given (a non-finite value
/// recorded as [`INVALID_FITNESS`]), or `None` if the cancel flag was set at
/// any point (evaluations not yet started are skipped). What
/// [`Ga::step`](super::Ga::step) does between plan and reduce, for callers
/// that evaluate a plan's genomes in pieces.
///
/// Each genome is its own rayon task (`with_max_len(1)`), so slow and fast
/// evaluations balance across threads; `collect` keeps the input order.
pub fn evaluate_all<F, C>(
    genomes: &[Vec<f64>],
    fitness: &F,
    pool: &ThreadPool,
    cancel: &C,
) -> Option<Vec<f64>>
where
    F: Fitness + ?Sized,
    C: CancelFlag + ?Sized,
{
    let scores: Vec<Option<f64>> = pool.install(|| {
        genomes
            .par_iter()
            .with_max_len(1)
            .map(|genome| {
                (!cancel.is_cancelled()).then(|| finite_or_invalid(fitness.evaluate(genome)))
            })
            .collect()
    });
    if cancel.is_cancelled() {
        return None;
    }
    scores.into_iter().collect()
}

pub(crate) fn finite_or_invalid(score: f64) -> f64 {
    if score.is_finite() {
        score
    } else {
        INVALID_FITNESS
    }
}
