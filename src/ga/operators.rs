//! The variation and selection operators. Each one takes its randomness from
//! the [`Draws`] it is handed and returns genomes inside their bounds.

use super::bounds::GeneBounds;
use super::random::Draws;

/// Tournament selection: draws `size` contestants uniformly with
/// replacement and returns the index of the fittest; a tie goes to the
/// contestant drawn first.
pub(crate) fn tournament(fitness: &[f64], size: usize, draws: &mut Draws) -> usize {
    let mut winner = draws.index_below(fitness.len());
    for _ in 1..size {
        let contestant = draws.index_below(fitness.len());
        if fitness[contestant] > fitness[winner] {
            winner = contestant;
        }
    }
    winner
}

/// BLX-α: each child gene is uniform on `[min - α·d, max + α·d]` (two
/// draws per gene, first child's first), then reflected into bounds.
pub(crate) fn blx_alpha(
    first: &[f64],
    second: &[f64],
    alpha: f64,
    bounds: &[GeneBounds],
    draws: &mut Draws,
) -> [Vec<f64>; 2] {
    let mut children = [
        Vec::with_capacity(first.len()),
        Vec::with_capacity(first.len()),
    ];
    for ((&a, &b), gene) in first.iter().zip(second).zip(bounds) {
        let spread = alpha * (a - b).abs();
        let low = a.min(b) - spread;
        let span = (a - b).abs() + 2.0 * spread;
        for child in &mut children {
            child.push(gene.reflect(low + draws.unit() * span));
        }
    }
    children
}

/// SBX with distribution index `eta`: for every gene one draw `u` gives the
/// spread factor β = (2u)^(1/(η+1)) if u ≤ ½, else (1 / (2(1−u)))^(1/(η+1));
/// the children are `½((1±β)a + (1∓β)b)`, reflected into bounds.
pub(crate) fn sbx(
    first: &[f64],
    second: &[f64],
    eta: f64,
    bounds: &[GeneBounds],
    draws: &mut Draws,
) -> [Vec<f64>; 2] {
    let exponent = 1.0 / (eta + 1.0);
    let mut children = [
        Vec::with_capacity(first.len()),
        Vec::with_capacity(first.len()),
    ];
    for ((&a, &b), gene) in first.iter().zip(second).zip(bounds) {
        let u = draws.unit();
        let beta = if u <= 0.5 {
            libm::pow(2.0 * u, exponent)
        } else {
            libm::pow(1.0 / (2.0 * (1.0 - u)), exponent)
        };
        let mean = 0.5 * (a + b);
        let half_gap = 0.5 * beta * (a - b);
        children[0].push(gene.reflect(mean + half_gap));
        children[1].push(gene.reflect(mean - half_gap));
    }
    children
}

/// Gaussian mutation: each gene, with probability `rate` (one draw per
/// gene), gets `N(0, (sigma·(hi − lo))²)` added (two more draws), then is
/// reflected into bounds.
pub(crate) fn gaussian_mutation(
    genome: &mut [f64],
    rate: f64,
    sigma: f64,
    bounds: &[GeneBounds],
    draws: &mut Draws,
) {
    for (value, gene) in genome.iter_mut().zip(bounds) {
        if draws.unit() < rate {
            let step = sigma * gene.width() * draws.standard_normal();
            *value = gene.reflect(*value + step);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> Vec<GeneBounds> {
        vec![
            GeneBounds::new(0.0, 1.0),
            GeneBounds::new(-5.0, 5.0),
            GeneBounds::new(1e-9, 2e-9),
            GeneBounds::new(-1e100, 1e100),
        ]
    }

    /// Parents at the corners and edges, where operators overshoot most.
    fn edge_parents(bounds: &[GeneBounds], draws: &mut Draws) -> (Vec<f64>, Vec<f64>) {
        let pick = |gene: &GeneBounds, draws: &mut Draws| match draws.index_below(3) {
            0 => gene.lo,
            1 => gene.hi,
            _ => gene.lo + draws.unit() * gene.width(),
        };
        let first = bounds.iter().map(|g| pick(g, draws)).collect();
        let second = bounds.iter().map(|g| pick(g, draws)).collect();
        (first, second)
    }

    fn assert_inside(genome: &[f64], bounds: &[GeneBounds]) {
        for (value, gene) in genome.iter().zip(bounds) {
            assert!(gene.contains(*value), "{value} outside {gene:?}");
        }
    }

    #[test]
    fn crossover_and_mutation_keep_every_gene_inside_its_bounds() {
        let bounds = bounds();
        let mut draws = Draws::start(3);
        for _ in 0..5000 {
            let (a, b) = edge_parents(&bounds, &mut draws);
            let blx = blx_alpha(&a, &b, 1.0, &bounds, &mut draws);
            let sbx = sbx(&a, &b, 0.0, &bounds, &mut draws);
            for mut child in blx.into_iter().chain(sbx) {
                assert_inside(&child, &bounds);
                gaussian_mutation(&mut child, 1.0, 1.0, &bounds, &mut draws);
                assert_inside(&child, &bounds);
            }
        }
    }

    #[test]
    fn crossover_of_identical_parents_returns_them() {
        let bounds = bounds();
        let mut draws = Draws::start(4);
        let parent = vec![0.5, 2.0, 1.5e-9, 3.0];
        for child in blx_alpha(&parent, &parent, 0.5, &bounds, &mut draws)
            .into_iter()
            .chain(sbx(&parent, &parent, 15.0, &bounds, &mut draws))
        {
            assert_eq!(child, parent);
        }
    }

    #[test]
    fn sbx_children_are_symmetric_about_the_parents_midpoint() {
        let bounds = vec![GeneBounds::new(-100.0, 100.0); 3];
        let mut draws = Draws::start(5);
        let (a, b) = (vec![1.0, -2.0, 0.5], vec![3.0, 2.0, 0.25]);
        let [c, d] = sbx(&a, &b, 15.0, &bounds, &mut draws);
        for i in 0..3 {
            assert!(((c[i] + d[i]) - (a[i] + b[i])).abs() < 1e-12);
        }
    }

    #[test]
    fn zero_rate_mutation_changes_nothing() {
        let bounds = bounds();
        let mut draws = Draws::start(6);
        let mut genome = vec![0.5, 2.0, 1.5e-9, 3.0];
        gaussian_mutation(&mut genome, 0.0, 0.5, &bounds, &mut draws);
        assert_eq!(genome, vec![0.5, 2.0, 1.5e-9, 3.0]);
    }

    #[test]
    fn tournaments_prefer_the_fitter_and_size_one_is_uniform() {
        let fitness = [0.0, 3.0, 1.0, 2.0];
        let mut draws = Draws::start(7);
        let mut wins = [0usize; 4];
        for _ in 0..4000 {
            wins[tournament(&fitness, 3, &mut draws)] += 1;
        }
        assert!(wins[1] > wins[3] && wins[3] > wins[2] && wins[2] > wins[0]);
        let mut uniform = [0usize; 4];
        for _ in 0..4000 {
            uniform[tournament(&fitness, 1, &mut draws)] += 1;
        }
        assert!(uniform.iter().all(|&count| count > 800), "{uniform:?}");
    }
}
