//! The coordinator's side of the fan-out (`chunks.rs` has the whole
//! picture): waiting until every work chunk of a round is done. Tuning and
//! comparison jobs both coordinate through it; the chunk workers, which
//! evaluate those jobs' chunks, live in `chunks.rs`. Kept apart so that the
//! jobs and their evaluators do not import each other.

use super::keeper::StopFlags;
use super::retry::GaveUp;
use super::{Hub, Worker};
use crate::store::{ChunkState, ClaimedJob};

/// What [`wait_round`] saw.
pub(super) enum Round {
    /// Every chunk's result, in index order.
    Done(Vec<ChunkState>),
    /// The job must stop (cancel, shutdown, lost lease: see the flags).
    Stopped,
}

/// Waits until all `count` chunks of `round` of job `id` are done, woken
/// by the hub when a chunk is stored anywhere (polling as a fallback);
/// returns early when `flags` say stop.
pub(super) async fn wait_round(
    worker: &Worker,
    job: &ClaimedJob,
    round: u64,
    count: usize,
    flags: &StopFlags,
) -> Result<Round, GaveUp> {
    let mut changed = worker.hub.subscribe();
    let id = &job.record.id;
    loop {
        if flags.should_stop() {
            return Ok(Round::Stopped);
        }
        let chunks = worker
            .write("reading work chunks", job, flags, || {
                worker.store.round_chunks(id, round)
            })
            .await?;
        if chunks.len() == count && chunks.iter().all(|c| c.result.is_some()) {
            return Ok(Round::Done(chunks));
        }
        Hub::wait_changed(&mut changed).await;
    }
}
