//! Fitness of a navigator over a set of scenarios × noise seeds.
//!
//! Higher is better, everywhere (the GA, the CLI, the API). Each episode
//! scores:
//!
//! - **reached the goal**: `1000 − min(900, time_s/10 + path_length_m + total_turn_rad/2)` —
//!   always in [100, 1000], so any success beats any failure, and among
//!   successes faster, shorter, straighter is better;
//! - **failed**: `−1000` for a collision, `−500` for a stall, limit cycle or
//!   timeout, plus up to `+100` for the fraction of the start–goal distance
//!   covered (`100·(1 − final/initial distance)`, at least 0), so that a GA
//!   starting from a population of failures still has a gradient.
//!
//! The fitness is the mean score over all episodes. It is a pure function of
//! the genome: the scenarios, seeds and step limit are fixed up front.

use super::genome::from_genome;
use crate::ga::Fitness;
use crate::nav::{GeneticFuzzy, NavigatorParams};
use crate::scenario::Scenario;
use crate::sim::{EpisodeReport, Outcome};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The score of one episode (see the module docs).
pub fn episode_score(report: &EpisodeReport, initial_distance: f64) -> f64 {
    let m = &report.metrics;
    match report.outcome {
        Some(Outcome::ReachedGoal) => {
            1000.0 - (m.time_s / 10.0 + m.path_length_m + m.total_turn_rad / 2.0).min(900.0)
        }
        other => {
            let base = if other == Some(Outcome::Collision) {
                -1000.0
            } else {
                -500.0
            };
            let covered = if initial_distance > 0.0 {
                (1.0 - m.final_goal_distance_m / initial_distance).max(0.0)
            } else {
                0.0
            };
            base + 100.0 * covered
        }
    }
}

/// Navigation fitness over fixed scenarios and seeds.
pub struct NavigationFitness {
    scenarios: Vec<Scenario>,
    seeds: Vec<u64>,
    max_steps: u64,
    base: NavigatorParams,
    planner: crate::plan::PlannerSpec,
    cancel: Option<std::sync::Arc<AtomicBool>>,
    /// Control cycles simulated by every evaluation so far (a count the
    /// caller may read; it does not affect any score).
    steps: AtomicU64,
}

impl NavigationFitness {
    /// A fitness over `scenarios` × `seeds`, each episode capped at `max_steps`;
    /// untuned parameters come from `base`.
    pub fn new(
        scenarios: Vec<Scenario>,
        seeds: Vec<u64>,
        max_steps: u64,
        base: NavigatorParams,
    ) -> Self {
        NavigationFitness {
            scenarios,
            seeds,
            max_steps,
            base,
            planner: crate::plan::PlannerSpec::None,
            cancel: None,
            steps: AtomicU64::new(0),
        }
    }

    /// Runs every episode under `planner` (default none).
    pub fn with_planner(mut self, planner: crate::plan::PlannerSpec) -> Self {
        self.planner = planner;
        self
    }

    /// Makes evaluations return early once `flag` is set (the GA then
    /// discards the generation, so the early value is never used).
    pub fn with_cancel(mut self, flag: std::sync::Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Episodes per evaluation.
    pub fn episodes_per_evaluation(&self) -> usize {
        self.scenarios.len() * self.seeds.len()
    }

    /// Mean score of `params` (also used to score the defaults for reports).
    pub fn score_params(&self, params: &NavigatorParams) -> f64 {
        let mut total = 0.0;
        let mut n = 0usize;
        for scenario in &self.scenarios {
            let d0 = (scenario.goal - scenario.start.position()).norm();
            for &seed in &self.seeds {
                if self
                    .cancel
                    .as_ref()
                    .is_some_and(|c| c.load(Ordering::Relaxed))
                {
                    return f64::MIN;
                }
                let mut controller = GeneticFuzzy::new(*params);
                let report = crate::sim::run_planned_episode(
                    scenario,
                    &mut controller,
                    &self.planner,
                    seed,
                    self.max_steps,
                    &mut (),
                );
                self.steps
                    .fetch_add(report.metrics.steps, Ordering::Relaxed);
                total += episode_score(&report, d0);
                n += 1;
            }
        }
        if n == 0 { 0.0 } else { total / n as f64 }
    }

    /// Control cycles simulated by this fitness's episodes so far (for the
    /// service's metrics; evaluations cut short by a cancel count the steps
    /// they did).
    pub fn steps_simulated(&self) -> u64 {
        self.steps.load(Ordering::Relaxed)
    }

    /// The base parameters.
    pub fn base(&self) -> &NavigatorParams {
        &self.base
    }
}

impl Fitness for NavigationFitness {
    fn evaluate(&self, genome: &[f64]) -> f64 {
        match from_genome(genome, &self.base) {
            Ok(p) => self.score_params(&p),
            Err(_) => f64::MIN, // unreachable: the GA keeps genes inside the bounds
        }
    }
}
