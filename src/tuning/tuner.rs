//! [`Tuner`]: the GA or CMA-ES behind one tuning run, with one shape for
//! both — `plan` (the genomes of a generation), any evaluation, `reduce`
//! (the next state from the scores, in plan order) — so that the CLI, the
//! service's jobs and their fan-out over worker processes drive either the
//! same way.

use std::ops::ControlFlow;

use rayon::ThreadPool;
use serde::Serialize;

use crate::ga::{
    CancelFlag, Cmaes, CmaesPlan, CmaesState, Fitness, Ga, GaError, GaOutcome, GaState,
    GenerationPlan, GenerationStats, StepError, evaluate,
};

use super::Algorithm;

/// The optimiser of a tuning run.
#[derive(Clone, Debug, PartialEq)]
pub enum Tuner {
    /// The genetic algorithm (`"algorithm": "ga"`, the default).
    Ga(Ga),
    /// CMA-ES (`"algorithm": "cmaes"`).
    Cmaes(Cmaes),
}

/// The state of a run after its last completed generation. Its JSON is the
/// inner state's, untagged: a GA state is exactly what it was before CMA-ES
/// existed. It is read back by [`Tuner::state_from_json`], which knows the
/// algorithm (both shapes deny unknown fields, so one cannot pass for the
/// other).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum TunerState {
    /// A GA run's state.
    Ga(GaState),
    /// A CMA-ES run's state.
    Cmaes(CmaesState),
}

/// One generation between [`Tuner::plan`] and [`Tuner::reduce`].
#[derive(Clone, Debug, PartialEq)]
pub enum TunerPlan {
    /// A GA generation.
    Ga(GenerationPlan),
    /// A CMA-ES generation.
    Cmaes(CmaesPlan),
}

impl TunerPlan {
    /// The index of the generation this plan completes.
    pub fn generation(&self) -> usize {
        match self {
            Self::Ga(plan) => plan.generation(),
            Self::Cmaes(plan) => plan.generation(),
        }
    }

    /// The genomes to evaluate, in the order `reduce` wants their fitness.
    pub fn genomes(&self) -> &[Vec<f64>] {
        match self {
            Self::Ga(plan) => plan.genomes(),
            Self::Cmaes(plan) => plan.genomes(),
        }
    }
}

impl TunerState {
    /// Completed generations.
    pub fn generation(&self) -> usize {
        match self {
            Self::Ga(state) => state.generation(),
            Self::Cmaes(state) => state.generation(),
        }
    }

    /// The statistics of every completed generation.
    pub fn history(&self) -> &[GenerationStats] {
        match self {
            Self::Ga(state) => state.history(),
            Self::Cmaes(state) => state.history(),
        }
    }

    /// The statistics of the last completed generation.
    pub fn latest(&self) -> Option<&GenerationStats> {
        self.history().last()
    }

    /// The best genome found so far.
    pub fn outcome(&self) -> Option<GaOutcome> {
        match self {
            Self::Ga(state) => state.outcome(),
            Self::Cmaes(state) => state.outcome(),
        }
    }

    /// CMA-ES's current step size; `None` for the GA.
    pub fn sigma(&self) -> Option<f64> {
        match self {
            Self::Ga(_) => None,
            Self::Cmaes(state) => Some(state.sigma()),
        }
    }
}

fn other_algorithm<T>(tuner: Algorithm) -> Result<T, GaError> {
    Err(GaError::State(format!(
        "it is the state of another algorithm than {}",
        tuner.name()
    )))
}

impl Tuner {
    /// Which algorithm this is.
    pub fn algorithm(&self) -> Algorithm {
        match self {
            Self::Ga(_) => Algorithm::Ga,
            Self::Cmaes(_) => Algorithm::Cmaes,
        }
    }

    /// Generations the run is configured for (generation 0 included).
    pub fn generations(&self) -> usize {
        match self {
            Self::Ga(ga) => ga.config().generations,
            Self::Cmaes(cmaes) => cmaes.config().generations,
        }
    }

    /// Whether `state` has all configured generations.
    pub fn is_finished(&self, state: &TunerState) -> bool {
        state.generation() >= self.generations()
    }

