//! The storage layer and job queue against a real SQLite file and a real
//! PostgreSQL database: every test runs on both backends (the `sqlite::` and
//! `postgres::` modules at the end), because the tests are the proof that
//! the backends agree.
//!
//! Each test opens a fresh file in a temporary directory, or a fresh
//! PostgreSQL database (`support/postgres.rs`: `CULDESAC_TEST_POSTGRES`, and
//! skipped loudly without a server unless `CULDESAC_REQUIRE_POSTGRES` or `CI`
//! is set). Guarantees are checked through the `Store` API and, where the API
//! cannot see them (rows that must be gone, migration bookkeeping), with
//! plain SQL on a separate connection, as a trusted queue is checked after
//! killing its workers.

#[path = "support/postgres.rs"]
mod pg;

use std::collections::HashSet;
use std::time::Duration;

use culdesac::store::{
    Backend, EnqueueOptions, JobKind, JobStatus, LeaseStatus, NewController, Owner, PageRequest,
    Sees, Store, StoreError,
};
use serde_json::json;
use sqlx::postgres::PgPool;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use tempfile::TempDir;

/// A lease that outlives any test.
const LONG: Duration = Duration::from_secs(60);
/// A lease short enough to let expire, and the wait that outlasts it.
const SHORT: Duration = Duration::from_millis(50);
const PAST_SHORT: Duration = Duration::from_millis(80);

/// Where one test's store lives: a temporary SQLite file or a fresh
/// PostgreSQL database (dropped with this).
enum Place {
    Sqlite(TempDir),
    Postgres(pg::PgDatabase),
}

/// One test's database and its store.
struct TestDb {
    place: Place,
    store: Store,
}

impl TestDb {
    async fn sqlite() -> TestDb {
        let dir = tempfile::tempdir().expect("temporary directory");
        let store = Store::open(&dir.path().join("culdesac.db"))
            .await
            .expect("open store");
        TestDb {
            place: Place::Sqlite(dir),
            store,
        }
    }

    /// `None` (after a loud message) when PostgreSQL is absent and optional.
    async fn postgres(test: &str) -> Option<TestDb> {
        let db = pg::PgDatabase::create(test).await?;
        let store = Store::open_postgres(&db.url).await.expect("open store");
        Some(TestDb {
            place: Place::Postgres(db),
            store,
        })
    }

    /// The place and a clone of its store (what the tests were written
    /// against: a directory and a store).
    fn split(&self) -> (&TestDb, Store) {
        (self, self.store.clone())
    }

    fn backend(&self) -> Backend {
        self.store.backend()
    }

    /// Another store on the same database (its own connection pool).
    async fn reopen(&self) -> Store {
        match &self.place {
            Place::Sqlite(dir) => Store::open(&dir.path().join("culdesac.db")).await,
            Place::Postgres(db) => Store::open_postgres(&db.url).await,
        }
        .expect("reopen store")
    }

    /// The backend's migrations directory.
    fn migrations(&self) -> &'static str {
        match self.backend() {
            Backend::Sqlite => "migrations/sqlite",
            Backend::Postgres => "migrations/postgres",
        }
    }
}

/// A plain connection pool on the same database, for checks the API cannot make.
enum Raw {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// Runs `$body` with `$p` bound to the raw pool of either backend.
macro_rules! on_raw {
    ($raw:expr, $p:ident => $body:expr) => {
        match &$raw {
            Raw::Sqlite($p) => $body,
            Raw::Postgres($p) => $body,
        }
    };
}

async fn raw(db: &TestDb) -> Raw {
    match &db.place {
        Place::Sqlite(dir) => Raw::Sqlite(
            SqlitePool::connect_with(
                SqliteConnectOptions::new().filename(dir.path().join("culdesac.db")),
            )
            .await
            .expect("raw connection"),
        ),
        Place::Postgres(db) => {
            Raw::Postgres(PgPool::connect(&db.url).await.expect("raw connection"))
        }
    }
}

async fn enqueue(store: &Store, kind: JobKind, n: u64) -> String {
    store
        .enqueue(kind, &json!({ "n": n }), &EnqueueOptions::default())
        .await
        .expect("enqueue")
        .job
        .id
}

async fn count(pool: &Raw, sql: &'static str) -> i64 {
    on_raw!(pool, p => sqlx::query_scalar(sql).fetch_one(p).await.expect("count query"))
}

async fn migrations_apply_on_a_fresh_file_and_reopening_is_idempotent(db: TestDb) {
    let (dir, store) = db.split();
    store.ping().await.unwrap();
    let scenario = store
        .insert_scenario(&Owner::default(), Some("trap"), &json!({ "obstacles": [] }))
        .await
        .unwrap();
    store.close().await;

    let again = dir.reopen().await;
    let back = again.get_scenario(&scenario.id).await.unwrap();
    assert_eq!(back, Some(scenario));
    let pool = raw(dir).await;
    let applied = count(&pool, "SELECT COUNT(*) FROM _sqlx_migrations WHERE success").await;
    let files = std::fs::read_dir(dir.migrations()).unwrap().count() as i64;
    assert_eq!(applied, files, "each migration applied once");
}

async fn the_database_runs_in_wal_mode_with_foreign_keys_enforced(db: TestDb) {
    let (dir, store) = db.split();
    let settings = store.settings().await.unwrap();
    assert_eq!(settings.journal_mode, "wal");
    assert!(settings.foreign_keys);
    match dir.backend() {
        Backend::Sqlite => {
            assert_eq!(settings.synchronous, "normal");
            assert!(!settings.busy_timeout.is_zero());
            // WAL is a property of the file: a plain connection sees it too.
            let pool = raw(dir).await;
            let Raw::Sqlite(pool) = pool else {
                unreachable!()
            };
            let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
                .fetch_one(&pool)
                .await
                .unwrap();
            assert_eq!(mode, "wal");
        }
        Backend::Postgres => {
            // What the server has: commits durable at once by default.
            let pool = raw(dir).await;
            let Raw::Postgres(pool) = pool else {
                unreachable!()
            };
            let synchronous: String = sqlx::query_scalar("SHOW synchronous_commit")
                .fetch_one(&pool)
                .await
                .unwrap();
            assert_eq!(settings.synchronous, synchronous);
        }
    }
    // The store's connections enforce foreign keys: an event for no job fails.
    let err = store
        .append_event("no-such-job", "note", &json!({}))
        .await
        .unwrap_err();
    assert!(
        matches!(err, StoreError::NotFound { entity: "job", .. }),
        "{err:?}"
    );
}

async fn scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps(db: TestDb) {
    let (_dir, store) = db.split();
    let mut inserted = Vec::new();
    for i in 0..23 {
        let name = (i % 2 == 0).then(|| format!("scenario {i}"));
        let record = store
            .insert_scenario(
                &Owner::default(),
                name.as_deref(),
                &json!({ "i": i, "x": 0.1 + i as f64 }),
            )
            .await
            .unwrap();
        assert_eq!(record.document["i"], i);
        inserted.push(record);
    }
    assert_eq!(
        store.get_scenario(&inserted[4].id).await.unwrap().as_ref(),
        Some(&inserted[4])
    );
    assert_eq!(store.get_scenario("missing").await.unwrap(), None);

    let mut seen = Vec::new();
    let mut page = PageRequest::first(5);
    loop {
        let got = store.list_scenarios(Sees::Everything, &page).await.unwrap();
        assert!(got.items.len() <= 5);
        seen.extend(got.items);
        // A scenario added mid-way belongs to the first page, not to later
        // ones, also in the same millisecond (ids are time-ordered).
        if seen.len() == 5 {
            store
                .insert_scenario(&Owner::default(), None, &json!({ "late": true }))
                .await
                .unwrap();
        }
        match got.next_cursor {
            Some(cursor) => page = PageRequest::after(5, cursor),
            None => break,
        }
    }
    let mut expected = inserted.clone();
    expected.sort_by(|a, b| (&b.created_at, &b.id).cmp(&(&a.created_at, &a.id)));
    assert_eq!(seen, expected, "every scenario once, newest first");
    inserted.reverse();
    assert_eq!(
        seen, inserted,
        "newest first is the reverse insertion order"
    );
}

/// Every stored scenario, newest first, read in pages of `limit`.
async fn all_scenarios(store: &Store, limit: u32) -> Vec<culdesac::store::ScenarioRecord> {
    let mut seen = Vec::new();
    let mut page = PageRequest::first(limit);
    loop {
        let got = store.list_scenarios(Sees::Everything, &page).await.unwrap();
        seen.extend(got.items);
        match got.next_cursor {
            Some(cursor) => page = PageRequest::after(limit, cursor),
            None => return seen,
        }
    }
}

async fn rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added(db: TestDb) {
    let (_dir, store) = db.split();
    // 300 rows of one batch share one created_at: a tie of 300 in one
    // millisecond, ordered by their ids alone.
    let batch: Vec<(Option<String>, serde_json::Value)> =
        (0..300).map(|i| (None, json!({ "batch": i }))).collect();
    let mut tied = store
        .insert_scenarios(&Owner::default(), &batch)
        .await
        .unwrap();
    assert!(tied.iter().all(|r| r.created_at == tied[0].created_at));

    // Writers that keep adding single rows and small batches (so many of
    // them land in the same millisecond as each other and as the rows being
    // paged) until the reader is done.
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut writers = Vec::new();
    for w in 0..4 {
        let (store, done) = (store.clone(), done.clone());
        writers.push(tokio::spawn(async move {
            let mut n = 0_u64;
            while !done.load(std::sync::atomic::Ordering::SeqCst) || n < 20 {
                if n % 5 == 4 {
                    let rows = vec![(None, json!({ "w": w, "n": n })); 3];
                    store
                        .insert_scenarios(&Owner::default(), &rows)
                        .await
                        .unwrap();
                } else {
                    store
                        .insert_scenario(&Owner::default(), None, &json!({ "w": w, "n": n }))
                        .await
                        .unwrap();
                }
                n += 1;
                tokio::task::yield_now().await;
            }
        }));
    }
    // Let the writers get going, then page from the head while they write.
    let head = tied.last().unwrap().id.clone();
    while store
        .list_scenarios(Sees::Everything, &PageRequest::first(20))
        .await
        .unwrap()
        .items[0]
        .id
        == head
    {
        tokio::task::yield_now().await;
    }
    // Several more, so the first pages hold rows of the writers' milliseconds.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let seen = all_scenarios(&store, 7).await;
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    for writer in writers {
        writer.await.unwrap();
    }

    let ids: HashSet<&str> = seen.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids.len(), seen.len(), "no row twice");
    // What the reader saw is exactly the list as it stood when it read the
    // first page: every row from there on, none skipped, none from later.
    let everything = all_scenarios(&store, 100).await;
    let start = everything
        .iter()
        .position(|r| r.id == seen[0].id)
        .expect("the first row seen is stored");
    assert_eq!(
        everything[start..]
            .iter()
            .map(|r| &r.id)
            .collect::<Vec<_>>(),
        seen.iter().map(|r| &r.id).collect::<Vec<_>>(),
        "the pages are the list from their first row on, without gaps"
    );
    assert!(start > 0, "rows were added while the reader paged");
    // The tied batch comes last, in reverse insertion order.
    tied.reverse();
    assert_eq!(&seen[seen.len() - tied.len()..], tied.as_slice());
    let same_ms = everything
        .windows(2)
        .filter(|w| w[0].created_at == w[1].created_at)
        .count();
    eprintln!(
        "{} rows, {} pairs of neighbours in one millisecond",
        everything.len(),
        same_ms
    );
}

