//! The GA's public contract: it optimises, stays in bounds, keeps its elite,
//! and is bit-for-bit reproducible across thread counts, JSON round trips,
//! resumption after any generation, and cancellation.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use culdesac::ga::{
    Crossover, Ga, GaConfig, GaError, GaState, GeneBounds, INVALID_FITNESS, StepError,
};
use rayon::ThreadPool;

fn pool(threads: usize) -> ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("build a rayon pool")
}

fn never() -> bool {
    false
}

fn sphere(genome: &[f64]) -> f64 {
    -genome.iter().map(|x| x * x).sum::<f64>()
}

/// Many local optima, so runs branch a lot: a sensitive determinism probe.
fn rastrigin(genome: &[f64]) -> f64 {
    let terms: f64 = genome
        .iter()
        .map(|x| x * x - 10.0 * (std::f64::consts::TAU * x).cos())
        .sum();
    -(10.0 * genome.len() as f64 + terms)
}

fn rastrigin_ga(config: GaConfig) -> Ga {
    Ga::new(config, vec![GeneBounds::new(-5.12, 5.12); 5]).expect("valid GA")
}

fn small_config(seed: u64) -> GaConfig {
    GaConfig {
        population: 12,
        generations: 8,
        seed,
        ..GaConfig::default()
    }
}

fn json(state: &GaState) -> String {
    serde_json::to_string(state).expect("serialise the state")
}

fn from_json(text: &str) -> GaState {
    serde_json::from_str(text).expect("deserialise the state")
}

/// Runs `state` to the end and returns the final state's JSON.
fn finish(ga: &Ga, mut state: GaState, threads: usize) -> String {
    ga.run(&mut state, &rastrigin, &pool(threads), &never, |_, _| {
        ControlFlow::Continue(())
    })
    .expect("the run completes");
    json(&state)
}

#[test]
fn a_five_dimensional_sphere_is_solved_far_better_than_random_search_would() {
    // Calibrated on 300 seeds: the worst GA result was 0.018 (BLX, 40
    // generations) and 0.044 (SBX, 60 generations). A random search with the
    // same budget (882 / 1322 samples) gets below 0.05 / 0.1 with
    // probability about 2e-5 / 4e-4.
    let cases = [
        (Crossover::Blx { alpha: 0.5 }, 40, 0.05),
        (Crossover::Sbx { eta: 15.0 }, 60, 0.1),
    ];
    let pool = pool(4);
    for (crossover, generations, tolerance) in cases {
        for seed in 0..4 {
            let config = GaConfig {
                generations,
                seed,
                crossover,
                ..GaConfig::default()
            };
            let ga = Ga::new(config, vec![GeneBounds::new(-5.12, 5.12); 5]).unwrap();
            let mut state = ga.initial_state();
            let outcome = ga
                .run(&mut state, &sphere, &pool, &never, |_, _| {
                    ControlFlow::Continue(())
                })
                .unwrap();
            assert!(
                -outcome.best_fitness < tolerance,
                "{crossover:?} seed {seed}: sum of squares {}",
                -outcome.best_fitness
            );
        }
    }
}

#[test]
fn with_elitism_the_best_fitness_never_decreases_and_stays_in_the_population() {
    for crossover in [Crossover::Blx { alpha: 0.5 }, Crossover::Sbx { eta: 2.0 }] {
        let ga = rastrigin_ga(GaConfig {
            generations: 30,
            elitism: 1,
            crossover,
            ..GaConfig::default()
        });
        let mut state = ga.initial_state();
        let mut previous_best = f64::MIN;
        ga.run(&mut state, &rastrigin, &pool(2), &never, |stats, state| {
            assert!(stats.best_fitness >= previous_best);
            assert!(state.fitness().contains(&stats.best_fitness));
            previous_best = stats.best_fitness;
            ControlFlow::Continue(())
        })
        .unwrap();
    }
}

#[test]
fn one_thread_and_four_threads_give_bit_identical_runs() {
    for crossover in [Crossover::Blx { alpha: 0.5 }, Crossover::Sbx { eta: 15.0 }] {
        let ga = rastrigin_ga(GaConfig {
            generations: 15,
            seed: 42,
            crossover,
            ..GaConfig::default()
        });
        let single = finish(&ga, ga.initial_state(), 1);
        let parallel = finish(&ga, ga.initial_state(), 4);
        assert_eq!(single, parallel);
    }
}