    /// Checks that `state` belongs to this optimiser (algorithm, seed,
    /// shape) and is consistent.
    pub fn check_state(&self, state: &TunerState) -> Result<(), GaError> {
        match (self, state) {
            (Self::Ga(ga), TunerState::Ga(state)) => ga.check_state(state),
            (Self::Cmaes(cmaes), TunerState::Cmaes(state)) => cmaes.check_state(state),
            _ => other_algorithm(self.algorithm()),
        }
    }

    /// Reads a state saved as JSON (a checkpoint, a state file) as this
    /// algorithm's, and checks it with [`check_state`](Self::check_state).
    pub fn state_from_json(&self, value: serde_json::Value) -> Result<TunerState, String> {
        let state = match self {
            Self::Ga(_) => serde_json::from_value(value).map(TunerState::Ga),
            Self::Cmaes(_) => serde_json::from_value(value).map(TunerState::Cmaes),
        }
        .map_err(|e| format!("not a {} state: {e}", self.algorithm().name()))?;
        self.check_state(&state).map_err(|e| e.to_string())?;
        Ok(state)
    }

    /// The first half of a generation (see [`Ga::plan`], [`Cmaes::plan`]).
    pub fn plan(&self, state: &TunerState) -> Result<TunerPlan, StepError> {
        match (self, state) {
            (Self::Ga(ga), TunerState::Ga(state)) => ga.plan(state).map(TunerPlan::Ga),
            (Self::Cmaes(cmaes), TunerState::Cmaes(state)) => {
                cmaes.plan(state).map(TunerPlan::Cmaes)
            }
            _ => other_algorithm(self.algorithm()).map_err(StepError::InvalidState),
        }
    }

    /// The second half: the scores of the plan's genomes, in its order,
    /// complete the generation.
    pub fn reduce(
        &self,
        state: &mut TunerState,
        plan: TunerPlan,
        scores: &[f64],
    ) -> Result<GenerationStats, StepError> {
        match (self, state, plan) {
            (Self::Ga(ga), TunerState::Ga(state), TunerPlan::Ga(plan)) => {
                ga.reduce(state, plan, scores).cloned()
            }
            (Self::Cmaes(cmaes), TunerState::Cmaes(state), TunerPlan::Cmaes(plan)) => {
                cmaes.reduce(state, plan, scores).cloned()
            }
            _ => other_algorithm(self.algorithm()).map_err(StepError::InvalidState),
        }
    }

    /// One generation in this process: plan, evaluate on `pool`, reduce. A
    /// cancel leaves `state` at the last completed generation.
    pub fn step<F, C>(
        &self,
        state: &mut TunerState,
        fitness: &F,
        pool: &ThreadPool,
        cancel: &C,
    ) -> Result<GenerationStats, StepError>
    where
        F: Fitness + ?Sized,
        C: CancelFlag + ?Sized,
    {
        let plan = self.plan(state)?;
        if cancel.is_cancelled() {
            return Err(StepError::Cancelled);
        }
        let scores = evaluate(plan.genomes(), fitness, pool, cancel).ok_or(StepError::Cancelled)?;
        self.reduce(state, plan, &scores)
    }

    /// Steps until finished, calling `on_generation` after each generation
    /// (as [`Ga::run`]).
    pub fn run<F, C>(
        &self,
        state: &mut TunerState,
        fitness: &F,
        pool: &ThreadPool,
        cancel: &C,
        mut on_generation: impl FnMut(&GenerationStats, &TunerState) -> ControlFlow<()>,
    ) -> Result<GaOutcome, StepError>
    where
        F: Fitness + ?Sized,
        C: CancelFlag + ?Sized,
    {
        while !self.is_finished(state) {
            let stats = self.step(state, fitness, pool, cancel)?;
            if on_generation(&stats, state).is_break() && !self.is_finished(state) {
                return Err(StepError::Stopped);
            }
        }
        self.check_state(state).map_err(StepError::InvalidState)?;
        state.outcome().ok_or_else(|| {
            StepError::InvalidState(GaError::State("no generation was evaluated".into()))
        })
    }
}
