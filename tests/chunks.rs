//! Work chunks in the store (`src/store/chunks.rs`) against a real SQLite
//! file and a real PostgreSQL database: every test runs on both backends
//! (the `sqlite::` and `postgres::` modules at the end; PostgreSQL is
//! skipped loudly without a server unless `CULDESAC_REQUIRE_POSTGRES` or
//! `CI` is set). Publishing is guarded by the job's lease, claims are
//! exclusive under concurrency, a chunk's writes are guarded by its own
//! lease, expired chunk leases are reclaimed, a re-published round keeps
//! what it can, cancels stop chunks, and the round's outcome deletes them.

#[path = "support/postgres.rs"]
mod pg;

use std::collections::HashSet;
use std::time::Duration;

use culdesac::store::{EnqueueOptions, JobKind, JobStatus, LeaseToken, MAX_CHUNK_ATTEMPTS, Store};
use serde_json::{Value, json};
use tempfile::TempDir;

const LONG: Duration = Duration::from_secs(60);
const SHORT: Duration = Duration::from_millis(50);
const PAST_SHORT: Duration = Duration::from_millis(80);

/// One test's database: a temporary SQLite file or a fresh PostgreSQL
/// database (dropped with this), and how to open more stores on it.
enum Place {
    Sqlite(TempDir),
    Postgres(pg::PgDatabase),
}

impl Place {
    async fn sqlite() -> Place {
        Place::Sqlite(tempfile::tempdir().expect("temporary directory"))
    }

    async fn postgres(test: &str) -> Option<Place> {
        pg::PgDatabase::create(test).await.map(Place::Postgres)
    }

    /// A store of its own (its own pool), as another process would have.
    async fn open(&self) -> Store {
        match self {
            Place::Sqlite(dir) => Store::open(&dir.path().join("culdesac.db")).await,
            Place::Postgres(db) => Store::open_postgres(&db.url).await,
        }
        .expect("open store")
    }
}

/// A running job held by "coordinator" and its lease token.
async fn running_job(store: &Store, kind: JobKind) -> (String, LeaseToken) {
    store
        .enqueue(
            kind,
            &json!({ "what": "a job" }),
            &EnqueueOptions::default(),
        )
        .await
        .unwrap();
    let job = store
        .claim(&[kind], "coordinator", LONG)
        .await
        .unwrap()
        .expect("claimed");
    (job.record.id, job.lease_token)
}

fn inputs(n: usize) -> Vec<Value> {
    (0..n)
        .map(|i| json!({ "first": i, "genomes": [[i as f64 + 0.5]] }))
        .collect()
}

async fn publishing_is_guarded_by_the_jobs_lease_and_each_chunk_is_claimed_once(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    assert_eq!(
        store
            .publish_chunks(&id, &LeaseToken::new("not the lease"), 0, &inputs(3))
            .await
            .unwrap(),
        None,
        "only the job's lease holder publishes"
    );
    assert!(store.claim_chunk("w", LONG).await.unwrap().is_none());
    assert_eq!(
        store
            .publish_chunks(&id, &token, 0, &inputs(3))
            .await
            .unwrap(),
        Some(0)
    );
    let mut claimed = Vec::new();
    while let Some(chunk) = store.claim_chunk("w", LONG).await.unwrap() {
        assert_eq!(chunk.job_kind, JobKind::Tuning);
        assert_eq!(chunk.payload, json!({ "what": "a job" }));
        assert_eq!(chunk.attempt, 1);
        assert_eq!(chunk.input, inputs(3)[chunk.key.index as usize]);
        claimed.push(chunk);
    }
    let indices: Vec<u32> = claimed.iter().map(|c| c.key.index).collect();
    assert_eq!(indices, [0, 1, 2], "in index order, each once");

    // Results land only under the chunk's own token.
    let first = &claimed[0];
    assert!(
        !store
            .complete_chunk(&first.key, &token, &json!({ "fitness": [1.0] }), "w")
            .await
            .unwrap(),
        "the job's token is not the chunk's"
    );
    for chunk in &claimed {
        let result = json!({ "fitness": [f64::from(chunk.key.index) * 0.1] });
        assert!(
            store
                .complete_chunk(&chunk.key, &chunk.lease_token, &result, "w")
                .await
                .unwrap()
        );
        assert!(
            !store
                .complete_chunk(&chunk.key, &chunk.lease_token, &result, "w")
                .await
                .unwrap(),
            "a done chunk takes no second result"
        );
    }
    let round = store.round_chunks(&id, 0).await.unwrap();
    assert_eq!(round.len(), 3);
    for (i, chunk) in round.iter().enumerate() {
        assert_eq!(chunk.index, i as u32);
        assert_eq!(chunk.result, Some(json!({ "fitness": [i as f64 * 0.1] })));
        assert_eq!(chunk.done_by.as_deref(), Some("w"));
    }

    // The generation is stored: its chunks are gone with it.
    store
        .checkpoint_generation(&id, &token, &json!({}), &json!({ "state": 1 }), &json!({}))
        .await
        .unwrap()
        .expect("lease held");
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
}