#[test]
fn resuming_from_the_json_state_after_any_generation_equals_the_uninterrupted_run() {
    let config = GaConfig {
        generations: 12,
        seed: 9,
        ..GaConfig::default()
    };
    let ga = rastrigin_ga(config.clone());
    let mut saved = vec![json(&ga.initial_state())];
    let mut state = ga.initial_state();
    ga.run(&mut state, &rastrigin, &pool(4), &never, |_, state| {
        saved.push(json(state));
        ControlFlow::Continue(())
    })
    .unwrap();
    let uninterrupted = json(&state);
    assert_eq!(saved.len(), 13);

    // A resuming worker rebuilds everything from text: config and state.
    let config_text = serde_json::to_string(&config).unwrap();
    for (generation, text) in saved.iter().enumerate() {
        let config: GaConfig = serde_json::from_str(&config_text).unwrap();
        let resumer = rastrigin_ga(config);
        let resumed = from_json(text);
        assert_eq!(resumed.generation(), generation);
        let threads = 1 + generation % 4;
        assert_eq!(
            finish(&resumer, resumed, threads),
            uninterrupted,
            "resumed after generation {generation}"
        );
    }
}

#[test]
fn cancelling_inside_a_generation_skips_the_remaining_evaluations_and_leaves_a_resumable_state() {
    let ga = rastrigin_ga(GaConfig {
        seed: 5,
        ..small_config(5)
    });
    let uninterrupted = finish(&ga, ga.initial_state(), 1);

    let mut state = ga.initial_state();
    for _ in 0..3 {
        ga.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    }
    let before = json(&state);

    let cancel = AtomicBool::new(false);
    let calls = AtomicUsize::new(0);
    let cancelling_fitness = |genome: &[f64]| {
        if calls.fetch_add(1, Ordering::SeqCst) == 3 {
            cancel.store(true, Ordering::SeqCst);
        }
        rastrigin(genome)
    };
    let result = ga.step(&mut state, &cancelling_fitness, &pool(1), &cancel);
    assert_eq!(result.unwrap_err(), StepError::Cancelled);
    assert_eq!(
        calls.load(Ordering::SeqCst),
        4,
        "later evaluations were skipped"
    );
    assert_eq!(
        json(&state),
        before,
        "the cancelled generation was discarded"
    );

    let resumed = from_json(&json(&state));
    assert_eq!(finish(&ga, resumed, 4), uninterrupted);
}

#[test]
fn a_cancel_flag_set_before_a_run_evaluates_nothing() {
    let ga = rastrigin_ga(small_config(1));
    let mut state = ga.initial_state();
    let calls = AtomicUsize::new(0);
    let counting = |genome: &[f64]| {
        calls.fetch_add(1, Ordering::SeqCst);
        rastrigin(genome)
    };
    let cancelled = AtomicBool::new(true);
    let result = ga.run(&mut state, &counting, &pool(4), &cancelled, |_, _| {
        ControlFlow::Continue(())
    });
    assert_eq!(result.unwrap_err(), StepError::Cancelled);
    assert_eq!(calls.load(Ordering::SeqCst), 0);
    assert_eq!(state, ga.initial_state());
}

