//! The navigator's tunable parameters as a bounded real vector, and back.
//!
//! The GA tunes membership-function and output parameters, not rules
//! (paper §2; ALGORITHM.md §9). [`GENES`] lists each tuned field with its
//! bounds; the bounds sit inside the parameters' own validation bounds and
//! are chosen so that the orderings the controller requires
//! (`speed_low ≤ speed_normal ≤ speed_high`, `steer_front_side ≤ steer_side`)
//! hold for every genome. `speed_normal` stays at the paper's 50 mm/s
//! (the paper's GA "set VN to 50 mm/s"), `obstacle_range` at its 0.30 m clip
//! and `max_turn_rate` at 60°/s; the enums (leave rule, grades, tie-break)
//! are not tuned.

use crate::geometry::deg;
use crate::nav::NavigatorParams;
use crate::validation::{ValidationErrors, Validator};

/// One tuned field: its path in the parameters, and its bounds.
#[derive(Debug, Clone, Copy)]
pub struct Gene {
    /// `fuzzy.steer_side`, …
    pub name: &'static str,
    /// Lower bound (inclusive).
    pub lo: f64,
    /// Upper bound (inclusive).
    pub hi: f64,
}

const fn gene(name: &'static str, lo: f64, hi: f64) -> Gene {
    Gene { name, lo, hi }
}

/// The genome layout, in order.
pub const GENES: [Gene; 16] = [
    gene("fuzzy.proximity_floor", 0.05, 0.14),
    gene("fuzzy.overlap_weight", 0.2, 0.8),
    gene("fuzzy.target_saturation", deg(45.0), deg(150.0)),
    gene("fuzzy.steer_front_side", deg(5.0), deg(45.0)),
    gene("fuzzy.steer_side", deg(45.0), deg(90.0)),
    gene("fuzzy.speed_low", 0.01, 0.05),
    gene("fuzzy.speed_high", 0.05, 0.15),
    gene("fuzzy.heading_time_constant", 0.4, 2.0),
    gene("switching.trigger_side_front", 0.2, 0.9),
    gene("switching.shift_rate", deg(10.0), deg(90.0)),
    gene("switching.bearing_front", deg(60.0), deg(120.0)),
    gene("switching.bearing_wall_front", deg(20.0), deg(70.0)),
    gene("switching.bearing_lost", deg(20.0), deg(70.0)),
    gene("switching.bearing_close", deg(10.0), deg(60.0)),
    gene("switching.leave_tolerance", deg(5.0), deg(30.0)),
    gene("switching.min_episode_time", 0.0, 5.0),
];

fn fields(p: &mut NavigatorParams) -> [&mut f64; 16] {
    let (f, s) = (&mut p.fuzzy, &mut p.switching);
    [
        &mut f.proximity_floor,
        &mut f.overlap_weight,
        &mut f.target_saturation,
        &mut f.steer_front_side,
        &mut f.steer_side,
        &mut f.speed_low,
        &mut f.speed_high,
        &mut f.heading_time_constant,
        &mut s.trigger_side_front,
        &mut s.shift_rate,
        &mut s.bearing_front,
        &mut s.bearing_wall_front,
        &mut s.bearing_lost,
        &mut s.bearing_close,
        &mut s.leave_tolerance,
        &mut s.min_episode_time,
    ]
}

/// The genome of `params`. Rejects (does not clamp) a tuned field outside its
/// gene's bounds; the pointer is the field's path (`/fuzzy/steer_side`).
pub fn to_genome(params: &NavigatorParams) -> Result<Vec<f64>, ValidationErrors> {
    let mut p = *params;
    let values: Vec<f64> = fields(&mut p).into_iter().map(|x| *x).collect();
    let mut v = Validator::new();
    for (g, x) in GENES.iter().zip(&values) {
        v.in_range(
            *x,
            g.lo,
            g.hi,
            &format!("/{}", g.name.replace('.', "/")),
            g.name,
        );
    }
    v.finish()?;
    Ok(values)
}

/// Parameters from a genome, with every untuned field taken from `base`.
/// Rejects a genome of the wrong length or with a gene outside its bounds.
pub fn from_genome(
    genome: &[f64],
    base: &NavigatorParams,
) -> Result<NavigatorParams, ValidationErrors> {
    if genome.len() != GENES.len() {
        return Err(ValidationErrors::one(
            "",
            format!("a genome has {} genes, got {}", GENES.len(), genome.len()),
        ));
    }
    let mut v = Validator::new();
    for (i, (g, x)) in GENES.iter().zip(genome).enumerate() {
        v.in_range(*x, g.lo, g.hi, &format!("/{i}"), g.name);
    }
    v.finish()?;
    let mut p = *base;
    for (field, x) in fields(&mut p).into_iter().zip(genome) {
        *field = *x;
    }
    let mut check = Validator::new();
    p.validate(&mut check);
    check.finish()?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_round_trip_through_a_genome() {
        let p = NavigatorParams::default();
        let g = to_genome(&p).unwrap();
        assert_eq!(from_genome(&g, &p).unwrap(), p);
    }

    #[test]
    fn every_corner_of_the_genome_box_is_a_valid_navigator() {
        let base = NavigatorParams::default();
        for corner in [0.0, 1.0] {
            let g: Vec<f64> = GENES
                .iter()
                .map(|g| g.lo + corner * (g.hi - g.lo))
                .collect();
            let p = from_genome(&g, &base).unwrap();
            assert_eq!(to_genome(&p).unwrap(), g);
        }
    }

    #[test]
    fn parameters_outside_the_genes_bounds_are_rejected_not_clamped() {
        let mut p = NavigatorParams::default();
        p.fuzzy.speed_high = 0.5;
        let e = to_genome(&p).unwrap_err();
        assert_eq!(e.first().pointer, "/fuzzy/speed_high");
        let mut g = to_genome(&NavigatorParams::default()).unwrap();
        g[3] = -1.0;
        assert_eq!(
            from_genome(&g, &NavigatorParams::default())
                .unwrap_err()
                .first()
                .pointer,
            "/3"
        );
    }
}
