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
//! With a [`NearContact`] penalty (off by default), every episode also loses
//! `weight · max(0, 1 − min_clearance / clearance)`: nothing for a run that
//! never came nearer than `clearance` to a wall, the whole `weight` for one
//! that touched. `weight` is at most 400, so a success (≥ 100 − 400) still
//! beats any failure (≤ −400).
//!
//! The fitness is the mean score over all episodes. It is a pure function of
//! the genome: the scenarios, seeds and step limit are fixed up front.

use super::genome::{GeneSet, from_genome_of};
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

/// Largest [`NearContact::weight`]: a success must still beat any failure.
pub const MAX_NEAR_CONTACT_WEIGHT: f64 = 400.0;
/// Largest [`NearContact::clearance`], metres.
pub const MAX_NEAR_CONTACT_CLEARANCE: f64 = 0.5;

/// A penalty on near-contacts (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NearContact {
    /// Clearance (body to nearest wall) below which the penalty starts, metres, in (0, 0.5].
    #[schema(exclusive_minimum = 0.0, maximum = 0.5)]
    pub clearance: f64,
    /// The penalty of a run that touched, in [0, 400].
    #[schema(minimum = 0.0, maximum = 400.0)]
    pub weight: f64,
}

impl NearContact {
    /// The penalty of an episode whose least clearance was `min_clearance`.
    pub fn penalty(&self, min_clearance: f64) -> f64 {
        let c = if min_clearance.is_finite() {
            min_clearance.max(0.0)
        } else {
            self.clearance
        };
        self.weight * (1.0 - c / self.clearance).max(0.0)
    }

    /// Checks both bounds (pointers under `at`).
    pub fn validate(&self, v: &mut crate::validation::Validator, at: &str) {
        v.check(
            self.clearance > 0.0 && self.clearance <= MAX_NEAR_CONTACT_CLEARANCE,
            format!("{at}/clearance"),
            format!(
                "clearance must be in (0, {MAX_NEAR_CONTACT_CLEARANCE}] m, got {}",
                self.clearance
            ),
        );
        v.check(
            (0.0..=MAX_NEAR_CONTACT_WEIGHT).contains(&self.weight),
            format!("{at}/weight"),
            format!(
                "weight must be between 0 and {MAX_NEAR_CONTACT_WEIGHT}, got {}",
                self.weight
            ),
        );
    }
}

/// Navigation fitness over fixed scenarios and seeds.
pub struct NavigationFitness {
    scenarios: Vec<Scenario>,
    seeds: Vec<u64>,
    max_steps: u64,
    base: NavigatorParams,
    planner: crate::plan::PlannerSpec,
    genes: GeneSet,
    near_contact: Option<NearContact>,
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
            genes: GeneSet::Paper,
            near_contact: None,
            cancel: None,
            steps: AtomicU64::new(0),
        }
    }

    /// Runs every episode under `planner` (default none).
    pub fn with_planner(mut self, planner: crate::plan::PlannerSpec) -> Self {
        self.planner = planner;
        self
    }

    /// Reads genomes as the genes of `set` (default [`GeneSet::Paper`]).
    pub fn with_genes(mut self, set: GeneSet) -> Self {
        self.genes = set;
        self
    }

    /// The gene set genomes are read with.
    pub fn genes(&self) -> GeneSet {
        self.genes
    }

    /// Adds a near-contact penalty to every episode's score (default none).
    pub fn with_near_contact(mut self, near_contact: Option<NearContact>) -> Self {
        self.near_contact = near_contact;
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
                if let Some(nc) = &self.near_contact {
                    total -= nc.penalty(report.metrics.min_clearance_m);
                }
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
        match from_genome_of(genome, &self.base, self.genes) {
            Ok(p) => self.score_params(&p),
            Err(_) => f64::MIN, // unreachable: the GA keeps genes inside the bounds
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_near_contact_penalty_grows_from_nothing_at_the_clearance_to_the_weight_at_contact() {
        let nc = NearContact {
            clearance: 0.1,
            weight: 200.0,
        };
        assert_eq!(nc.penalty(0.1), 0.0);
        assert_eq!(nc.penalty(0.3), 0.0);
        assert_eq!(nc.penalty(f64::INFINITY), 0.0);
        assert_eq!(nc.penalty(0.0), 200.0);
        assert!((nc.penalty(0.05) - 100.0).abs() < 1e-12);
    }

    #[test]
    fn near_contact_bounds_are_enforced_with_pointers() {
        let mut v = crate::validation::Validator::new();
        NearContact {
            clearance: 0.0,
            weight: 401.0,
        }
        .validate(&mut v, "/near_contact");
        let e = v.finish().unwrap_err();
        let pointers: Vec<&str> = e.0.iter().map(|f| f.pointer.as_str()).collect();
        assert_eq!(
            pointers,
            ["/near_contact/clearance", "/near_contact/weight"]
        );
    }

    #[test]
    fn the_fitness_is_the_mean_over_scenarios_and_seeds_of_each_score_less_its_penalty() {
        // 2 scenarios × 2 seeds, each score and penalty worked out from the
        // module docs' formulas (not with `episode_score` or `penalty`).
        let scenarios: Vec<Scenario> = ["u", "corner"]
            .iter()
            .map(|n| crate::builtin::builtin(n).unwrap().build().unwrap())
            .collect();
        let seeds = vec![1, 2];
        let params = NavigatorParams::default();
        let nc = NearContact {
            clearance: 0.2,
            weight: 300.0,
        };
        let (mut scores, mut penalties) = (Vec::new(), Vec::new());
        for scenario in &scenarios {
            for &seed in &seeds {
                let report = crate::sim::run_planned_episode(
                    scenario,
                    &mut GeneticFuzzy::new(params),
                    &crate::plan::PlannerSpec::None,
                    seed,
                    15_000,
                    &mut (),
                );
                let m = &report.metrics;
                assert_eq!(
                    report.outcome,
                    Some(Outcome::ReachedGoal),
                    "{:?}",
                    scenario.name
                );
                let cost = m.time_s / 10.0 + m.path_length_m + m.total_turn_rad / 2.0;
                assert!(cost < 900.0, "the cap is not reached: {cost}");
                scores.push(1000.0 - cost);
                let touched = 1.0 - m.min_clearance_m.max(0.0) / 0.2;
                penalties.push(300.0 * touched.max(0.0));
            }
        }
        assert!(scores[0] != scores[2], "the two scenarios score apart");
        assert!(penalties.iter().any(|&p| p > 0.0), "{penalties:?}");
        let plain = NavigationFitness::new(scenarios.clone(), seeds.clone(), 15_000, params);
        let penalised =
            NavigationFitness::new(scenarios, seeds, 15_000, params).with_near_contact(Some(nc));
        let mean = |v: Vec<f64>| v.iter().sum::<f64>() / 4.0;
        let expected_plain = mean(scores.clone());
        let expected = mean(scores.iter().zip(&penalties).map(|(s, p)| s - p).collect());
        assert!((plain.score_params(&params) - expected_plain).abs() < 1e-9);
        assert!((penalised.score_params(&params) - expected).abs() < 1e-9);
        assert_eq!(plain.episodes_per_evaluation(), 4);
    }
}