async fn rows_with_uuid_v4_ids_from_before_page_with_the_new_ones(db: TestDb) {
    let (dir, store) = db.split();
    let pool = raw(dir).await;
    // Old rows: random ids, several in one millisecond, all before today.
    let mut old = Vec::new();
    for (i, at) in [
        "2026-01-01T00:00:00.000Z",
        "2026-01-01T00:00:00.000Z",
        "2026-01-01T00:00:00.000Z",
        "2026-01-01T00:00:00.001Z",
        "2026-01-02T00:00:00.000Z",
        "2026-01-02T00:00:00.000Z",
    ]
    .into_iter()
    .enumerate()
    {
        let id = uuid::Uuid::new_v4().to_string();
        on_raw!(pool, p => sqlx::query(
            "INSERT INTO scenarios (id, name, document, created_at) VALUES ($1, NULL, $2, $3)",
        )
        .bind(&id)
        .bind(json!({ "old": i }).to_string())
        .bind(at)
        .execute(p)
        .await
        .unwrap()
        .rows_affected());
        old.push((at.to_owned(), id));
    }
    let mut new = Vec::new();
    for i in 0..5 {
        let r = store
            .insert_scenario(&Owner::default(), None, &json!({ "new": i }))
            .await
            .unwrap();
        assert_eq!(&r.id[14..15], "7", "{}", r.id);
        new.push((r.created_at, r.id));
    }
    let seen: Vec<(String, String)> = all_scenarios(&store, 2)
        .await
        .into_iter()
        .map(|r| (r.created_at, r.id))
        .collect();
    new.reverse();
    old.sort_by(|a, b| b.cmp(a));
    assert_eq!(
        seen,
        [new, old].concat(),
        "new rows first, then the old ones by (created_at, id)"
    );
}

async fn a_foreign_cursor_is_rejected_and_page_sizes_are_clamped(db: TestDb) {
    let (_dir, store) = db.split();
    for i in 0..3 {
        store
            .insert_scenario(&Owner::default(), None, &json!({ "i": i }))
            .await
            .unwrap();
    }
    let err = store
        .list_scenarios(Sees::Everything, &PageRequest::after(10, "not-a-cursor"))
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::InvalidCursor), "{err:?}");
    let zero = store
        .list_scenarios(Sees::Everything, &PageRequest::first(0))
        .await
        .unwrap();
    assert_eq!(zero.items.len(), 1, "a limit of 0 is clamped to 1");
    assert!(zero.next_cursor.is_some());
    let huge = store
        .list_scenarios(Sees::Everything, &PageRequest::first(10_000))
        .await
        .unwrap();
    assert_eq!((huge.items.len(), huge.next_cursor), (3, None));
}

async fn controllers_round_trip_and_page_newest_first(db: TestDb) {
    let (_dir, store) = db.split();
    let mut inserted = Vec::new();
    for i in 0..7 {
        let controller = NewController {
            kind: "genetic_fuzzy".into(),
            params: json!({ "gains": [i, 0.5, 1e-3] }),
            source: json!("builtin"),
            ..NewController::default()
        };
        inserted.push(store.insert_controller(&controller).await.unwrap());
    }
    let one = store
        .get_controller(&inserted[2].id)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(one, inserted[2]);
    assert_eq!(one.params["gains"][2], 1e-3);
    assert_eq!(store.get_controller("missing").await.unwrap(), None);

    let first = store
        .list_controllers(Sees::Everything, &PageRequest::first(4))
        .await
        .unwrap();
    let cursor = first.next_cursor.clone().unwrap();
    let second = store
        .list_controllers(Sees::Everything, &PageRequest::after(4, cursor))
        .await
        .unwrap();
    assert_eq!(second.next_cursor, None);
    let mut expected = inserted.clone();
    expected.sort_by(|a, b| (&b.created_at, &b.id).cmp(&(&a.created_at, &a.id)));
    assert_eq!([first.items, second.items].concat(), expected);
}