async fn concurrent_chunk_claimers_never_share_a_chunk(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 4, &inputs(40))
        .await
        .unwrap();
    let mut claimers = Vec::new();
    for w in 0..6 {
        let own = place.open().await;
        claimers.push(tokio::spawn(async move {
            let name = format!("worker-{w}");
            let mut mine = Vec::new();
            while let Some(chunk) = own.claim_chunk(&name, LONG).await.unwrap() {
                assert!(
                    own.complete_chunk(&chunk.key, &chunk.lease_token, &json!({ "by": w }), &name)
                        .await
                        .unwrap()
                );
                mine.push(chunk.key.index);
            }
            mine
        }));
    }
    let mut all = Vec::new();
    for claimer in claimers {
        all.extend(claimer.await.unwrap());
    }
    let unique: HashSet<_> = all.iter().collect();
    assert_eq!(
        (all.len(), unique.len()),
        (40, 40),
        "each chunk claimed once"
    );
    let round = store.round_chunks(&id, 4).await.unwrap();
    assert!(round.iter().all(|c| c.result.is_some()));
}

async fn an_expired_chunk_lease_is_reclaimed_and_the_stale_token_can_no_longer_write(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(1))
        .await
        .unwrap();
    let stale = store.claim_chunk("dead", SHORT).await.unwrap().unwrap();
    assert!(
        store
            .heartbeat_chunk(&stale.key, &stale.lease_token, SHORT)
            .await
            .unwrap()
    );
    assert_eq!(
        store.reap_expired_chunks().await.unwrap().reclaimed,
        0,
        "not yet expired"
    );
    tokio::time::sleep(PAST_SHORT).await;
    assert!(
        store.claim_chunk("live", LONG).await.unwrap().is_none(),
        "still running"
    );
    let reap = store.reap_expired_chunks().await.unwrap();
    assert_eq!((reap.reclaimed, reap.failed_jobs), (1, 0));

    let again = store.claim_chunk("live", LONG).await.unwrap().unwrap();
    assert_eq!(again.key, stale.key);
    assert_eq!(again.attempt, 2);
    assert!(
        !store
            .heartbeat_chunk(&stale.key, &stale.lease_token, LONG)
            .await
            .unwrap(),
        "the dead worker's lease is gone"
    );
    assert!(
        !store
            .complete_chunk(
                &stale.key,
                &stale.lease_token,
                &json!({ "late": true }),
                "dead"
            )
            .await
            .unwrap()
    );
    assert!(
        store
            .complete_chunk(
                &again.key,
                &again.lease_token,
                &json!({ "fitness": [2.0] }),
                "live"
            )
            .await
            .unwrap()
    );
    let round = store.round_chunks(&id, 0).await.unwrap();
    assert_eq!(round[0].result, Some(json!({ "fitness": [2.0] })));
    assert_eq!(round[0].done_by.as_deref(), Some("live"));
}

async fn a_chunk_that_keeps_losing_its_workers_fails_its_job(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(1))
        .await
        .unwrap();
    for attempt in 1..=MAX_CHUNK_ATTEMPTS {
        let chunk = store.claim_chunk("doomed", SHORT).await.unwrap().unwrap();
        assert_eq!(chunk.attempt, attempt);
        tokio::time::sleep(PAST_SHORT).await;
        let reap = store.reap_expired_chunks().await.unwrap();
        if attempt < MAX_CHUNK_ATTEMPTS {
            assert_eq!((reap.reclaimed, reap.failed_jobs), (1, 0));
        } else {
            assert_eq!(reap.failed_jobs, 1);
        }
    }
    let job = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(job.status, JobStatus::Failed);
    let error = job.error.unwrap_or_default();
    assert!(
        error.contains(&format!(
            "a work chunk was lost or failed on {MAX_CHUNK_ATTEMPTS} claims"
        )),
        "{error}"
    );
    assert!(
        store.round_chunks(&id, 0).await.unwrap().is_empty(),
        "dropped"
    );
}

