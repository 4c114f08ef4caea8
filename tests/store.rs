//! The storage layer and job queue against a real SQLite file.
//!
//! Each test opens a fresh file in a temporary directory. Guarantees are
//! checked through the `Store` API and, where the API cannot see them (rows
//! that must be gone, migration bookkeeping), with plain SQL on a separate
//! connection, as a trusted queue is checked after killing its workers.

use std::path::Path;

use culdesac::store::{NewController, PageRequest, Store, StoreError};
use serde_json::json;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use tempfile::TempDir;

async fn fresh() -> (TempDir, Store) {
    let dir = tempfile::tempdir().expect("temporary directory");
    let store = Store::open(&dir.path().join("culdesac.db"))
        .await
        .expect("open store");
    (dir, store)
}

/// A plain connection pool on the same file, for checks the API cannot make.
async fn raw(dir: &TempDir) -> SqlitePool {
    SqlitePool::connect_with(SqliteConnectOptions::new().filename(db_path(dir.path())))
        .await
        .expect("raw connection")
}

fn db_path(dir: &Path) -> std::path::PathBuf {
    dir.join("culdesac.db")
}

async fn count(pool: &SqlitePool, sql: &'static str) -> i64 {
    sqlx::query_scalar(sql)
        .fetch_one(pool)
        .await
        .expect("count query")
}

#[tokio::test]
async fn migrations_apply_on_a_fresh_file_and_reopening_is_idempotent() {
    let (dir, store) = fresh().await;
    store.ping().await.unwrap();
    let scenario = store
        .insert_scenario(Some("trap"), &json!({ "obstacles": [] }))
        .await
        .unwrap();
    store.close().await;

    let again = Store::open(&db_path(dir.path())).await.unwrap();
    let back = again.get_scenario(&scenario.id).await.unwrap();
    assert_eq!(back, Some(scenario));
    let pool = raw(&dir).await;
    let applied = count(&pool, "SELECT COUNT(*) FROM _sqlx_migrations WHERE success").await;
    let files = std::fs::read_dir("migrations").unwrap().count() as i64;
    assert_eq!(applied, files, "each migration applied once");
}

#[tokio::test]
async fn the_database_runs_in_wal_mode_with_foreign_keys_enforced() {
    let (dir, store) = fresh().await;
    let settings = store.settings().await.unwrap();
    assert_eq!(settings.journal_mode, "wal");
    assert_eq!(settings.synchronous, "normal");
    assert!(settings.foreign_keys);
    assert!(!settings.busy_timeout.is_zero());
    // WAL is a property of the file: a plain connection sees it too.
    let pool = raw(&dir).await;
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(mode, "wal");
}

#[tokio::test]
async fn scenarios_round_trip_and_page_newest_first_without_duplicates_or_gaps() {
    let (_dir, store) = fresh().await;
    let mut inserted = Vec::new();
    for i in 0..23 {
        let name = (i % 2 == 0).then(|| format!("scenario {i}"));
        let record = store
            .insert_scenario(name.as_deref(), &json!({ "i": i, "x": 0.1 + i as f64 }))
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
        let got = store.list_scenarios(&page).await.unwrap();
        assert!(got.items.len() <= 5);
        seen.extend(got.items);
        // A scenario added mid-way belongs to the first page, not to later ones.
        if seen.len() == 5 {
            store
                .insert_scenario(None, &json!({ "late": true }))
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
}

#[tokio::test]
async fn a_foreign_cursor_is_rejected_and_page_sizes_are_clamped() {
    let (_dir, store) = fresh().await;
    for i in 0..3 {
        store
            .insert_scenario(None, &json!({ "i": i }))
            .await
            .unwrap();
    }
    let err = store
        .list_scenarios(&PageRequest::after(10, "not-a-cursor"))
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::InvalidCursor), "{err:?}");
    let zero = store.list_scenarios(&PageRequest::first(0)).await.unwrap();
    assert_eq!(zero.items.len(), 1, "a limit of 0 is clamped to 1");
    assert!(zero.next_cursor.is_some());
    let huge = store
        .list_scenarios(&PageRequest::first(10_000))
        .await
        .unwrap();
    assert_eq!((huge.items.len(), huge.next_cursor), (3, None));
}

#[tokio::test]
async fn controllers_round_trip_and_page_newest_first() {
    let (_dir, store) = fresh().await;
    let mut inserted = Vec::new();
    for i in 0..7 {
        let controller = NewController {
            kind: "genetic_fuzzy".into(),
            params: json!({ "gains": [i, 0.5, 1e-3] }),
            source: json!("builtin"),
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
        .list_controllers(&PageRequest::first(4))
        .await
        .unwrap();
    let cursor = first.next_cursor.clone().unwrap();
    let second = store
        .list_controllers(&PageRequest::after(4, cursor))
        .await
        .unwrap();
    assert_eq!(second.next_cursor, None);
    let mut expected = inserted.clone();
    expected.sort_by(|a, b| (&b.created_at, &b.id).cmp(&(&a.created_at, &a.id)));
    assert_eq!([first.items, second.items].concat(), expected);
}
