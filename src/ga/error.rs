//! The two error types of the GA: bad input ([`GaError`]) and a step or run
//! that did not complete ([`StepError`]).

use thiserror::Error;

/// Input the GA refuses: a configuration field, a gene bound, a seed genome,
/// or a stored state that does not fit this GA.
///
/// Every message names the offending item and what would have been allowed,
/// so the service can hand it to its client unchanged.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum GaError {
    /// A value is outside its allowed range. `field` is a path such as
    /// `population`, `crossover.alpha`, `bounds[2]` or `seed_genomes[0][3]`.
    #[error("{field} must be {allowed}, got {got}")]
    Invalid {
        /// Where the value lives (a dotted path with `[index]` for lists).
        field: String,
        /// The allowed range or shape, in words.
        allowed: String,
        /// The rejected value, formatted.
        got: String,
    },
    /// A [`GaState`](super::GaState) (typically loaded from storage) that was
    /// not produced by a GA with this seed, population size and bounds.
    #[error("the state cannot be continued by this GA: {0}")]
    State(String),
}

impl GaError {
    pub(crate) fn invalid(
        field: impl Into<String>,
        allowed: impl Into<String>,
        got: impl std::fmt::Display,
    ) -> Self {
        Self::Invalid {
            field: field.into(),
            allowed: allowed.into(),
            got: got.to_string(),
        }
    }
}

/// Why [`Ga::step`](super::Ga::step) or [`Ga::run`](super::Ga::run) returned
/// without completing. In every case the state is left at the last completed
/// generation, so it can be saved and resumed.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum StepError {
    /// The cancel flag was set before or during the generation; the partial
    /// generation was discarded.
    #[error("cancelled; the state is left at the last completed generation")]
    Cancelled,
    /// The progress callback of [`Ga::run`](super::Ga::run) asked to stop.
    #[error("stopped by the progress callback after a completed generation")]
    Stopped,
    /// [`Ga::step`](super::Ga::step) was called on a state that already has
    /// all the configured generations.
    #[error("all configured generations are already done")]
    Finished,
    /// The state does not fit this GA (see [`GaError::State`]).
    #[error(transparent)]
    InvalidState(GaError),
}
