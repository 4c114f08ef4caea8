//! Episode evaluations per second during tuning, on one core and on all
//! cores: one GA generation's worth of fitness evaluations (population 8,
//! the default genome mutated deterministically) over a small training set.
//!
//! `cargo bench --bench tuning`; the figures are recorded in docs/TUNING.md.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use culdesac::ga::Fitness;
use culdesac::nav::NavigatorParams;
use culdesac::tuning::{GENES, NavigationFitness, to_genome};

fn training_set() -> Vec<culdesac::scenario::Scenario> {
    ["u", "corner", "snail", "trap-0", "trap-1"]
        .iter()
        .map(|n| {
            culdesac::builtin::builtin(n)
                .expect("built-in")
                .build()
                .expect("valid")
        })
        .collect()
}

fn genomes() -> Vec<Vec<f64>> {
    let base = to_genome(&NavigatorParams::default()).expect("defaults are a genome");
    (0..8)
        .map(|k| {
            base.iter()
                .zip(GENES.iter())
                .enumerate()
                .map(|(i, (x, g))| {
                    let shift = (((k * 7 + i * 3) % 11) as f64 / 10.0 - 0.5) * 0.2 * (g.hi - g.lo);
                    (x + shift).clamp(g.lo, g.hi)
                })
                .collect()
        })
        .collect()
}

fn evaluations(c: &mut Criterion) {
    let fitness =
        NavigationFitness::new(training_set(), vec![1], 15_000, NavigatorParams::default());
    let genomes = genomes();
    let episodes = (genomes.len() * fitness.episodes_per_evaluation()) as u64;
    let mut group = c.benchmark_group("tuning_generation");
    group.sample_size(10);
    group.throughput(Throughput::Elements(episodes));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for threads in [1, cores] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        group.bench_function(format!("episodes_{threads}_threads"), |b| {
            b.iter(|| {
                pool.install(|| {
                    use rayon::prelude::*;
                    genomes.par_iter().map(|g| fitness.evaluate(g)).sum::<f64>()
                })
            })
        });
        if cores == 1 {
            break;
        }
    }
    group.finish();
}

criterion_group!(benches, evaluations);
criterion_main!(benches);
