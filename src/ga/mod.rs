//! A generic real-coded genetic algorithm: it maximises a [`Fitness`] over
//! genomes `&[f64]` whose genes each live in a closed interval
//! ([`GeneBounds`]).
//!
//! # Why it exists
//!
//! The navigator's membership functions and output constants are tuned by a
//! GA (the paper's §2). Tuning runs are long, run as service jobs, and must
//! be reproducible: the same configuration gives the same answer on any
//! thread count, after any number of interruptions. This module supplies
//! exactly that and **knows nothing about robots**; mapping a genome to
//! navigator parameters and scoring it are the caller's business.
//!
//! # A run, generation by generation
//!
//! [`Ga::initial_state`] draws the initial population uniformly inside the
//! bounds ([`Ga::initial_state_with`] puts given genomes first, e.g. the
//! current defaults). Nothing is evaluated yet: the state is "before
//! generation 0". Each [`Ga::step`] then completes one generation:
//!
//! * **generation 0** evaluates the initial population;
//! * **generation g ≥ 1** builds a new population from generation g−1:
//!   - *elitism*: the `elitism` fittest individuals are copied unchanged,
//!     with their fitness (they are not re-evaluated);
//!   - *selection*: each pair of parents comes from two tournaments of
//!     `tournament_size` contestants drawn with replacement (ties go to the
//!     contestant drawn first);
//!   - *crossover*, with probability `crossover_rate` (else the children
//!     are copies of the parents): BLX-α (each child gene uniform on
//!     `[min − α·d, max + α·d]`) or SBX with distribution index η
//!     ([`Crossover`]);
//!   - *mutation*: each gene, with probability `mutation_rate`, gets
//!     Gaussian noise of standard deviation `mutation_sigma · (hi − lo)`;
//!   - the children are evaluated.
//!
//! `config.generations` counts generation 0, so a run evaluates
//! `population + (generations − 1) · (population − elitism)` genomes.
//! [`GaState::generation`] is the number of completed generations.
//!
//! **Bounds** are kept by *reflection*: a value beyond a bound is mirrored
//! back inside (folding repeatedly for excursions wider than the interval),
//! after crossover and after mutation. Unlike clamping, this does not pile
//! children up on the bounds; a bound is still reachable exactly.
//!
//! **Fitness**: higher is better, everywhere. A non-finite fitness (NaN,
//! ±∞) is recorded as [`INVALID_FITNESS`] (= `f64::MIN`), so it loses to
//! every finite value and the state stays finite.
//!
//! **Diversity** ([`GenerationStats::diversity`]) is the mean over genes of
//! the population standard deviation of the gene divided by its range: 0
//! for a converged population, about 0.29 for a uniform random one.
//!
//! # A generation in pieces
//!
//! [`Ga::step`] is three pure parts, public for callers that spread one
//! generation's evaluations over several threads pools or machines (the
//! service's tuning jobs fan them out as claimable chunks):
//! [`Ga::plan`] gives the genomes to evaluate ([`GenerationPlan`]),
//! [`evaluate`] (or anything else) computes their fitness, in any order and
//! any number of pieces, and [`Ga::reduce`] takes the scores in the plan's
//! order and completes the generation. Since the fitness is a pure function
//! of the genome, `plan` + any evaluation + `reduce` is bit for bit `step`
//! (`tests/ga.rs`).
//!
//! # Determinism contract
//!
//! * All randomness comes from one `rand_chacha::ChaCha8Rng`, created with
//!   `seed_from_u64(config.seed)`, drawn sequentially on the calling thread
//!   in a fixed order. Transcendental functions come from `libm`, which
//!   gives the same bits on every platform.
//! * Fitness values of a generation are computed in parallel on the given
//!   rayon pool and collected in population order; provided the fitness is
//!   a pure function of the genome (see [`Fitness`]), the run is
//!   **bit-identical for every thread count**.
//! * After each generation the whole run is one plain value, [`GaState`]
//!   (population, fitness, history, and the RNG as seed + word position).
//!   Saved as JSON (`serde_json` with `float_roundtrip`) and resumed, it
//!   gives **exactly the result of an uninterrupted run**.
//! * Cancellation ([`CancelFlag`]) is checked between generations and
//!   before each evaluation; a cancelled generation is discarded and the
//!   state stays at the last completed one, so resuming still gives the
//!   uninterrupted result.
//!
//! # Limits
//!
//! Enforced by [`GaConfig::validate`] and [`Ga::new`]; the service
//! documents the same:
//!
//! | item | allowed | default |
//! |---|---|---|
//! | `population` | 4..=512 | 24 |
//! | `generations` (generation 0 included) | 1..=1000 | 20 |
//! | `seed` | any `u64` | 0 |
//! | `tournament_size` | 1..=`population` | 3 |
//! | `crossover` | `{"kind":"blx","alpha":α}`, α in [0, 1]; or `{"kind":"sbx","eta":η}`, η in [0, 100] | BLX, α = 0.5 (SBX: η = 15) |
//! | `crossover_rate` | [0, 1] | 0.9 |
//! | `mutation_rate` (per gene) | [0, 1] | 0.1 |
//! | `mutation_sigma` (fraction of `hi − lo`) | (0, 1] | 0.1 |
//! | `elitism` | 0..`population` | 2 |
//! | genes (bounds) | 1..=1024, each finite with `lo < hi`, `\|lo\|, \|hi\| ≤ 1e100` | — |
//!
//! # Example
//!
//! ```
//! use std::ops::ControlFlow;
//! use culdesac::ga::{Ga, GaConfig, GeneBounds};
//!
//! let ga = Ga::new(
//!     GaConfig { generations: 30, seed: 7, ..GaConfig::default() },
//!     vec![GeneBounds::new(-5.0, 5.0); 3],
//! )?;
//! let sphere = |genome: &[f64]| -genome.iter().map(|x| x * x).sum::<f64>();
//! let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
//! let mut state = ga.initial_state();
//! let outcome = ga.run(&mut state, &sphere, &pool, &|| false, |_stats, _state| {
//!     ControlFlow::Continue(()) // e.g. save the state, report progress
//! })?;
//! assert!(outcome.best_fitness > -0.5);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod bounds;
mod config;
mod engine;
mod error;
mod fitness;
mod operators;
mod random;
mod state;

pub use bounds::GeneBounds;
pub use config::{
    BLX_ALPHA_LIMITS, Crossover, GENE_MAGNITUDE_LIMIT, GENERATIONS_LIMITS, GENES_LIMITS, GaConfig,
    POPULATION_LIMITS, RATE_LIMITS, SBX_ETA_LIMITS,
};
pub use engine::{Ga, GenerationPlan};
pub use error::{GaError, StepError};
pub use fitness::{CancelFlag, Fitness, INVALID_FITNESS, evaluate_all as evaluate};
pub use state::{GaOutcome, GaState, GenerationStats};
