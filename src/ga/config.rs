//! [`GaConfig`]: the knobs of one GA run, their defaults and their limits.
//!
//! The limits are the service's documented limits too, so they live here as
//! constants rather than as literals inside [`GaConfig::validate`].

use std::ops::RangeInclusive;

use serde::{Deserialize, Serialize};

use super::GaError;

/// Allowed population sizes.
pub const POPULATION_LIMITS: RangeInclusive<usize> = 4..=512;
/// Allowed numbers of generations (generation 0 included).
pub const GENERATIONS_LIMITS: RangeInclusive<usize> = 1..=1000;
/// Allowed genome lengths (number of [`GeneBounds`](super::GeneBounds)).
pub const GENES_LIMITS: RangeInclusive<usize> = 1..=1024;
/// Allowed BLX-α spreads.
pub const BLX_ALPHA_LIMITS: RangeInclusive<f64> = 0.0..=1.0;
/// Allowed SBX distribution indices.
pub const SBX_ETA_LIMITS: RangeInclusive<f64> = 0.0..=100.0;
/// Allowed crossover and per-gene mutation probabilities.
pub const RATE_LIMITS: RangeInclusive<f64> = 0.0..=1.0;
/// Largest allowed `|lo|` or `|hi|` of a gene; it keeps every operator's
/// intermediate values finite.
pub const GENE_MAGNITUDE_LIMIT: f64 = 1e100;

/// The parameters of a GA run. Every field has a default, so `{}` is a valid
/// JSON configuration; unknown fields are rejected.
///
/// Call [`validate`](Self::validate) (or [`Ga::new`](super::Ga::new), which
/// does) before use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaConfig {
    /// Individuals per generation. Default 24, allowed 4..=512.
    pub population: usize,
    /// Generations to evaluate, the initial one (generation 0) included.
    /// Default 20, allowed 1..=1000.
    pub generations: usize,
    /// Seed of the run's only random number generator. Default 0.
    pub seed: u64,
    /// Contestants per tournament (drawn with replacement); 1 is uniform
    /// random selection. Default 3, allowed 1..=population.
    pub tournament_size: usize,
    /// The crossover operator. Default BLX-α with α = 0.5.
    pub crossover: Crossover,
    /// Probability that a pair of parents is crossed over rather than
    /// copied. Default 0.9, allowed [0, 1].
    pub crossover_rate: f64,
    /// Probability that each gene of a child is mutated. Default 0.1 (a
    /// fixed rate, independent of the genome length), allowed [0, 1].
    pub mutation_rate: f64,
    /// Standard deviation of a Gaussian mutation, as a fraction of the
    /// gene's range `hi - lo`. Default 0.1, allowed (0, 1].
    pub mutation_sigma: f64,
    /// Best individuals copied unchanged (and not re-evaluated) into the
    /// next generation. Default 2, allowed 0..population.
    pub elitism: usize,
}

impl Default for GaConfig {
    fn default() -> Self {
        Self {
            population: 24,
            generations: 20,
            seed: 0,
            tournament_size: 3,
            crossover: Crossover::default(),
            crossover_rate: 0.9,
            mutation_rate: 0.1,
            mutation_sigma: 0.1,
            elitism: 2,
        }
    }
}

/// How two parents make two children. In JSON: `{"kind": "blx", "alpha": 0.5}`
/// or `{"kind": "sbx", "eta": 15}`; the parameter may be omitted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Crossover {
    /// Blend crossover BLX-α (Eshelman & Schaffer 1993): each child gene is
    /// uniform on `[min - α·d, max + α·d]`, where `min`, `max` and `d` are
    /// the parents' two values and their distance. Allowed α in [0, 1],
    /// default 0.5.
    Blx {
        /// The spread α.
        #[serde(default = "default_blx_alpha")]
        alpha: f64,
    },
    /// Simulated binary crossover (Deb & Agrawal 1995), gene by gene, with
    /// distribution index η: larger η keeps children nearer their parents.
    /// Allowed η in [0, 100], default 15.
    Sbx {
        /// The distribution index η.
        #[serde(default = "default_sbx_eta")]
        eta: f64,
    },
}

impl Default for Crossover {
    fn default() -> Self {
        Self::Blx {
            alpha: default_blx_alpha(),
        }
    }
}

fn default_blx_alpha() -> f64 {
    0.5
}

fn default_sbx_eta() -> f64 {
    15.0
}

