//! [`Draws`]: the GA's only source of randomness, a seeded ChaCha8 stream
//! whose whole state is a (seed, word position) pair.
//!
//! Nothing is cached between draws (Box–Muller's second normal is thrown
//! away), so [`RngPosition`] alone restores the stream exactly. The
//! transcendental functions come from `libm`, which gives the same bits on
//! every platform.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Where the random stream stands: the seed it was created from
/// (`ChaCha8Rng::seed_from_u64`, stream 0) and how many 32-bit words have
/// been consumed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RngPosition {
    pub(crate) seed: u64,
    pub(crate) word_pos: u128,
}

pub(crate) struct Draws {
    seed: u64,
    rng: ChaCha8Rng,
}

impl Draws {
    /// The stream at `position`.
    pub(crate) fn at(position: RngPosition) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(position.seed);
        rng.set_word_pos(position.word_pos);
        Self {
            seed: position.seed,
            rng,
        }
    }

    /// The start of the stream for `seed`.
    pub(crate) fn start(seed: u64) -> Self {
        Self::at(RngPosition { seed, word_pos: 0 })
    }

    /// Where the stream stands now; [`Draws::at`] continues from here.
    pub(crate) fn position(&self) -> RngPosition {
        RngPosition {
            seed: self.seed,
            word_pos: self.rng.get_word_pos(),
        }
    }

    /// Uniform on `[0, 1)`, on the 2^-53 grid (uses two words).
    pub(crate) fn unit(&mut self) -> f64 {
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        (self.rng.next_u64() >> 11) as f64 * SCALE
    }

    /// Uniform on `0..n` without bias (Lemire's multiply-and-reject).
    /// `n` must be positive.
    pub(crate) fn index_below(&mut self, n: usize) -> usize {
        let range = n as u64;
        let threshold = range.wrapping_neg() % range;
        loop {
            let product = u128::from(self.rng.next_u64()) * u128::from(range);
            if (product as u64) >= threshold {
                return (product >> 64) as usize;
            }
        }
    }

    /// A standard normal variate by Box–Muller (uses two `unit` draws; the
    /// sine partner is discarded so no state is carried between calls).
    pub(crate) fn standard_normal(&mut self) -> f64 {
        let radius_draw = 1.0 - self.unit(); // in (0, 1], so the log is finite
        let angle_draw = self.unit();
        (-2.0 * libm::log(radius_draw)).sqrt() * libm::cos(std::f64::consts::TAU * angle_draw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_restored_from_its_position_continues_identically() {
        let mut original = Draws::start(7);
        for _ in 0..13 {
            original.unit();
        }
        original.index_below(5);
        let mut restored = Draws::at(original.position());
        for _ in 0..100 {
            assert_eq!(original.unit().to_bits(), restored.unit().to_bits());
            assert_eq!(original.index_below(3), restored.index_below(3));
            assert_eq!(
                original.standard_normal().to_bits(),
                restored.standard_normal().to_bits()
            );
        }
    }

    #[test]
    fn indices_cover_the_whole_range_and_nothing_else() {
        let mut draws = Draws::start(1);
        let mut seen = [0usize; 5];
        for _ in 0..1000 {
            seen[draws.index_below(5)] += 1;
        }
        assert!(seen.iter().all(|&count| count > 100), "{seen:?}");
    }

    #[test]
    fn normal_variates_have_roughly_unit_spread() {
        let mut draws = Draws::start(2);
        let samples: Vec<f64> = (0..10_000).map(|_| draws.standard_normal()).collect();
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let variance =
            samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((variance - 1.0).abs() < 0.05, "variance {variance}");
    }
}
