//! CMA-ES's public contract, the GA's (`tests/ga.rs`) for a second
//! optimiser: bit-for-bit reproducible across thread counts, JSON round
//! trips, resumption after any generation, cancellation, and plan + chunks
//! in any order + reduce; and, through [`Tuner`], a real navigation tuning
//! run that gives the same bits on one and two threads.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use culdesac::ga::{Cmaes, CmaesConfig, CmaesState, GeneBounds, StepError};
use culdesac::tuning::{Algorithm, Tuner, Tuning, TuningConfig};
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

/// Many local optima, so runs branch a lot: a sensitive determinism probe.
fn rastrigin(genome: &[f64]) -> f64 {
    let terms: f64 = genome
        .iter()
        .map(|x| x * x - 10.0 * (std::f64::consts::TAU * x).cos())
        .sum();
    -(10.0 * genome.len() as f64 + terms)
}

fn config(seed: u64, generations: usize) -> CmaesConfig {
    CmaesConfig {
        generations,
        seed,
        ..CmaesConfig::for_genes(5)
    }
}

fn cmaes(config: CmaesConfig) -> Cmaes {
    Cmaes::new(config, vec![GeneBounds::new(-5.12, 5.12); 5]).expect("valid CMA-ES")
}

fn json(state: &CmaesState) -> String {
    serde_json::to_string(state).expect("serialise the state")
}

fn from_json(text: &str) -> CmaesState {
    serde_json::from_str(text).expect("deserialise the state")
}

fn finish(cmaes: &Cmaes, mut state: CmaesState, threads: usize) -> String {
    cmaes
        .run(&mut state, &rastrigin, &pool(threads), &never, |_, _| {
            ControlFlow::Continue(())
        })
        .expect("the run completes");
    json(&state)
}

#[test]
fn one_thread_and_four_threads_give_bit_identical_runs() {
    let c = cmaes(config(42, 25));
    assert_eq!(
        finish(&c, c.initial_state(), 1),
        finish(&c, c.initial_state(), 4)
    );
}

#[test]
fn resuming_from_the_json_state_after_any_generation_equals_the_uninterrupted_run() {
    let settings = config(9, 12);
    let c = cmaes(settings.clone());
    let start = c
        .initial_state_at(&[1.0, -2.0, 0.5, 3.0, -4.0])
        .expect("a mean inside the bounds");
    let mut saved = vec![json(&start)];
    let mut state = start.clone();
    c.run(&mut state, &rastrigin, &pool(4), &never, |stats, state| {
        assert_eq!(stats.sigma, state.history()[stats.generation].sigma);
        saved.push(json(state));
        ControlFlow::Continue(())
    })
    .unwrap();
    let uninterrupted = json(&state);
    assert_eq!(saved.len(), 13);
    let settings_text = serde_json::to_string(&settings).unwrap();
    for (generation, text) in saved.iter().enumerate() {
        // A resuming worker rebuilds everything from text.
        let resumer = cmaes(serde_json::from_str(&settings_text).unwrap());
        let resumed = from_json(text);
        assert_eq!(resumed.generation(), generation);
        assert_eq!(json(&resumed), *text, "the JSON round trip is exact");
        assert_eq!(
            finish(&resumer, resumed, 1 + generation % 3),
            uninterrupted,
            "resumed after generation {generation}"
        );
    }
}

#[test]
fn cancelling_inside_a_generation_leaves_the_state_untouched_and_resumable() {
    let c = cmaes(config(5, 8));
    let uninterrupted = finish(&c, c.initial_state(), 1);
    let mut state = c.initial_state();
    for _ in 0..3 {
        c.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    }
    let before = json(&state);
    let cancel = AtomicBool::new(false);
    let calls = AtomicUsize::new(0);
    let cancelling = |genome: &[f64]| {
        if calls.fetch_add(1, Ordering::SeqCst) == 2 {
            cancel.store(true, Ordering::SeqCst);
        }
        rastrigin(genome)
    };
    let result = c.step(&mut state, &cancelling, &pool(1), &cancel);
    assert_eq!(result.unwrap_err(), StepError::Cancelled);
    assert_eq!(calls.load(Ordering::SeqCst), 3, "later evaluations skipped");
    assert_eq!(
        json(&state),
        before,
        "the cancelled generation was discarded"
    );
    assert_eq!(finish(&c, from_json(&before), 2), uninterrupted);
}