impl GaConfig {
    /// Checks every field against its limit; the error names the first
    /// offending field and its allowed range.
    pub fn validate(&self) -> Result<(), GaError> {
        check_count("population", self.population, POPULATION_LIMITS)?;
        check_count("generations", self.generations, GENERATIONS_LIMITS)?;
        check_count("tournament_size", self.tournament_size, 1..=self.population)?;
        match self.crossover {
            Crossover::Blx { alpha } => check_real("crossover.alpha", alpha, BLX_ALPHA_LIMITS)?,
            Crossover::Sbx { eta } => check_real("crossover.eta", eta, SBX_ETA_LIMITS)?,
        }
        check_real("crossover_rate", self.crossover_rate, RATE_LIMITS)?;
        check_real("mutation_rate", self.mutation_rate, RATE_LIMITS)?;
        if !(self.mutation_sigma > 0.0 && self.mutation_sigma <= 1.0) {
            return Err(GaError::invalid(
                "mutation_sigma",
                "in (0, 1]",
                self.mutation_sigma,
            ));
        }
        if self.elitism >= self.population {
            return Err(GaError::invalid(
                "elitism",
                format!("in 0..{} (less than population)", self.population),
                self.elitism,
            ));
        }
        Ok(())
    }
}

fn check_count(
    field: &'static str,
    value: usize,
    allowed: RangeInclusive<usize>,
) -> Result<(), GaError> {
    if allowed.contains(&value) {
        Ok(())
    } else {
        Err(GaError::invalid(
            field,
            format!("in {}..={}", allowed.start(), allowed.end()),
            value,
        ))
    }
}

/// Rejects NaN too: `contains` is false for it.
fn check_real(
    field: &'static str,
    value: f64,
    allowed: RangeInclusive<f64>,
) -> Result<(), GaError> {
    if allowed.contains(&value) {
        Ok(())
    } else {
        Err(GaError::invalid(
            field,
            format!("in [{}, {}]", allowed.start(), allowed.end()),
            value,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(edit: impl FnOnce(&mut GaConfig)) -> String {
        let mut config = GaConfig::default();
        edit(&mut config);
        config
            .validate()
            .expect_err("the edited config should be rejected")
            .to_string()
    }

    #[test]
    fn the_default_config_is_valid() {
        assert_eq!(GaConfig::default().validate(), Ok(()));
    }

    #[test]
    fn an_empty_json_object_is_the_default_config() {
        let config: GaConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(config, GaConfig::default());
    }

    #[test]
    fn unknown_fields_are_rejected_at_both_levels() {
        assert!(serde_json::from_str::<GaConfig>(r#"{"populaton": 10}"#).is_err());
        let nested = r#"{"crossover": {"kind": "sbx", "eta": 3, "alpha": 1}}"#;
        assert!(serde_json::from_str::<GaConfig>(nested).is_err());
    }

    #[test]
    fn crossover_parameters_default_when_omitted() {
        let config: GaConfig = serde_json::from_str(r#"{"crossover": {"kind": "sbx"}}"#).unwrap();
        assert_eq!(config.crossover, Crossover::Sbx { eta: 15.0 });
        let config: GaConfig = serde_json::from_str(r#"{"crossover": {"kind": "blx"}}"#).unwrap();
        assert_eq!(config.crossover, Crossover::Blx { alpha: 0.5 });
    }

    #[test]
    fn the_config_survives_a_json_round_trip() {
        let config = GaConfig {
            seed: u64::MAX,
            crossover: Crossover::Sbx { eta: 2.5 },
            ..GaConfig::default()
        };
        let text = serde_json::to_string(&config).unwrap();
        assert_eq!(serde_json::from_str::<GaConfig>(&text).unwrap(), config);
    }

    #[test]
    fn each_out_of_range_field_is_named_with_its_allowed_range() {
        let cases: Vec<(String, &str)> = vec![
            (
                error_of(|c| c.population = 3),
                "population must be in 4..=512, got 3",
            ),
            (
                error_of(|c| c.population = 513),
                "population must be in 4..=512, got 513",
            ),
            (
                error_of(|c| c.generations = 0),
                "generations must be in 1..=1000, got 0",
            ),
            (
                error_of(|c| c.generations = 1001),
                "generations must be in 1..=1000, got 1001",
            ),
            (
                error_of(|c| c.tournament_size = 0),
                "tournament_size must be in 1..=24, got 0",
            ),
            (
                error_of(|c| c.tournament_size = 25),
                "tournament_size must be in 1..=24, got 25",
            ),
            (
                error_of(|c| c.crossover = Crossover::Blx { alpha: 1.5 }),
                "crossover.alpha must be in [0, 1], got 1.5",
            ),
            (
                error_of(|c| c.crossover = Crossover::Sbx { eta: -1.0 }),
                "crossover.eta must be in [0, 100], got -1",
            ),
            (
                error_of(|c| c.crossover_rate = f64::NAN),
                "crossover_rate must be in [0, 1], got NaN",
            ),
            (
                error_of(|c| c.mutation_rate = 1.1),
                "mutation_rate must be in [0, 1], got 1.1",
            ),
            (
                error_of(|c| c.mutation_sigma = 0.0),
                "mutation_sigma must be in (0, 1], got 0",
            ),
            (
                error_of(|c| c.elitism = 24),
                "elitism must be in 0..24 (less than population), got 24",
            ),
        ];
        for (got, expected) in cases {
            assert_eq!(got, expected);
        }
    }
}
