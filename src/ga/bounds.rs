//! [`GeneBounds`]: the closed interval each gene lives in, and the reflection
//! that brings an operator's out-of-range value back inside it.

use serde::{Deserialize, Serialize};

use super::GaError;
use super::config::{GENE_MAGNITUDE_LIMIT, GENES_LIMITS};

/// The closed interval `[lo, hi]` of one gene. Valid bounds are finite, with
/// `lo < hi` and `|lo|, |hi| <= 1e100` ([`GENE_MAGNITUDE_LIMIT`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneBounds {
    /// The smallest allowed value.
    pub lo: f64,
    /// The largest allowed value.
    pub hi: f64,
}

impl GeneBounds {
    /// The interval `[lo, hi]`, not yet validated (see [`Ga::new`](super::Ga::new)).
    pub const fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }

    /// `hi - lo`; positive and finite for valid bounds.
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    /// Whether `value` is inside `[lo, hi]` (false for NaN).
    pub fn contains(&self, value: f64) -> bool {
        (self.lo..=self.hi).contains(&value)
    }

    /// Folds `value` back into `[lo, hi]` by mirroring it at the bound it
    /// crossed, repeatedly for excursions wider than the interval (a
    /// triangle wave of period `2 (hi - lo)`). Values already inside are
    /// returned bit for bit. A final clamp absorbs rounding at the bounds.
    pub(crate) fn reflect(&self, value: f64) -> f64 {
        if self.contains(value) {
            return value;
        }
        let width = self.width();
        let period = 2.0 * width;
        let phase = (value - self.lo).rem_euclid(period);
        let folded = if phase > width { period - phase } else { phase };
        (self.lo + folded).clamp(self.lo, self.hi)
    }
}

/// Checks the genome length and every interval.
pub(crate) fn validate_bounds(bounds: &[GeneBounds]) -> Result<(), GaError> {
    if !GENES_LIMITS.contains(&bounds.len()) {
        return Err(GaError::invalid(
            "bounds",
            format!(
                "a list of {}..={} genes",
                GENES_LIMITS.start(),
                GENES_LIMITS.end()
            ),
            format!("{} genes", bounds.len()),
        ));
    }
    for (index, gene) in bounds.iter().enumerate() {
        let within_magnitude = |x: f64| x.abs() <= GENE_MAGNITUDE_LIMIT;
        if !(within_magnitude(gene.lo) && within_magnitude(gene.hi) && gene.lo < gene.hi) {
            return Err(GaError::invalid(
                format!("bounds[{index}]"),
                format!("an interval lo < hi with |lo|, |hi| <= {GENE_MAGNITUDE_LIMIT:e}"),
                format!("[{}, {}]", gene.lo, gene.hi),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIT: GeneBounds = GeneBounds::new(0.0, 1.0);

    #[test]
    fn values_inside_the_bounds_are_left_untouched() {
        for value in [0.0, 0.25, 1.0, -0.0] {
            assert_eq!(UNIT.reflect(value).to_bits(), value.to_bits());
        }
    }

    #[test]
    fn values_outside_are_mirrored_at_the_crossed_bound() {
        assert_eq!(UNIT.reflect(-0.25), 0.25);
        assert_eq!(UNIT.reflect(1.25), 0.75);
        assert_eq!(UNIT.reflect(2.25), 0.25);
        assert_eq!(UNIT.reflect(-1.75), 0.25);
        let wide = GeneBounds::new(-2.0, 6.0);
        assert_eq!(wide.reflect(7.0), 5.0);
        assert_eq!(wide.reflect(-3.0), -1.0);
    }

    #[test]
    fn huge_excursions_still_land_inside() {
        let odd = GeneBounds::new(-0.3, 0.7000001);
        for value in [1e15, -1e15, 1e100, -3e99, 0.7000002, -0.30000001] {
            let folded = odd.reflect(value);
            assert!(odd.contains(folded), "{value} folded to {folded}");
        }
    }

    #[test]
    fn bounds_must_be_ordered_finite_and_moderate() {
        assert_eq!(validate_bounds(&[UNIT, GeneBounds::new(-5.0, 5.0)]), Ok(()));
        let message = |bounds: &[GeneBounds]| validate_bounds(bounds).unwrap_err().to_string();
        assert_eq!(
            message(&[]),
            "bounds must be a list of 1..=1024 genes, got 0 genes"
        );
        assert_eq!(
            message(&[UNIT, GeneBounds::new(1.0, 1.0)]),
            "bounds[1] must be an interval lo < hi with |lo|, |hi| <= 1e100, got [1, 1]"
        );
        assert!(message(&[GeneBounds::new(f64::NAN, 1.0)]).starts_with("bounds[0]"));
        assert!(message(&[GeneBounds::new(0.0, f64::INFINITY)]).starts_with("bounds[0]"));
        assert!(message(&[GeneBounds::new(0.0, 1e101)]).starts_with("bounds[0]"));
    }
}