async fn a_republished_round_keeps_chunks_with_the_same_input_and_resets_the_others(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 2, &inputs(3))
        .await
        .unwrap();
    let done = store.claim_chunk("w", LONG).await.unwrap().unwrap();
    store
        .complete_chunk(
            &done.key,
            &done.lease_token,
            &json!({ "fitness": [7.0] }),
            "w",
        )
        .await
        .unwrap();
    let running = store.claim_chunk("w", LONG).await.unwrap().unwrap();
    assert_eq!((done.key.index, running.key.index), (0, 1));

    // The coordinator died; its successor (new lease) publishes the round
    // again, the same first two inputs and another third, and no fourth.
    tokio::time::sleep(Duration::from_millis(5)).await;
    let mut changed = inputs(2);
    changed.push(json!({ "first": 2, "genomes": [[9.0], [9.5]] }));
    assert_eq!(
        store
            .publish_chunks(&id, &token, 2, &changed)
            .await
            .unwrap(),
        Some(1),
        "one chunk already done"
    );
    let round = store.round_chunks(&id, 2).await.unwrap();
    assert_eq!(round.len(), 3);
    assert_eq!(round[0].result, Some(json!({ "fitness": [7.0] })), "kept");
    assert!(
        store
            .heartbeat_chunk(&running.key, &running.lease_token, LONG)
            .await
            .unwrap(),
        "the chunk still being evaluated keeps its worker"
    );
    let third = store.claim_chunk("w", LONG).await.unwrap().unwrap();
    assert_eq!(
        (third.key.index, third.input.clone()),
        (2, changed[2].clone())
    );
    assert!(store.claim_chunk("w", LONG).await.unwrap().is_none());

    // A shorter round drops what lies beyond it; the next round replaces it.
    store
        .publish_chunks(&id, &token, 2, &inputs(1))
        .await
        .unwrap();
    assert_eq!(store.round_chunks(&id, 2).await.unwrap().len(), 1);
    store
        .publish_chunks(&id, &token, 3, &inputs(2))
        .await
        .unwrap();
    assert!(store.round_chunks(&id, 2).await.unwrap().is_empty());
    assert_eq!(store.round_chunks(&id, 3).await.unwrap().len(), 2);
}

async fn a_cancel_stops_a_jobs_chunks_and_the_reaper_drops_them(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Comparison).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(2))
        .await
        .unwrap();
    let held = store.claim_chunk("w", LONG).await.unwrap().unwrap();
    assert_eq!(held.job_kind, JobKind::Comparison);
    store.request_cancel(&id).await.unwrap();
    assert!(
        store.claim_chunk("w", LONG).await.unwrap().is_none(),
        "no chunk of a job asked to cancel is claimed"
    );
    assert!(
        !store
            .heartbeat_chunk(&held.key, &held.lease_token, LONG)
            .await
            .unwrap(),
        "its evaluators stop at their next heartbeat"
    );
    assert_eq!(
        store.reap_expired_chunks().await.unwrap().dropped,
        0,
        "still running"
    );
    assert!(store.acknowledge_cancel(&id, &token).await.unwrap());
    assert_eq!(store.reap_expired_chunks().await.unwrap().dropped, 2);
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
}

async fn a_completed_round_deletes_its_chunks_with_the_result(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Comparison).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(2))
        .await
        .unwrap();
    // A lost lease completes nothing and keeps the chunks.
    assert!(
        !store
            .complete_round(&id, &LeaseToken::new("stale"), &json!({ "results": [] }))
            .await
            .unwrap()
    );
    assert_eq!(store.round_chunks(&id, 0).await.unwrap().len(), 2);
    assert!(
        store
            .complete_round(&id, &token, &json!({ "results": [1, 2] }))
            .await
            .unwrap()
    );
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
    let job = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(job.status, JobStatus::Completed);
    assert_eq!(job.result, Some(json!({ "results": [1, 2] })));
}