#[test]
fn plan_and_reduce_with_chunks_evaluated_in_any_order_equal_step() {
    let c = cmaes(config(3, 6));
    let mut stepped = c.initial_state();
    let mut pieced = c.initial_state();
    while !c.is_finished(&stepped) {
        c.step(&mut stepped, &rastrigin, &pool(2), &never).unwrap();
        let plan = c.plan(&pieced).unwrap();
        assert_eq!(c.plan(&pieced).unwrap(), plan, "planning is pure");
        let genomes = plan.genomes();
        let mut scores = vec![f64::NAN; genomes.len()];
        // Chunks of 2, last chunk first.
        let starts: Vec<usize> = (0..genomes.len()).step_by(2).collect();
        for &start in starts.iter().rev() {
            let end = (start + 2).min(genomes.len());
            let part =
                culdesac::ga::evaluate(&genomes[start..end], &rastrigin, &pool(1), &never).unwrap();
            scores[start..end].copy_from_slice(&part);
        }
        c.reduce(&mut pieced, plan, &scores).unwrap();
        assert_eq!(json(&pieced), json(&stepped));
    }
}

#[test]
fn generation_zero_evaluates_the_mean_first_then_lambda_samples() {
    let c = cmaes(config(1, 3));
    let mean = [0.5, 0.5, -0.5, 2.0, -5.12];
    let mut state = c.initial_state_at(&mean).unwrap();
    let plan = c.plan(&state).unwrap();
    assert_eq!(plan.genomes().len(), 1 + c.config().population);
    let first = &plan.genomes()[0];
    for (got, want) in first.iter().zip(&mean) {
        assert!((got - want).abs() < 1e-12, "{first:?}");
    }
    let stats = c.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    assert_eq!(stats.evaluations, 1 + c.config().population as u64);
    assert_eq!(stats.sigma, Some(c.config().initial_sigma));
    let stats = c.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    assert_eq!(stats.evaluations, 1 + 2 * c.config().population as u64);
}

#[test]
fn a_state_of_another_seed_or_shape_is_refused() {
    let c = cmaes(config(1, 4));
    let mut state = c.initial_state();
    c.step(&mut state, &rastrigin, &pool(1), &never).unwrap();
    let other_seed = cmaes(config(2, 4));
    assert!(matches!(
        other_seed.plan(&state),
        Err(StepError::InvalidState(_))
    ));
    let three_genes = Cmaes::new(config(1, 4), vec![GeneBounds::new(0.0, 1.0); 3]).unwrap();
    assert!(three_genes.check_state(&state).is_err());
    let mut value: serde_json::Value = serde_json::from_str(&json(&state)).unwrap();
    value["covariance"][0][1] = serde_json::json!(0.5);
    let asymmetric: CmaesState = serde_json::from_value(value).unwrap();
    assert!(c.check_state(&asymmetric).is_err());
}

/// A real navigation tuning through [`Tuner`]: CMA-ES on the U world, one
/// and two threads, the same bits; the GA's state cannot be passed off as
/// CMA-ES's.
#[test]
fn a_cmaes_navigation_tuning_is_the_same_on_one_and_two_threads() {
    let config = TuningConfig {
        algorithm: Algorithm::Cmaes,
        population: 4,
        generations: 2,
        seed: 3,
        max_steps: Some(3000),
        episode_seeds: Some(vec![1]),
        ..TuningConfig::default()
    };
    let scenarios = || vec![culdesac::builtin::builtin("u").unwrap().build().unwrap()];
    let run = |threads: usize| {
        let tuning = Tuning::new(scenarios(), &config).unwrap();
        let mut state = tuning.initial_state();
        let outcome = tuning
            .tuner
            .run(
                &mut state,
                &tuning.fitness,
                &pool(threads),
                &never,
                |_, _| ControlFlow::Continue(()),
            )
            .unwrap();
        assert_eq!(outcome.evaluations, 1 + 2 * 4);
        let defaults = tuning.fitness.score_params(tuning.fitness.base());
        assert!(outcome.best_fitness >= defaults, "never below the defaults");
        serde_json::to_string(&state).unwrap()
    };
    assert_eq!(run(1), run(2));

    let ga = Tuning::new(
        scenarios(),
        &TuningConfig {
            algorithm: Algorithm::Ga,
            ..config.clone()
        },
    )
    .unwrap();
    let cmaes = Tuning::new(scenarios(), &config).unwrap();
    assert!(matches!(cmaes.tuner, Tuner::Cmaes(_)));
    let ga_state = serde_json::to_value(ga.initial_state()).unwrap();
    assert!(cmaes.tuner.state_from_json(ga_state).is_err());
}