async fn jobs_are_listed_newest_first_and_filtered_by_kind(db: TestDb) {
    let (_dir, store) = db.split();
    let mut episodes = Vec::new();
    for i in 0..9 {
        episodes.push(
            store
                .enqueue(JobKind::Episode, &json!({ "i": i }), &Default::default())
                .await
                .unwrap()
                .job,
        );
        enqueue(&store, JobKind::Tuning, i).await;
    }
    let mut seen = Vec::new();
    let mut page = PageRequest::first(4);
    loop {
        let got = store
            .list_jobs(Some(JobKind::Episode), Sees::Everything, &page)
            .await
            .unwrap();
        seen.extend(got.items);
        match got.next_cursor {
            Some(cursor) => page = PageRequest::after(4, cursor),
            None => break,
        }
    }
    episodes.sort_by(|a, b| (&b.created_at, &b.id).cmp(&(&a.created_at, &a.id)));
    assert_eq!(seen, episodes);
    let all = store
        .list_jobs(None, Sees::Everything, &PageRequest::first(100))
        .await
        .unwrap();
    assert_eq!(all.items.len(), 18);
    assert!(
        all.items
            .windows(2)
            .all(|w| w[0].created_at >= w[1].created_at)
    );

    let job = &seen[0];
    assert_eq!(
        (job.status, job.attempts, job.max_attempts),
        (JobStatus::Queued, 0, 3)
    );
    assert!(!job.cancel_requested);
    assert_eq!(store.get_job(&job.id).await.unwrap().as_ref(), Some(job));
    assert_eq!(store.get_job("missing").await.unwrap(), None);
}

async fn an_idempotency_key_returns_the_first_job_and_rejects_a_different_request(db: TestDb) {
    let (_dir, store) = db.split();
    let opts = EnqueueOptions {
        idempotency_key: Some("client-42".into()),
        ..Default::default()
    };
    let first = store
        .enqueue(JobKind::Episode, &json!({ "seed": 1 }), &opts)
        .await
        .unwrap();
    assert!(first.created);
    let again = store
        .enqueue(JobKind::Episode, &json!({ "seed": 1 }), &opts)
        .await
        .unwrap();
    assert!(!again.created);
    assert_eq!(again.job.id, first.job.id);
    let err = store
        .enqueue(JobKind::Episode, &json!({ "seed": 2 }), &opts)
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Conflict(_)), "{err:?}");
    let jobs = store
        .list_jobs(None, Sees::Everything, &PageRequest::first(10))
        .await
        .unwrap();
    assert_eq!(jobs.items.len(), 1);
}