#[test]
fn the_progress_callback_can_stop_at_a_safe_point_and_the_run_resumes_identically() {
    let ga = rastrigin_ga(small_config(3));
    let uninterrupted = finish(&ga, ga.initial_state(), 2);
    let mut state = ga.initial_state();
    let result = ga.run(&mut state, &rastrigin, &pool(2), &never, |stats, _| {
        if stats.generation == 4 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    assert_eq!(result.unwrap_err(), StepError::Stopped);
    assert_eq!(state.generation(), 5);
    assert_eq!(finish(&ga, state, 3), uninterrupted);
}

#[test]
fn a_stop_requested_after_the_last_generation_still_returns_the_outcome() {
    let ga = rastrigin_ga(GaConfig {
        generations: 3,
        ..small_config(3)
    });
    let mut state = ga.initial_state();
    let outcome = ga
        .run(&mut state, &rastrigin, &pool(1), &never, |_, _| {
            ControlFlow::Break(())
        })
        .unwrap_err();
    assert_eq!(outcome, StepError::Stopped);
    assert_eq!(state.generation(), 1);
    let outcome = ga
        .run(&mut state, &rastrigin, &pool(1), &never, |stats, _| {
            if stats.generation == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .expect("a break on the final generation is not a stop");
    assert_eq!(outcome.generations, 3);
}

#[test]
fn the_state_survives_a_json_round_trip_exactly() {
    let ga = rastrigin_ga(GaConfig {
        seed: u64::MAX,
        ..small_config(0)
    });
    let mut state = ga.initial_state();
    for _ in 0..4 {
        ga.step(&mut state, &rastrigin, &pool(2), &never).unwrap();
    }
    let text = json(&state);
    assert_eq!(from_json(&text), state);
    assert_eq!(json(&from_json(&text)), text);
    let through_value: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        serde_json::from_value::<GaState>(through_value).unwrap(),
        state
    );
}

#[test]
fn a_finished_run_continued_with_more_generations_equals_a_longer_run() {
    let short = rastrigin_ga(small_config(8));
    let long = rastrigin_ga(GaConfig {
        generations: 14,
        ..small_config(8)
    });
    let short_end = from_json(&finish(&short, short.initial_state(), 2));
    assert_eq!(
        finish(&long, short_end, 2),
        finish(&long, long.initial_state(), 2)
    );
}

#[test]
fn every_evaluated_genome_is_inside_its_bounds() {
    let bounds = vec![
        GeneBounds::new(0.0, 1.0),
        GeneBounds::new(-3.0, -2.0),
        GeneBounds::new(1e-6, 2e-6),
        GeneBounds::new(-1e6, 1e6),
    ];
    let escaped = AtomicBool::new(false);
    let checking = |genome: &[f64]| {
        if !genome.iter().zip(&bounds).all(|(x, b)| b.contains(*x)) {
            escaped.store(true, Ordering::SeqCst);
        }
        // Pushes the population against the upper bounds.
        genome
            .iter()
            .zip(&bounds)
            .map(|(x, b)| (x - b.lo) / b.width())
            .sum()
    };
    for crossover in [Crossover::Blx { alpha: 1.0 }, Crossover::Sbx { eta: 0.0 }] {
        let config = GaConfig {
            generations: 25,
            crossover,
            crossover_rate: 1.0,
            mutation_rate: 1.0,
            mutation_sigma: 1.0,
            ..GaConfig::default()
        };
        let ga = Ga::new(config, bounds.clone()).unwrap();
        let mut state = ga.initial_state();
        ga.run(&mut state, &checking, &pool(4), &never, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap();
    }
    assert!(!escaped.load(Ordering::SeqCst));
}

#[test]
fn non_finite_fitness_values_are_recorded_as_the_worst_fitness() {
    let ga = rastrigin_ga(small_config(4));
    let troublesome = |genome: &[f64]| match genome[0] {
        x if x < -2.0 => f64::NAN,
        x if x > 2.0 => f64::INFINITY,
        _ => rastrigin(genome),
    };
    let mut state = ga.initial_state();
    ga.step(&mut state, &troublesome, &pool(2), &never).unwrap();
    for (genome, &score) in state.population().iter().zip(state.fitness()) {
        if genome[0].abs() > 2.0 {
            assert_eq!(score, INVALID_FITNESS);
        } else {
            assert!(score > INVALID_FITNESS);
        }
    }
    assert!(state.fitness().contains(&INVALID_FITNESS));
    let text = json(&state);
    assert_eq!(from_json(&text), state);
    let outcome = ga
        .run(&mut state, &troublesome, &pool(2), &never, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap();
    assert!(outcome.best_genome[0].abs() <= 2.0);
}

#[test]
fn evaluations_are_counted_and_elites_are_not_re_evaluated() {
    let ga = rastrigin_ga(small_config(6)); // population 12, elitism 2, 8 generations
    let calls = AtomicUsize::new(0);
    let counting = |genome: &[f64]| {
        calls.fetch_add(1, Ordering::SeqCst);
        rastrigin(genome)
    };
    let mut state = ga.initial_state();
    let outcome = ga
        .run(&mut state, &counting, &pool(3), &never, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap();
    let expected = 12 + 7 * 10;
    assert_eq!(calls.load(Ordering::SeqCst), expected);
    assert_eq!(outcome.evaluations, expected as u64);
    assert_eq!(outcome.generations, 8);
    assert_eq!(state.history().len(), 8);
}

#[test]
fn a_seed_genome_starts_the_population_so_tuning_never_ends_worse_than_it() {
    let ga = rastrigin_ga(small_config(2));
    let defaults = vec![0.0; 5]; // the global optimum, fitness 0
    let state = ga
        .initial_state_with(std::slice::from_ref(&defaults))
        .unwrap();
    assert_eq!(state.population()[0], defaults);
    assert_eq!(
        state.population()[1..],
        ga.initial_state().population()[..11]
    );
    let outcome = finish(&ga, state, 2);
    let end = from_json(&outcome);
    assert_eq!(end.best().unwrap().best_fitness, 0.0);
    assert_eq!(end.best().unwrap().generation, 0);
}

#[test]
fn seed_genomes_of_the_wrong_shape_or_outside_the_bounds_are_rejected() {
    let ga = rastrigin_ga(small_config(2));
    let message = |seeds: &[Vec<f64>]| ga.initial_state_with(seeds).unwrap_err().to_string();
    assert_eq!(
        message(&[vec![0.0; 5], vec![0.0; 4]]),
        "seed_genomes[1] must be a genome of 5 genes, got 4 genes"
    );
    assert_eq!(
        message(&[vec![0.0, 0.0, 6.0, 0.0, 0.0]]),
        "seed_genomes[0][2] must be in [-5.12, 5.12], got 6"
    );
    assert_eq!(
        message(&vec![vec![0.0; 5]; 13]),
        "seed_genomes must be at most population = 12 genomes, got 13 genomes"
    );
    assert!(message(&[vec![f64::NAN; 5]]).starts_with("seed_genomes[0][0]"));
}

#[test]
fn a_state_from_a_different_ga_is_refused() {
    let ga = rastrigin_ga(small_config(1));
    let mut state = ga.initial_state();
    ga.step(&mut state, &rastrigin, &pool(1), &never).unwrap();

    let other_seed = rastrigin_ga(small_config(2));
    let other_population = rastrigin_ga(GaConfig {
        population: 16,
        ..small_config(1)
    });
    let other_bounds = Ga::new(small_config(1), vec![GeneBounds::new(-1.0, 1.0); 5]).unwrap();
    let other_length = Ga::new(small_config(1), vec![GeneBounds::new(-5.12, 5.12); 4]).unwrap();
    for other in [other_seed, other_population, other_bounds, other_length] {
        assert!(matches!(other.check_state(&state), Err(GaError::State(_))));
        let mut copy = state.clone();
        let result = other.step(&mut copy, &rastrigin, &pool(1), &never);
        assert!(matches!(result, Err(StepError::InvalidState(_))));
        assert_eq!(copy, state);
    }
    assert_eq!(
        rastrigin_ga(small_config(2))
            .check_state(&state)
            .unwrap_err()
            .to_string(),
        "the state cannot be continued by this GA: it was seeded with 1, this GA with 2"
    );
}

#[test]
fn a_tampered_state_is_refused() {
    let ga = rastrigin_ga(small_config(1));
    let mut state = ga.initial_state();
    ga.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    let text = json(&state);
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["fitness"].as_array_mut().unwrap().pop();
    let short_fitness: GaState = serde_json::from_value(value).unwrap();
    assert!(matches!(
        ga.check_state(&short_fitness),
        Err(GaError::State(_))
    ));
    let unknown_field = text.replacen('{', r#"{"extra":1,"#, 1);
    assert!(serde_json::from_str::<GaState>(&unknown_field).is_err());
}

#[test]
fn stepping_a_finished_state_is_refused_but_running_it_returns_its_outcome() {
    let ga = rastrigin_ga(GaConfig {
        generations: 2,
        ..small_config(1)
    });
    let mut state = ga.initial_state();
    let first = ga
        .run(&mut state, &rastrigin, &pool(1), &never, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap();
    assert!(ga.is_finished(&state));
    let result = ga.step(&mut state, &rastrigin, &pool(1), &never);
    assert_eq!(result.unwrap_err(), StepError::Finished);
    let again = ga
        .run(&mut state, &rastrigin, &pool(1), &never, |_, _| {
            unreachable!("no generation is left to report")
        })
        .unwrap();
    assert_eq!(again, first);
}

#[test]
fn different_seeds_give_different_runs() {
    let a = rastrigin_ga(small_config(1));
    let b = rastrigin_ga(small_config(2));
    assert_ne!(
        finish(&a, a.initial_state(), 2),
        finish(&b, b.initial_state(), 2)
    );
}

/// Pins the exact stream of draws and arithmetic: a change in operator
/// order, RNG use or rounding shows up here even if it is still
/// deterministic. (The sphere uses only IEEE arithmetic, so the numbers are
/// the same on every platform.) Regenerate only for an intended change.
#[test]
fn a_fixed_seed_reproduces_the_recorded_golden_run() {
    let golden = [
        (Crossover::Blx { alpha: 0.5 }, 0xbfda6af804fc3358_u64, 1450),
        (Crossover::Sbx { eta: 15.0 }, 0xbff0d06affaff488_u64, 1230),
    ];
    for (crossover, best_fitness_bits, word_pos) in golden {
        let config = GaConfig {
            seed: 2024,
            crossover,
            ..small_config(0)
        };
        let ga = Ga::new(config, vec![GeneBounds::new(-5.12, 5.12); 3]).unwrap();
        let mut state = ga.initial_state();
        let outcome = ga
            .run(&mut state, &sphere, &pool(3), &never, |_, _| {
                ControlFlow::Continue(())
            })
            .unwrap();
        assert_eq!(
            outcome.best_fitness.to_bits(),
            best_fitness_bits,
            "{crossover:?}"
        );
        let saved = serde_json::to_value(&state).unwrap();
        assert_eq!(saved["rng"]["word_pos"], word_pos, "{crossover:?}");
    }
}

/// A permutation of `0..n` from a small deterministic generator (no RNG
/// crate needed): chunks of a plan "arriving" in an arbitrary order.
fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for i in (1..n).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        order.swap(i, (x % (i as u64 + 1)) as usize);
    }
    order
}

#[test]
fn plan_and_reduce_with_chunks_evaluated_in_any_order_equal_step() {
    for (seed, chunk) in [(1u64, 1usize), (2, 3), (3, 5), (4, 64)] {
        let ga = rastrigin_ga(GaConfig {
            crossover: if seed % 2 == 0 {
                Crossover::Sbx { eta: 15.0 }
            } else {
                Crossover::Blx { alpha: 0.5 }
            },
            ..small_config(seed)
        });
        let mut stepped = ga.initial_state();
        let mut pieced = ga.initial_state();
        while !ga.is_finished(&stepped) {
            ga.step(&mut stepped, &rastrigin, &pool(2), &never)
                .expect("step");
            let plan = ga.plan(&pieced).expect("plan");
            assert_eq!(plan.generation(), pieced.generation());
            assert_eq!(
                ga.plan(&pieced).expect("plan again"),
                plan,
                "planning is pure"
            );
            // Evaluate in chunks, the chunks in a shuffled order, each on
            // its own pool, and put the scores back by index.
            let genomes = plan.genomes();
            let chunks: Vec<_> = (0..genomes.len()).step_by(chunk).collect();
            let mut scores = vec![f64::NAN; genomes.len()];
            for i in shuffled(chunks.len(), seed + pieced.generation() as u64) {
                let start = chunks[i];
                let end = (start + chunk).min(genomes.len());
                let part =
                    culdesac::ga::evaluate(&genomes[start..end], &rastrigin, &pool(1), &never)
                        .expect("not cancelled");
                scores[start..end].copy_from_slice(&part);
            }
            ga.reduce(&mut pieced, plan, &scores).expect("reduce");
            assert_eq!(json(&pieced), json(&stepped), "seed {seed}, chunk {chunk}");
        }
    }
}

#[test]
fn reduce_refuses_a_plan_of_another_generation_or_the_wrong_number_of_scores() {
    let ga = rastrigin_ga(small_config(9));
    let mut state = ga.initial_state();
    let plan = ga.plan(&state).expect("plan");
    let n = plan.genomes().len();
    let before = json(&state);
    assert!(matches!(
        ga.reduce(&mut state, plan.clone(), &vec![0.0; n - 1]),
        Err(StepError::InvalidState(_))
    ));
    assert_eq!(json(&state), before, "a refused reduce changes nothing");
    ga.reduce(&mut state, plan.clone(), &vec![0.0; n])
        .expect("reduce");
    assert!(matches!(
        ga.reduce(&mut state, plan, &vec![0.0; n]),
        Err(StepError::InvalidState(_))
    ));
    assert_eq!(state.generation(), 1);
}
