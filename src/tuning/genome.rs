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
//!
//! [`GeneSet::Extended`] (`"genes": "extended"`, off by default) adds two
//! more genes after those 16: the sonar clip `obstacle_range`
//! (0.30–0.80 m: the paper's clip up to where a post 0.5 m off the robot's
//! swept disc is seen) and `max_turn_rate` (30–100°/s, the robot's own limit),
//! the levers BARN's side-contact failures point at (docs/MAPS.md).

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

/// The genes [`GeneSet::Extended`] adds after [`GENES`].
pub const EXTRA_GENES: [Gene; 2] = [
    gene("fuzzy.obstacle_range", 0.30, 0.80),
    gene("fuzzy.max_turn_rate", deg(30.0), deg(100.0)),
];

/// [`GENES`] followed by [`EXTRA_GENES`].
pub const EXTENDED_GENES: [Gene; 18] = {
    let mut all = [GENES[0]; 18];
    let mut i = 0;
    while i < 18 {
        all[i] = if i < 16 {
            GENES[i]
        } else {
            EXTRA_GENES[i - 16]
        };
        i += 1;
    }
    all
};

/// Which fields a tuning run tunes.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum GeneSet {
    /// The 16 genes of [`GENES`] (the default).
    #[default]
    Paper,
    /// [`GENES`] and [`EXTRA_GENES`]: also the sonar clip and the turn-rate limit.
    Extended,
}

impl GeneSet {
    /// The genes, in genome order.
    pub fn genes(self) -> &'static [Gene] {
        match self {
            Self::Paper => &GENES,
            Self::Extended => &EXTENDED_GENES,
        }
    }

    /// Whether this is the default set (left out of stored settings).
    pub fn is_paper(&self) -> bool {
        *self == Self::Paper
    }

    /// `"paper"` or `"extended"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Extended => "extended",
        }
    }
}

impl std::str::FromStr for GeneSet {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "paper" => Ok(Self::Paper),
            "extended" => Ok(Self::Extended),
            other => Err(format!("unknown gene set {other:?}: paper or extended")),
        }
    }
}

fn fields(p: &mut NavigatorParams) -> [&mut f64; 18] {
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
        &mut f.obstacle_range,
        &mut f.max_turn_rate,
    ]
}

/// The genome of `params`. Rejects (does not clamp) a tuned field outside its
/// gene's bounds; the pointer is the field's path (`/fuzzy/steer_side`).
pub fn to_genome(params: &NavigatorParams) -> Result<Vec<f64>, ValidationErrors> {
    to_genome_of(params, GeneSet::Paper)
}

/// [`to_genome`] over the genes of `set`.
pub fn to_genome_of(params: &NavigatorParams, set: GeneSet) -> Result<Vec<f64>, ValidationErrors> {
    let genes = set.genes();
    let mut p = *params;
    let values: Vec<f64> = fields(&mut p)
        .into_iter()
        .take(genes.len())
        .map(|x| *x)
        .collect();
    let mut v = Validator::new();
    for (g, x) in genes.iter().zip(&values) {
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

/// Whether `base` can start a run over the genes of `set`: valid itself,
/// its genes inside their bounds (they are the first individual), and its
/// untuned fields keeping every genome valid. Of those only `speed_normal`
/// could break one: the bounds keep `speed_low ≤ speed_normal ≤
/// speed_high` only for a `speed_normal` between the largest `speed_low`
/// and the smallest `speed_high` (the paper's 0.05 m/s). Pointers are
/// relative to the parameters (`/fuzzy/speed_normal`).
pub fn check_base(base: &NavigatorParams, set: GeneSet) -> Result<(), ValidationErrors> {
    let mut v = Validator::new();
    base.validate(&mut v);
    let bound = |name: &str| set.genes().iter().find(|g| g.name == name).copied();
    if let (Some(low), Some(high)) = (bound("fuzzy.speed_low"), bound("fuzzy.speed_high")) {
        v.in_range(
            base.fuzzy.speed_normal,
            low.hi,
            high.lo,
            "/fuzzy/speed_normal",
            "speed_normal (between speed_low's and speed_high's genes)",
        );
    }
    v.finish()?;
    to_genome_of(base, set).map(|_| ())
}

/// Parameters from a genome, with every untuned field taken from `base`.
/// Rejects a genome of the wrong length or with a gene outside its bounds.
pub fn from_genome(
    genome: &[f64],
    base: &NavigatorParams,
) -> Result<NavigatorParams, ValidationErrors> {
    from_genome_of(genome, base, GeneSet::Paper)
}

/// [`from_genome`] over the genes of `set`.
pub fn from_genome_of(
    genome: &[f64],
    base: &NavigatorParams,
    set: GeneSet,
) -> Result<NavigatorParams, ValidationErrors> {
    let genes = set.genes();
    if genome.len() != genes.len() {
        return Err(ValidationErrors::one(
            "",
            format!("a genome has {} genes, got {}", genes.len(), genome.len()),
        ));
    }
    let mut v = Validator::new();
    for (i, (g, x)) in genes.iter().zip(genome).enumerate() {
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
    fn every_shipped_tuned_controller_lies_in_the_extended_genes_bounds() {
        for t in crate::nav::tuned::all() {
            let g = to_genome_of(&t.params, GeneSet::Extended)
                .unwrap_or_else(|e| panic!("{}: {e}", t.id));
            assert_eq!(g.len(), EXTENDED_GENES.len(), "{}", t.id);
        }
    }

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
    fn the_extended_set_adds_the_clip_and_the_turn_rate_after_the_sixteen() {
        let p = NavigatorParams::default();
        let g = to_genome_of(&p, GeneSet::Extended).unwrap();
        assert_eq!(g.len(), 18);
        assert_eq!(g[..16], to_genome(&p).unwrap()[..]);
        assert_eq!(g[16], p.fuzzy.obstacle_range);
        assert_eq!(g[17], p.fuzzy.max_turn_rate);
        let names: Vec<&str> = EXTENDED_GENES.iter().map(|g| g.name).collect();
        assert_eq!(names[16..], ["fuzzy.obstacle_range", "fuzzy.max_turn_rate"]);
        let mut wide = g.clone();
        wide[16] = 0.8;
        wide[17] = deg(100.0);
        let q = from_genome_of(&wide, &p, GeneSet::Extended).unwrap();
        assert_eq!(
            (q.fuzzy.obstacle_range, q.fuzzy.max_turn_rate),
            (0.8, deg(100.0))
        );
        // A paper genome is refused by the extended set and vice versa.
        assert!(from_genome_of(&g[..16], &p, GeneSet::Extended).is_err());
        assert!(from_genome(&g, &p).is_err());
        for corner in [0.0, 1.0] {
            let c: Vec<f64> = EXTENDED_GENES
                .iter()
                .map(|g| g.lo + corner * (g.hi - g.lo))
                .collect();
            from_genome_of(&c, &p, GeneSet::Extended).unwrap();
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