async fn a_completed_chunk_written_twice_keeps_its_first_result(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(1))
        .await
        .unwrap();
    let chunk = store.claim_chunk("w", LONG).await.unwrap().unwrap();
    let first = json!({ "fitness": [1.25] });
    assert!(
        store
            .complete_chunk(&chunk.key, &chunk.lease_token, &first, "w")
            .await
            .unwrap()
    );
    // The same worker retrying its write (a lost answer), with the same or
    // another value: the chunk is done, nothing lands a second time.
    for again in [first.clone(), json!({ "fitness": [9.0] })] {
        assert!(
            !store
                .complete_chunk(&chunk.key, &chunk.lease_token, &again, "w")
                .await
                .unwrap()
        );
    }
    assert!(
        !store
            .release_chunk(&chunk.key, &chunk.lease_token, false)
            .await
            .unwrap(),
        "a done chunk is not handed back"
    );
    assert!(store.claim_chunk("other", LONG).await.unwrap().is_none());
    let round = store.round_chunks(&id, 0).await.unwrap();
    assert_eq!(round[0].result, Some(first));
    assert_eq!(round[0].done_by.as_deref(), Some("w"));
}

async fn a_chunk_handed_back_on_shutdown_costs_no_attempt_and_one_that_keeps_failing_fails_its_job(
    place: Place,
) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Tuning).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(1))
        .await
        .unwrap();
    // Graceful hand-backs, as many as you like: each claim is attempt 1.
    for _ in 0..MAX_CHUNK_ATTEMPTS + 1 {
        let chunk = store.claim_chunk("w", LONG).await.unwrap().unwrap();
        assert_eq!(chunk.attempt, 1);
        assert!(
            store
                .release_chunk(&chunk.key, &chunk.lease_token, false)
                .await
                .unwrap()
        );
    }
    assert_eq!(store.reap_expired_chunks().await.unwrap().failed_jobs, 0);
    // Failed evaluations count: the reaper gives up after the last.
    for attempt in 1..=MAX_CHUNK_ATTEMPTS {
        let chunk = store.claim_chunk("w", LONG).await.unwrap().unwrap();
        assert_eq!(chunk.attempt, attempt);
        assert!(
            store
                .release_chunk(&chunk.key, &chunk.lease_token, true)
                .await
                .unwrap()
        );
        let reap = store.reap_expired_chunks().await.unwrap();
        let failed = u64::from(attempt == MAX_CHUNK_ATTEMPTS);
        assert_eq!((reap.reclaimed, reap.failed_jobs), (0, failed));
    }
    let job = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(job.status, JobStatus::Failed);
    assert!(job.error.unwrap_or_default().contains("work chunk"));
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
}

async fn deleting_a_finished_job_deletes_its_chunks(place: Place) {
    let store = place.open().await;
    let (id, token) = running_job(&store, JobKind::Comparison).await;
    store
        .publish_chunks(&id, &token, 0, &inputs(3))
        .await
        .unwrap();
    store.claim_chunk("w", LONG).await.unwrap().unwrap();
    store.request_cancel(&id).await.unwrap();
    assert!(store.acknowledge_cancel(&id, &token).await.unwrap());
    // Before any reaper ran: the chunks go with the job (ON DELETE CASCADE).
    assert_eq!(store.round_chunks(&id, 0).await.unwrap().len(), 3);
    assert_eq!(
        store.delete_job(JobKind::Comparison, &id).await.unwrap(),
        culdesac::store::Removal::Removed
    );
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
    assert_eq!(
        store.reap_expired_chunks().await.unwrap(),
        Default::default()
    );
}

macro_rules! on_both_backends {
    ($($test:ident),* $(,)?) => {
        /// Every test above on a SQLite file.
        mod sqlite {
            use super::Place;
            $(
                #[tokio::test]
                async fn $test() {
                    super::$test(Place::sqlite().await).await;
                }
            )*
        }

        /// Every test above on a fresh PostgreSQL database.
        mod postgres {
            use super::Place;
            $(
                #[tokio::test]
                async fn $test() {
                    if let Some(place) = Place::postgres(stringify!($test)).await {
                        super::$test(place).await;
                    }
                }
            )*
        }
    };
}

on_both_backends!(
    publishing_is_guarded_by_the_jobs_lease_and_each_chunk_is_claimed_once,
    a_completed_chunk_written_twice_keeps_its_first_result,
    a_chunk_handed_back_on_shutdown_costs_no_attempt_and_one_that_keeps_failing_fails_its_job,
    deleting_a_finished_job_deletes_its_chunks,
    concurrent_chunk_claimers_never_share_a_chunk,
    an_expired_chunk_lease_is_reclaimed_and_the_stale_token_can_no_longer_write,
    a_chunk_that_keeps_losing_its_workers_fails_its_job,
    a_republished_round_keeps_chunks_with_the_same_input_and_resets_the_others,
    a_cancel_stops_a_jobs_chunks_and_the_reaper_drops_them,
    a_completed_round_deletes_its_chunks_with_the_result,
);