async fn active_jobs_are_counted_by_kind(db: TestDb) {
    let (_dir, store) = db.split();
    for i in 0..3 {
        enqueue(&store, JobKind::Episode, i).await;
    }
    let done = enqueue(&store, JobKind::Episode, 9).await;
    enqueue(&store, JobKind::Tuning, 0).await;
    store.request_cancel(&done).await.unwrap();
    let claimed = store
        .claim(&[JobKind::Episode], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(claimed.record.status, JobStatus::Running);
    assert_eq!(store.count_active(JobKind::Episode).await.unwrap(), 3);
    assert_eq!(store.count_active(JobKind::Tuning).await.unwrap(), 1);
    assert_eq!(store.count_active(JobKind::Comparison).await.unwrap(), 0);
}

async fn claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds(db: TestDb) {
    let (_dir, store) = db.split();
    let low = enqueue(&store, JobKind::Episode, 0).await;
    let tuning = enqueue(&store, JobKind::Tuning, 1).await;
    let high = store
        .enqueue(
            JobKind::Episode,
            &json!({}),
            &EnqueueOptions {
                priority: 5,
                ..Default::default()
            },
        )
        .await
        .unwrap()
        .job
        .id;
    assert!(store.claim(&[], "w", LONG).await.unwrap().is_none());
    assert!(
        store
            .claim(&[JobKind::Comparison], "w", LONG)
            .await
            .unwrap()
            .is_none()
    );
    let order: Vec<String> = [
        store.claim(&[JobKind::Episode], "w", LONG).await.unwrap(),
        store.claim(&[JobKind::Episode], "w", LONG).await.unwrap(),
        store.claim(&[JobKind::Episode], "w", LONG).await.unwrap(),
    ]
    .into_iter()
    .flatten()
    .map(|c| c.record.id)
    .collect();
    assert_eq!(order, vec![high, low]);
    let last = store
        .claim(&JobKind::ALL, "w", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(last.record.id, tuning);
    assert_eq!((last.attempt, last.checkpoint), (1, None));
    assert_eq!(last.record.worker.as_deref(), Some("w"));
}

async fn claims_are_exclusive_under_concurrency(db: TestDb) {
    let (dir, store) = db.split();
    for i in 0..50 {
        enqueue(&store, JobKind::Episode, i).await;
    }
    let mut claimers = Vec::new();
    for w in 0..8 {
        // Each claimer has its own pool of connections on the same file.
        let own = dir.reopen().await;
        claimers.push(tokio::spawn(async move {
            let worker = format!("worker-{w}");
            let mut mine = Vec::new();
            while let Some(job) = own.claim(&[JobKind::Episode], &worker, LONG).await.unwrap() {
                assert!(
                    own.complete(&job.record.id, &job.lease_token, &json!({ "by": w }))
                        .await
                        .unwrap()
                );
                mine.push(job.record.id);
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
        (50, 50),
        "every job claimed exactly once"
    );
    let pool = raw(dir).await;
    assert_eq!(count(&pool, "SELECT COUNT(*) FROM jobs WHERE status = 'completed' AND attempts = 1 AND lease_token IS NULL").await, 50);
}

async fn an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write(db: TestDb) {
    let (_dir, store) = db.split();
    let id = enqueue(&store, JobKind::Episode, 0).await;
    let stale = store
        .claim(&[JobKind::Episode], "dead", SHORT)
        .await
        .unwrap()
        .unwrap();
    assert!(
        store
            .append_trajectory_chunk(&id, &stale.lease_token, 1, 0, 2, b"a\nb\n")
            .await
            .unwrap()
    );
    tokio::time::sleep(PAST_SHORT).await;
    assert_eq!(store.reap_expired().await.unwrap(), 1);
    let job = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(
        (job.status, job.attempts, job.lease_expires_at),
        (JobStatus::Queued, 1, None)
    );

    let fresh_claim = store
        .claim(&[JobKind::Episode], "alive", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(fresh_claim.attempt, 2);
    let t = &stale.lease_token;
    assert_eq!(
        store.heartbeat(&id, t, LONG, None).await.unwrap(),
        LeaseStatus::Lost
    );
    assert_eq!(
        store
            .checkpoint_generation(&id, t, &json!({}), &json!({}), &json!({}))
            .await
            .unwrap(),
        None
    );
    assert!(
        !store
            .append_trajectory_chunk(&id, t, 1, 1, 1, b"c\n")
            .await
            .unwrap()
    );
    assert!(!store.complete(&id, t, &json!("stale")).await.unwrap());
    assert!(!store.fail(&id, t, "stale").await.unwrap());
    assert!(!store.acknowledge_cancel(&id, t).await.unwrap());
    assert!(!store.release(&id, t).await.unwrap());
    assert_eq!(
        store
            .publish_chunks(&id, t, 0, &[json!({"stale": true})])
            .await
            .unwrap(),
        None
    );
    assert!(store.round_chunks(&id, 0).await.unwrap().is_empty());
    assert!(
        !store
            .complete_round(&id, t, &json!({"results": []}))
            .await
            .unwrap()
    );
    let controller = NewController {
        kind: "k".into(),
        params: json!({}),
        source: json!("builtin"),
        ..NewController::default()
    };
    assert_eq!(
        store
            .complete_tuning(&id, t, &json!({}), &controller)
            .await
            .unwrap(),
        None
    );

    assert!(
        store
            .complete(&id, &fresh_claim.lease_token, &json!("fresh"))
            .await
            .unwrap()
    );
    let job = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(
        (job.status, job.result),
        (JobStatus::Completed, Some(json!("fresh")))
    );
    assert!(job.finished_at.is_some());
}

async fn heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request(db: TestDb) {
    let (_dir, store) = db.split();
    let id = enqueue(&store, JobKind::Tuning, 0).await;
    let job = store
        .claim(&[JobKind::Tuning], "w", SHORT)
        .await
        .unwrap()
        .unwrap();
    let first_expiry = job.record.lease_expires_at.clone().unwrap();
    let progress =
        json!({ "generation": 3, "generations": 50, "best_fitness": 0.9, "mean_fitness": 0.4 });
    let status = store
        .heartbeat(&id, &job.lease_token, LONG, Some(&progress))
        .await
        .unwrap();
    assert_eq!(
        status,
        LeaseStatus::Held {
            cancel_requested: false
        }
    );
    let row = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(row.progress, Some(progress.clone()));
    assert!(row.lease_expires_at.unwrap() > first_expiry);
    // Outlive the first lease: the extended one keeps the job.
    tokio::time::sleep(PAST_SHORT).await;
    assert_eq!(store.reap_expired().await.unwrap(), 0);
    // A heartbeat without progress keeps the stored progress.
    store
        .heartbeat(&id, &job.lease_token, LONG, None)
        .await
        .unwrap();
    assert_eq!(
        store.get_job(&id).await.unwrap().unwrap().progress,
        Some(progress)
    );

    assert_eq!(
        store.request_cancel(&id).await.unwrap(),
        Some(JobStatus::Running)
    );
    let status = store
        .heartbeat(&id, &job.lease_token, LONG, None)
        .await
        .unwrap();
    assert_eq!(
        status,
        LeaseStatus::Held {
            cancel_requested: true
        }
    );
}

async fn a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges(
    db: TestDb,
) {
    let (dir, store) = db.split();
    let queued = enqueue(&store, JobKind::Tuning, 0).await;
    assert_eq!(
        store.request_cancel(&queued).await.unwrap(),
        Some(JobStatus::Cancelled)
    );
    let row = store.get_job(&queued).await.unwrap().unwrap();
    assert!(row.cancel_requested && row.finished_at.is_some());
    assert!(
        store
            .claim(&[JobKind::Tuning], "w", LONG)
            .await
            .unwrap()
            .is_none()
    );

    let running = enqueue(&store, JobKind::Tuning, 1).await;
    let job = store
        .claim(&[JobKind::Tuning], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    let t = &job.lease_token;
    store
        .checkpoint_generation(
            &running,
            t,
            &json!({ "generation": 1 }),
            &json!({ "population": [1.0] }),
            &json!({ "generation": 1 }),
        )
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        store.request_cancel(&running).await.unwrap(),
        Some(JobStatus::Running)
    );
    assert_eq!(
        store.get_job(&running).await.unwrap().unwrap().status,
        JobStatus::Running
    );
    assert!(store.acknowledge_cancel(&running, t).await.unwrap());
    let row = store.get_job(&running).await.unwrap().unwrap();
    assert_eq!(row.status, JobStatus::Cancelled);
    assert_eq!(row.progress, Some(json!({ "generation": 1 })));
    let pool = raw(dir).await;
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM job_checkpoints").await,
        1,
        "checkpoint kept"
    );

    // A finished job stays as it is; an unknown one is reported as such.
    assert_eq!(
        store.request_cancel(&running).await.unwrap(),
        Some(JobStatus::Cancelled)
    );
    let done = enqueue(&store, JobKind::Episode, 2).await;
    let job = store
        .claim(&[JobKind::Episode], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    store
        .complete(&done, &job.lease_token, &json!({}))
        .await
        .unwrap();
    assert_eq!(
        store.request_cancel(&done).await.unwrap(),
        Some(JobStatus::Completed)
    );
    assert!(
        !store
            .get_job(&done)
            .await
            .unwrap()
            .unwrap()
            .cancel_requested
    );
    assert_eq!(store.request_cancel("missing").await.unwrap(), None);
}

async fn a_job_whose_lease_keeps_expiring_fails_after_max_attempts(db: TestDb) {
    let (_dir, store) = db.split();
    let opts = EnqueueOptions {
        max_attempts: 2,
        ..Default::default()
    };
    let id = store
        .enqueue(JobKind::Episode, &json!({}), &opts)
        .await
        .unwrap()
        .job
        .id;
    for attempt in 1..=2 {
        let job = store
            .claim(&[JobKind::Episode], "crashy", SHORT)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(job.attempt, attempt);
        tokio::time::sleep(PAST_SHORT).await;
        assert_eq!(store.reap_expired().await.unwrap(), 1);
    }
    let row = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(row.status, JobStatus::Failed);
    let error = row.error.unwrap();
    assert!(error.contains("attempt 2 of 2"), "{error}");
    assert!(row.finished_at.is_some());
    assert!(
        store
            .claim(&[JobKind::Episode], "w", LONG)
            .await
            .unwrap()
            .is_none()
    );
}

async fn a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled(db: TestDb) {
    let (_dir, store) = db.split();
    let id = enqueue(&store, JobKind::Tuning, 0).await;
    store
        .claim(&[JobKind::Tuning], "dead", SHORT)
        .await
        .unwrap()
        .unwrap();
    store.request_cancel(&id).await.unwrap();
    tokio::time::sleep(PAST_SHORT).await;
    assert_eq!(store.reap_expired().await.unwrap(), 1);
    assert_eq!(
        store.get_job(&id).await.unwrap().unwrap().status,
        JobStatus::Cancelled
    );
}

async fn generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash(
    db: TestDb,
) {
    let (_dir, store) = db.split();
    let id = enqueue(&store, JobKind::Tuning, 0).await;
    let job = store
        .claim(&[JobKind::Tuning], "w", SHORT)
        .await
        .unwrap()
        .unwrap();
    for generation in 1..=5 {
        let event = json!({ "generation": generation, "best_fitness": generation as f64 / 10.0 });
        let state = json!({ "generation": generation, "population": [[0.1, 0.2], [0.3, 1e-17]] });
        let seq = store
            .checkpoint_generation(&id, &job.lease_token, &event, &state, &event)
            .await
            .unwrap();
        assert_eq!(seq, Some(generation));
    }
    // The last generation sent again (a retry whose first try committed,
    // its answer lost with the connection): stored already, no second event.
    let event = json!({ "generation": 5, "best_fitness": 0.5 });
    let state = json!({ "generation": 5, "population": [[0.1, 0.2], [0.3, 1e-17]] });
    let again = store
        .checkpoint_generation(&id, &job.lease_token, &event, &state, &event)
        .await
        .unwrap();
    assert_eq!(again, Some(5));
    let events = store.list_events(&id, None).await.unwrap();
    assert_eq!(
        events.iter().map(|e| e.seq).collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5]
    );
    assert!(events.iter().all(|e| e.event_type == "generation"));
    assert_eq!(events[4].data["best_fitness"], 0.5);
    let tail = store.list_events(&id, Some(3)).await.unwrap();
    assert_eq!(tail.iter().map(|e| e.seq).collect::<Vec<_>>(), vec![4, 5]);
    assert_eq!(
        store.get_job(&id).await.unwrap().unwrap().progress.unwrap()["generation"],
        5
    );

    // The worker dies; the next claim resumes from generation 5.
    tokio::time::sleep(PAST_SHORT).await;
    store.reap_expired().await.unwrap();
    let resumed = store
        .claim(&[JobKind::Tuning], "w2", LONG)
        .await
        .unwrap()
        .unwrap();
    let state = resumed.checkpoint.unwrap();
    assert_eq!(state["generation"], 5);
    assert_eq!(state["population"][1][1], 1e-17, "floats survive exactly");
    let note = store
        .append_event(&id, "resumed", &json!({ "from": 5 }))
        .await
        .unwrap();
    assert_eq!(note, 6);
    assert_eq!(store.list_events("missing", None).await.unwrap(), vec![]);
}

async fn completing_a_tuning_job_creates_its_controller_and_links_it(db: TestDb) {
    let (dir, store) = db.split();
    let id = enqueue(&store, JobKind::Tuning, 0).await;
    let job = store
        .claim(&[JobKind::Tuning], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    let controller = NewController {
        kind: "genetic_fuzzy".into(),
        params: json!({ "weights": [0.25, 0.75] }),
        source: json!({ "tuning_job": id }),
        ..NewController::default()
    };
    let created = store
        .complete_tuning(
            &id,
            &job.lease_token,
            &json!({ "best_fitness": 0.97 }),
            &controller,
        )
        .await
        .unwrap()
        .unwrap();
    assert_eq!(created.source, json!({ "tuning_job": id }));
    let row = store.get_job(&id).await.unwrap().unwrap();
    assert_eq!(row.status, JobStatus::Completed);
    assert_eq!(row.controller_id.as_deref(), Some(created.id.as_str()));
    assert_eq!(
        store.get_controller(&created.id).await.unwrap(),
        Some(created)
    );

    // A second completion (the lease is gone) stores no orphan controller.
    assert_eq!(
        store
            .complete_tuning(&id, &job.lease_token, &json!({}), &controller)
            .await
            .unwrap(),
        None
    );
    let pool = raw(dir).await;
    assert_eq!(count(&pool, "SELECT COUNT(*) FROM controllers").await, 1);
}

async fn trajectory_chunks_round_trip_in_order_while_the_episode_runs(db: TestDb) {
    let (_dir, store) = db.split();
    let id = enqueue(&store, JobKind::Episode, 0).await;
    let job = store
        .claim(&[JobKind::Episode], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(store.trajectory_summary(&id).await.unwrap(), None);
    let chunk = |seq: i64| format!("{{\"t\":{seq}}}\n").repeat(3).into_bytes();
    for seq in 0..10 {
        assert!(
            store
                .append_trajectory_chunk(&id, &job.lease_token, 1, seq, 3, &chunk(seq))
                .await
                .unwrap()
        );
    }
    // Read back in pages, as a live stream would.
    let mut read = Vec::new();
    loop {
        let from = read.len() as i64;
        let page = store.trajectory_chunks(&id, from, 4).await.unwrap();
        if page.is_empty() {
            break;
        }
        read.extend(page);
    }
    assert_eq!(
        read.iter().map(|c| c.seq).collect::<Vec<_>>(),
        (0..10).collect::<Vec<_>>()
    );
    assert!(
        read.iter()
            .all(|c| c.attempt == 1 && c.sample_count == 3 && c.bytes == chunk(c.seq))
    );
    let summary = store.trajectory_summary(&id).await.unwrap().unwrap();
    assert_eq!(
        (summary.attempt, summary.chunk_count, summary.sample_count),
        (1, 10, 30)
    );
    let bytes: usize = read.iter().map(|c| c.bytes.len()).sum();
    assert_eq!(summary.byte_count, bytes as i64);

    // Gaps, repeats and foreign attempts are refused.
    for (attempt, seq) in [(1, 11), (1, 3), (2, 10)] {
        let err = store
            .append_trajectory_chunk(&id, &job.lease_token, attempt, seq, 1, b"x\n")
            .await
            .unwrap_err();
        assert!(
            matches!(err, StoreError::Conflict(_)),
            "{attempt}/{seq}: {err:?}"
        );
    }
    // The last chunk sent again with its bytes (a retry whose first try
    // committed, its answer lost with the connection) is stored already;
    // with other bytes it is a conflict.
    assert!(
        store
            .append_trajectory_chunk(&id, &job.lease_token, 1, 9, 3, &chunk(9))
            .await
            .unwrap()
    );
    let err = store
        .append_trajectory_chunk(&id, &job.lease_token, 1, 9, 3, &chunk(8))
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Conflict(_)), "{err:?}");
    let again = store.trajectory_summary(&id).await.unwrap().unwrap();
    assert_eq!(again, summary, "nothing stored twice");
    assert_eq!(store.trajectory_chunks(&id, 9, 100).await.unwrap().len(), 1);
    assert_eq!(
        store.trajectory_chunks("missing", 0, 100).await.unwrap(),
        vec![]
    );
}

async fn a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks(db: TestDb) {
    let (dir, store) = db.split();
    let id = enqueue(&store, JobKind::Episode, 0).await;
    let first = store
        .claim(&[JobKind::Episode], "dead", SHORT)
        .await
        .unwrap()
        .unwrap();
    for seq in 0..3 {
        store
            .append_trajectory_chunk(&id, &first.lease_token, 1, seq, 2, b"old\nold\n")
            .await
            .unwrap();
    }
    tokio::time::sleep(PAST_SHORT).await;
    store.reap_expired().await.unwrap();
    let second = store
        .claim(&[JobKind::Episode], "alive", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(second.attempt, 2);
    assert_eq!(store.trajectory_chunks(&id, 0, 100).await.unwrap(), vec![]);
    assert_eq!(store.trajectory_summary(&id).await.unwrap(), None);
    for seq in 0..2 {
        assert!(
            store
                .append_trajectory_chunk(&id, &second.lease_token, 2, seq, 1, b"new\n")
                .await
                .unwrap()
        );
    }
    let chunks = store.trajectory_chunks(&id, 0, 100).await.unwrap();
    assert_eq!(chunks.len(), 2);
    assert!(chunks.iter().all(|c| c.attempt == 2 && c.bytes == b"new\n"));
    assert_eq!(
        store
            .trajectory_summary(&id)
            .await
            .unwrap()
            .unwrap()
            .sample_count,
        2
    );
    let pool = raw(dir).await;
    assert_eq!(
        count(
            &pool,
            "SELECT COUNT(*) FROM trajectory_chunks WHERE attempt = 1"
        )
        .await,
        0
    );
}

async fn a_transaction_dropped_without_commit_leaves_no_half_row(db: TestDb) {
    let (dir, store) = db.split();
    let id = enqueue(&store, JobKind::Episode, 0).await;
    let job = store
        .claim(&[JobKind::Episode], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    // What a process killed between the chunk and the summary would leave:
    // the transaction is never committed.
    let pool = raw(dir).await;
    on_raw!(pool, p => {
        let mut tx = p.begin().await.unwrap();
        sqlx::query("INSERT INTO trajectory_chunks (job_id, attempt, seq, sample_count, bytes) VALUES ($1, 1, 0, 5, $2)")
            .bind(&id)
            .bind(&b"\0"[..])
            .execute(&mut *tx)
            .await
            .unwrap();
        drop(tx);
    });
    assert_eq!(store.trajectory_chunks(&id, 0, 10).await.unwrap(), vec![]);
    assert_eq!(store.trajectory_summary(&id).await.unwrap(), None);
    // The store carries on from where the committed state is.
    assert!(
        store
            .append_trajectory_chunk(&id, &job.lease_token, 1, 0, 1, b"x\n")
            .await
            .unwrap()
    );
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM trajectory_chunks").await,
        1
    );
    let summary: (i64, i64) = on_raw!(pool, p => sqlx::query_as("SELECT chunk_count, sample_count FROM trajectories")
        .fetch_one(p)
        .await
        .unwrap());
    assert_eq!(summary, (1, 1));
}

#[test]
fn job_kinds_and_statuses_round_trip_through_their_stored_names() {
    for kind in JobKind::ALL {
        assert_eq!(JobKind::from_name(kind.as_str()), Some(kind));
    }
    for status in JobStatus::ALL {
        assert_eq!(JobStatus::from_name(status.as_str()), Some(status));
    }
    assert_eq!(JobKind::from_name("Episode"), None);
    assert!(JobStatus::Cancelled.is_terminal() && !JobStatus::Running.is_terminal());
}

// ------------------------------------------------------------------ retention

/// How a job of the retention tests ends.
#[derive(Clone, Copy)]
enum End {
    Complete,
    Fail,
    AcknowledgeCancel,
}

/// Enqueues a job, claims it (nothing else may be queued), gives it `chunks`
/// trajectory chunks of `chunk_bytes` bytes, two events and a checkpoint,
/// and ends it.
async fn finished_job(
    store: &Store,
    kind: JobKind,
    end: End,
    chunks: i64,
    chunk_bytes: usize,
) -> String {
    let id = enqueue(store, kind, 0).await;
    let job = store.claim(&[kind], "w", LONG).await.unwrap().unwrap();
    assert_eq!(job.record.id, id);
    let t = &job.lease_token;
    let bytes = vec![b'x'; chunk_bytes];
    for seq in 0..chunks {
        assert!(
            store
                .append_trajectory_chunk(&id, t, 1, seq, 1, &bytes)
                .await
                .unwrap()
        );
    }
    store
        .checkpoint_generation(
            &id,
            t,
            &json!({ "g": 1 }),
            &json!({ "p": [1.0] }),
            &json!({}),
        )
        .await
        .unwrap()
        .unwrap();
    store.append_event(&id, "note", &json!({})).await.unwrap();
    let ended = match end {
        End::Complete => store.complete(&id, t, &json!({ "ok": true })).await,
        End::Fail => store.fail(&id, t, "boom").await,
        End::AcknowledgeCancel => {
            store.request_cancel(&id).await.unwrap();
            store.acknowledge_cancel(&id, t).await
        }
    };
    assert!(ended.unwrap());
    id
}

/// Rows of `table` that belong to `id` (the API cannot see rows of a
/// deleted job, which is the point).
async fn rows_of(pool: &Raw, table: &str, id: &str) -> i64 {
    let sql = match table {
        "trajectory_chunks" => "SELECT COUNT(*) FROM trajectory_chunks WHERE job_id = $1",
        "trajectories" => "SELECT COUNT(*) FROM trajectories WHERE job_id = $1",
        "job_events" => "SELECT COUNT(*) FROM job_events WHERE job_id = $1",
        "job_checkpoints" => "SELECT COUNT(*) FROM job_checkpoints WHERE job_id = $1",
        other => panic!("no job table {other}"),
    };
    on_raw!(pool, p => sqlx::query_scalar(sql)
        .bind(id)
        .fetch_one(p)
        .await
        .expect("count query"))
}

/// Waits until the millisecond clock has moved on, so the next timestamp
/// sorts strictly after the previous one.
async fn next_millisecond() {
    tokio::time::sleep(Duration::from_millis(3)).await;
}

async fn retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows(
    db: TestDb,
) {
    let (dir, store) = db.split();
    let pool = raw(dir).await;
    let scenario = store
        .insert_scenario(&Owner::default(), Some("kept"), &json!({ "obstacles": [] }))
        .await
        .unwrap();
    let completed = finished_job(&store, JobKind::Episode, End::Complete, 3, 10).await;
    let failed = finished_job(&store, JobKind::Episode, End::Fail, 2, 10).await;
    let cancelled = finished_job(&store, JobKind::Episode, End::AcknowledgeCancel, 1, 10).await;
    let queued_then_cancelled = enqueue(&store, JobKind::Episode, 1).await;
    store.request_cancel(&queued_then_cancelled).await.unwrap();
    // A tuning job that made a controller.
    let tuning = enqueue(&store, JobKind::Tuning, 0).await;
    let job = store
        .claim(&[JobKind::Tuning], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    let controller = store
        .complete_tuning(
            &tuning,
            &job.lease_token,
            &json!({}),
            &NewController {
                kind: "genetic_fuzzy".into(),
                params: json!({}),
                source: json!({ "tuning_job": tuning }),
                ..NewController::default()
            },
        )
        .await
        .unwrap()
        .unwrap();
    // Queued and running jobs, older than the cutoff too.
    let running = enqueue(&store, JobKind::Episode, 2).await;
    let running_job = store
        .claim(&[JobKind::Episode], "w", LONG)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(running_job.record.id, running);
    store
        .append_trajectory_chunk(&running, &running_job.lease_token, 1, 0, 1, b"r\n")
        .await
        .unwrap();
    let queued = enqueue(&store, JobKind::Episode, 3).await;
    // Even with a finish time (which they never have) they are not finished.
    on_raw!(pool, p => sqlx::query("UPDATE jobs SET finished_at = '2000-01-01T00:00:00.000Z' WHERE id IN ($1, $2)")
        .bind(&running)
        .bind(&queued)
        .execute(p)
        .await
        .unwrap()
        .rows_affected());

    next_millisecond().await;
    let cutoff = culdesac::store::timestamp_before(Duration::ZERO);
    next_millisecond().await;
    let recent = {
        // A tuning job: the queued episode is not claimed instead.
        let recent = enqueue(&store, JobKind::Tuning, 4).await;
        let job = store
            .claim(&[JobKind::Tuning], "w", LONG)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(job.record.id, recent);
        store
            .complete(&recent, &job.lease_token, &json!({}))
            .await
            .unwrap();
        recent
    };
    assert!(
        store
            .get_job(&recent)
            .await
            .unwrap()
            .unwrap()
            .finished_at
            .unwrap()
            > cutoff
    );

    // Batches of 2, oldest first.
    let mut first = store.delete_finished_before(&cutoff, 2).await.unwrap();
    first.sort();
    let mut oldest = vec![completed.clone(), failed.clone()];
    oldest.sort();
    assert_eq!(first, oldest);
    let mut rest = store.delete_finished_before(&cutoff, 500).await.unwrap();
    rest.sort();
    let mut expected = vec![
        cancelled.clone(),
        queued_then_cancelled.clone(),
        tuning.clone(),
    ];
    expected.sort();
    assert_eq!(rest, expected);
    assert_eq!(
        store.delete_finished_before(&cutoff, 500).await.unwrap(),
        Vec::<String>::new()
    );

    for id in [
        &completed,
        &failed,
        &cancelled,
        &queued_then_cancelled,
        &tuning,
    ] {
        assert_eq!(store.get_job(id).await.unwrap(), None, "{id} deleted");
        assert_eq!(store.list_events(id, None).await.unwrap(), vec![]);
        for table in [
            "trajectory_chunks",
            "trajectories",
            "job_events",
            "job_checkpoints",
        ] {
            assert_eq!(rows_of(&pool, table, id).await, 0, "{table} of {id}");
        }
    }
    for id in [&running, &queued, &recent] {
        assert!(store.get_job(id).await.unwrap().is_some(), "{id} kept");
    }
    assert_eq!(
        store
            .trajectory_chunks(&running, 0, 10)
            .await
            .unwrap()
            .len(),
        1
    );
    assert_eq!(
        store.get_controller(&controller.id).await.unwrap(),
        Some(controller),
        "the tuning job's controller stays"
    );
    assert_eq!(
        store.get_scenario(&scenario.id).await.unwrap(),
        Some(scenario)
    );
    // A batch of 0 is read as 1; a cutoff before everything deletes nothing.
    let later = culdesac::store::timestamp_before(Duration::ZERO);
    assert_eq!(
        store
            .delete_finished_before("2000-01-01T00:00:00.000Z", 9)
            .await
            .unwrap()
            .len(),
        0
    );
    assert_eq!(
        store.delete_finished_before(&later, 0).await.unwrap(),
        vec![recent]
    );
}

async fn a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job(db: TestDb) {
    let (dir, store) = db.split();
    let pool = raw(dir).await;
    // Three jobs of just over half the budget each: one per batch.
    let chunk = 1024 * 1024;
    let chunks = culdesac::store::MAX_DELETE_BYTES / chunk as i64 / 2 + 1;
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(finished_job(&store, JobKind::Episode, End::Complete, chunks, chunk).await);
    }
    let small = finished_job(&store, JobKind::Episode, End::Complete, 1, 10).await;
    next_millisecond().await;
    let cutoff = culdesac::store::timestamp_before(Duration::ZERO);
    assert_eq!(
        store.delete_finished_before(&cutoff, 500).await.unwrap(),
        vec![ids[0].clone()]
    );
    assert_eq!(
        store.delete_finished_before(&cutoff, 500).await.unwrap(),
        vec![ids[1].clone()]
    );
    // The last large one and the small one fit together.
    let mut last = store.delete_finished_before(&cutoff, 500).await.unwrap();
    last.sort();
    let mut expected = vec![ids[2].clone(), small];
    expected.sort();
    assert_eq!(last, expected);
    assert_eq!(
        count(&pool, "SELECT COUNT(*) FROM trajectory_chunks").await,
        0
    );
    assert_eq!(count(&pool, "SELECT COUNT(*) FROM jobs").await, 0);
}

#[test]
fn retention_cutoffs_are_stored_timestamps() {
    let now = culdesac::store::timestamp_before(Duration::ZERO);
    let day = culdesac::store::timestamp_before(Duration::from_secs(86_400));
    assert_eq!(now.len(), "2026-12-13T19:10:00.123Z".len());
    assert!(day < now);
    let forever = culdesac::store::timestamp_before(Duration::MAX);
    assert_eq!(forever, "0000-01-01T00:00:00.000Z");
}

/// Admission with a per-owner quota cannot overshoot: 12 concurrent
/// submissions by one owner against a quota of 3 admit exactly 3, another
/// owner is not affected, and the refusals store nothing.
async fn concurrent_admissions_never_exceed_an_owners_quota(db: TestDb) {
    use culdesac::store::{Admission, Admitted, Quota, QuotaScope, Quotas};
    let (_dir, store) = db.split();
    let quotas = Quotas {
        active_jobs: Some(3),
        ..Quotas::default()
    };
    let alice = Owner {
        name: Some("alice".into()),
        key_id: Some("k-alice".into()),
    };
    let mut tasks = Vec::new();
    for i in 0..12 {
        let (store, quotas, alice) = (store.clone(), quotas.clone(), alice.clone());
        tasks.push(tokio::spawn(async move {
            let admission = Admission {
                capacity: 1000,
                owner: &alice,
                owner_quotas: Some(&quotas),
                server_quotas: &Quotas::default(),
                steps: 0,
            };
            store
                .admit(JobKind::Episode, &json!({ "i": i }), &admission)
                .await
                .unwrap()
        }));
    }
    let mut admitted = 0;
    for task in tasks {
        match task.await.unwrap() {
            Admitted::Job(job) => {
                assert_eq!(job.owner, alice);
                admitted += 1;
            }
            Admitted::OverQuota(r) => {
                assert_eq!(
                    (r.quota, r.scope, r.limit, r.used),
                    (Quota::ActiveJobs, QuotaScope::Owner, 3, 3)
                );
            }
            Admitted::QueueFull => panic!("the queue has room"),
        }
    }
    assert_eq!(admitted, 3);
    let page = PageRequest {
        limit: 100,
        cursor: None,
    };
    let all = store
        .list_jobs(None, Sees::Everything, &page)
        .await
        .unwrap();
    assert_eq!(all.items.len(), 3, "refusals store nothing");
    let mine = store
        .list_jobs(None, Sees::Owner(Some("alice")), &page)
        .await
        .unwrap();
    assert_eq!(mine.items.len(), 3);
    let nobody = store
        .list_jobs(None, Sees::Owner(None), &page)
        .await
        .unwrap();
    assert!(nobody.items.is_empty());
    // Bob has his own quota.
    let bob = Owner {
        name: Some("bob".into()),
        key_id: None,
    };
    let admission = Admission {
        capacity: 1000,
        owner: &bob,
        owner_quotas: Some(&quotas),
        server_quotas: &Quotas::default(),
        steps: 0,
    };
    let got = store
        .admit(JobKind::Tuning, &json!({}), &admission)
        .await
        .unwrap();
    assert!(matches!(got, Admitted::Job(_)));
    // The server's quota counts everyone's.
    let server = Quotas {
        active_jobs: Some(4),
        ..Quotas::default()
    };
    let admission = Admission {
        server_quotas: &server,
        ..admission
    };
    match store
        .admit(JobKind::Tuning, &json!({}), &admission)
        .await
        .unwrap()
    {
        Admitted::OverQuota(r) => {
            assert_eq!((r.scope, r.limit, r.used), (QuotaScope::Server, 4, 4))
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        store
            .usage(Sees::Owner(Some("alice")))
            .await
            .unwrap()
            .active_jobs,
        3
    );
}

/// Every test above on a SQLite file.
mod sqlite {
    use super::TestDb;

    #[tokio::test]
    async fn migrations_apply_on_a_fresh_file_and_reopening_is_idempotent() {
        super::migrations_apply_on_a_fresh_file_and_reopening_is_idempotent(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn the_database_runs_in_wal_mode_with_foreign_keys_enforced() {
        super::the_database_runs_in_wal_mode_with_foreign_keys_enforced(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps() {
        super::scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added() {
        super::rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn rows_with_uuid_v4_ids_from_before_page_with_the_new_ones() {
        super::rows_with_uuid_v4_ids_from_before_page_with_the_new_ones(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn a_foreign_cursor_is_rejected_and_page_sizes_are_clamped() {
        super::a_foreign_cursor_is_rejected_and_page_sizes_are_clamped(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn controllers_round_trip_and_page_newest_first() {
        super::controllers_round_trip_and_page_newest_first(TestDb::sqlite().await).await;
    }

    #[tokio::test]
    async fn jobs_are_listed_newest_first_and_filtered_by_kind() {
        super::jobs_are_listed_newest_first_and_filtered_by_kind(TestDb::sqlite().await).await;
    }

    #[tokio::test]
    async fn an_idempotency_key_returns_the_first_job_and_rejects_a_different_request() {
        super::an_idempotency_key_returns_the_first_job_and_rejects_a_different_request(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn active_jobs_are_counted_by_kind() {
        super::active_jobs_are_counted_by_kind(TestDb::sqlite().await).await;
    }

    #[tokio::test]
    async fn claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds() {
        super::claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn claims_are_exclusive_under_concurrency() {
        super::claims_are_exclusive_under_concurrency(TestDb::sqlite().await).await;
    }

    #[tokio::test]
    async fn an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write() {
        super::an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request() {
        super::heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges() {
        super::a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn a_job_whose_lease_keeps_expiring_fails_after_max_attempts() {
        super::a_job_whose_lease_keeps_expiring_fails_after_max_attempts(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled() {
        super::a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash() {
        super::generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn completing_a_tuning_job_creates_its_controller_and_links_it() {
        super::completing_a_tuning_job_creates_its_controller_and_links_it(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn trajectory_chunks_round_trip_in_order_while_the_episode_runs() {
        super::trajectory_chunks_round_trip_in_order_while_the_episode_runs(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks() {
        super::a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn a_transaction_dropped_without_commit_leaves_no_half_row() {
        super::a_transaction_dropped_without_commit_leaves_no_half_row(TestDb::sqlite().await)
            .await;
    }

    #[tokio::test]
    async fn retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows() {
        super::retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job() {
        super::a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job(
            TestDb::sqlite().await,
        )
        .await;
    }

    #[tokio::test]
    async fn concurrent_admissions_never_exceed_an_owners_quota() {
        super::concurrent_admissions_never_exceed_an_owners_quota(TestDb::sqlite().await).await;
    }
}

/// Every test above on a fresh PostgreSQL database.
mod postgres {
    use super::TestDb;

    #[tokio::test]
    async fn migrations_apply_on_a_fresh_file_and_reopening_is_idempotent() {
        if let Some(db) =
            TestDb::postgres("migrations_apply_on_a_fresh_file_and_reopening_is_idempotent").await
        {
            super::migrations_apply_on_a_fresh_file_and_reopening_is_idempotent(db).await;
        }
    }

    #[tokio::test]
    async fn the_database_runs_in_wal_mode_with_foreign_keys_enforced() {
        if let Some(db) =
            TestDb::postgres("the_database_runs_in_wal_mode_with_foreign_keys_enforced").await
        {
            super::the_database_runs_in_wal_mode_with_foreign_keys_enforced(db).await;
        }
    }

    #[tokio::test]
    async fn scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps() {
        if let Some(db) = TestDb::postgres(
            "scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps",
        )
        .await
        {
            super::scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps(db).await;
        }
    }

    #[tokio::test]
    async fn rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added() {
        if let Some(db) = TestDb::postgres(
            "rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added",
        )
        .await
        {
            super::rows_of_one_millisecond_page_without_duplicates_or_gaps_while_rows_are_added(db)
                .await;
        }
    }

    #[tokio::test]
    async fn rows_with_uuid_v4_ids_from_before_page_with_the_new_ones() {
        if let Some(db) =
            TestDb::postgres("rows_with_uuid_v4_ids_from_before_page_with_the_new_ones").await
        {
            super::rows_with_uuid_v4_ids_from_before_page_with_the_new_ones(db).await;
        }
    }

    #[tokio::test]
    async fn a_foreign_cursor_is_rejected_and_page_sizes_are_clamped() {
        if let Some(db) =
            TestDb::postgres("a_foreign_cursor_is_rejected_and_page_sizes_are_clamped").await
        {
            super::a_foreign_cursor_is_rejected_and_page_sizes_are_clamped(db).await;
        }
    }

    #[tokio::test]
    async fn controllers_round_trip_and_page_newest_first() {
        if let Some(db) = TestDb::postgres("controllers_round_trip_and_page_newest_first").await {
            super::controllers_round_trip_and_page_newest_first(db).await;
        }
    }

    #[tokio::test]
    async fn jobs_are_listed_newest_first_and_filtered_by_kind() {
        if let Some(db) =
            TestDb::postgres("jobs_are_listed_newest_first_and_filtered_by_kind").await
        {
            super::jobs_are_listed_newest_first_and_filtered_by_kind(db).await;
        }
    }

    #[tokio::test]
    async fn an_idempotency_key_returns_the_first_job_and_rejects_a_different_request() {
        if let Some(db) = TestDb::postgres(
            "an_idempotency_key_returns_the_first_job_and_rejects_a_different_request",
        )
        .await
        {
            super::an_idempotency_key_returns_the_first_job_and_rejects_a_different_request(db)
                .await;
        }
    }

    #[tokio::test]
    async fn active_jobs_are_counted_by_kind() {
        if let Some(db) = TestDb::postgres("active_jobs_are_counted_by_kind").await {
            super::active_jobs_are_counted_by_kind(db).await;
        }
    }

    #[tokio::test]
    async fn claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds() {
        if let Some(db) = TestDb::postgres(
            "claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds",
        )
        .await
        {
            super::claims_take_the_highest_priority_then_the_oldest_job_of_the_wanted_kinds(db)
                .await;
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn claims_are_exclusive_under_concurrency() {
        if let Some(db) = TestDb::postgres("claims_are_exclusive_under_concurrency").await {
            super::claims_are_exclusive_under_concurrency(db).await;
        }
    }

    #[tokio::test]
    async fn an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write() {
        if let Some(db) =
            TestDb::postgres("an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write")
                .await
        {
            super::an_expired_lease_is_requeued_and_the_stale_token_can_no_longer_write(db).await;
        }
    }

    #[tokio::test]
    async fn heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request() {
        if let Some(db) = TestDb::postgres(
            "heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request",
        )
        .await
        {
            super::heartbeats_extend_the_lease_store_progress_and_report_a_cancel_request(db).await;
        }
    }

    #[tokio::test]
    async fn a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges() {
        if let Some(db) = TestDb::postgres(
            "a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges",
        )
        .await
        {
            super::a_queued_job_is_cancelled_at_once_and_a_running_one_when_its_worker_acknowledges(db).await;
        }
    }

    #[tokio::test]
    async fn a_job_whose_lease_keeps_expiring_fails_after_max_attempts() {
        if let Some(db) =
            TestDb::postgres("a_job_whose_lease_keeps_expiring_fails_after_max_attempts").await
        {
            super::a_job_whose_lease_keeps_expiring_fails_after_max_attempts(db).await;
        }
    }

    #[tokio::test]
    async fn a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled() {
        if let Some(db) =
            TestDb::postgres("a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled").await
        {
            super::a_dead_worker_with_a_pending_cancel_leaves_its_job_cancelled(db).await;
        }
    }

    #[tokio::test]
    async fn generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash() {
        if let Some(db) = TestDb::postgres(
            "generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash",
        )
        .await
        {
            super::generations_store_event_checkpoint_and_progress_together_and_resume_after_a_crash(db).await;
        }
    }

    #[tokio::test]
    async fn completing_a_tuning_job_creates_its_controller_and_links_it() {
        if let Some(db) =
            TestDb::postgres("completing_a_tuning_job_creates_its_controller_and_links_it").await
        {
            super::completing_a_tuning_job_creates_its_controller_and_links_it(db).await;
        }
    }

    #[tokio::test]
    async fn trajectory_chunks_round_trip_in_order_while_the_episode_runs() {
        if let Some(db) =
            TestDb::postgres("trajectory_chunks_round_trip_in_order_while_the_episode_runs").await
        {
            super::trajectory_chunks_round_trip_in_order_while_the_episode_runs(db).await;
        }
    }

    #[tokio::test]
    async fn a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks() {
        if let Some(db) = TestDb::postgres(
            "a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks",
        )
        .await
        {
            super::a_new_attempt_starts_an_empty_trajectory_without_the_old_attempts_chunks(db)
                .await;
        }
    }

    #[tokio::test]
    async fn a_transaction_dropped_without_commit_leaves_no_half_row() {
        if let Some(db) =
            TestDb::postgres("a_transaction_dropped_without_commit_leaves_no_half_row").await
        {
            super::a_transaction_dropped_without_commit_leaves_no_half_row(db).await;
        }
    }

    #[tokio::test]
    async fn retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows() {
        if let Some(db) = TestDb::postgres(
            "retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows",
        )
        .await
        {
            super::retention_deletes_only_terminal_jobs_finished_before_the_cutoff_with_all_their_rows(db).await;
        }
    }

    #[tokio::test]
    async fn a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job() {
        if let Some(db) = TestDb::postgres(
            "a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job",
        )
        .await
        {
            super::a_retention_batch_stops_at_its_byte_budget_but_always_deletes_one_job(db).await;
        }
    }

    #[tokio::test]
    async fn concurrent_admissions_never_exceed_an_owners_quota() {
        if let Some(db) =
            TestDb::postgres("concurrent_admissions_never_exceed_an_owners_quota").await
        {
            super::concurrent_admissions_never_exceed_an_owners_quota(db).await;
        }
    }
}
