//! Storage and the durable job queue: the only place in culdesac that writes SQL.
//!
//! Everything the service keeps — user scenarios, controllers, jobs (episodes,
//! tuning runs, later comparisons), their event logs, GA checkpoints and
//! episode trajectories — lives in one SQLite file behind the [`Store`] type.
//! The rest of the program calls its async methods and never sees a query.
//!
//! # Invariants
//!
//! * **Only `store` writes SQL.** No other module builds a query or holds the
//!   pool; [`Store`] does not hand it out. This is what makes a second backend
//!   possible (below) and keeps every multi-row change reviewable here.
//! * **No half-written rows.** A change that touches more than one row (claim
//!   plus discarding an old attempt's chunks, a GA generation's event plus
//!   checkpoint plus progress, a finished tuning run plus its controller, a
//!   chunk plus the trajectory summary) runs in one transaction. A process
//!   killed part-way leaves the state from before the transaction.
//! * **Read-then-write transactions start with `BEGIN IMMEDIATE`**, which takes
//!   SQLite's write lock up front and so waits on the busy timeout. A deferred
//!   `BEGIN` that reads and then writes can fail with `SQLITE_BUSY_SNAPSHOT`,
//!   which ignores the busy timeout. Single-statement writes run in autocommit
//!   mode, which takes the write lock before reading and is atomic by itself.
//! * **The lease token guards every write a worker makes.** A claim stores a
//!   fresh random token; heartbeat, checkpoint, chunk append, completion,
//!   failure and cancel acknowledgement all match `id AND lease_token AND
//!   status = 'running'`. Once the reaper has requeued a job (its lease expired)
//!   the old token matches nothing, so a worker that was presumed dead cannot
//!   overwrite the new owner's work. An expired lease that has not been reaped
//!   yet is still held: the reaper, not the clock, takes a lease away.
//! * **The database row is the source of truth.** In-process channels may wake
//!   readers sooner, but a restart recovers everything from the file: running
//!   jobs of a killed process are requeued by [`Store::reap_expired`] and resume
//!   from their last checkpoint (returned by [`Store::claim`]).
//!
//! # Conventions
//!
//! * Ids are UUIDv7 strings generated here, with the row's `created_at`, from
//!   one reading of a per-process clock that never goes back and counts within
//!   a millisecond; both are taken inside the inserting transaction, after
//!   `BEGIN IMMEDIATE` has the write lock. So within a process, a row
//!   committed later sorts strictly after every earlier one by
//!   `(created_at, id)`, also in the same millisecond: newest first is commit
//!   order, and a list being paged only grows at its head. Rows stored by
//!   earlier versions keep their UUIDv4 ids; the order of `(created_at, id)`
//!   pages them as before (within one of their milliseconds, by the random
//!   id). Lease tokens stay UUIDv4: random, and not a sort key.
//! * Timestamps are RFC 3339 UTC text with exactly three fractional digits
//!   (`2026-12-13T19:10:00.123Z`), taken from the application clock, so text
//!   order is time order and the same values work in PostgreSQL.
//! * Lists are newest first with keyset pagination on `(created_at, id)`; the
//!   cursor is opaque (see [`Cursor`]).
//! * Placeholders are `$1, $2, …`, which SQLite (through sqlx) and PostgreSQL
//!   both read.
//!
//! # A PostgreSQL backend
//!
//! The public surface is the set of methods on [`Store`]; callers depend on
//! nothing else. A PostgreSQL backend would turn the `pool` field into an enum
//! (`Sqlite(SqlitePool)` / `Postgres(PgPool)`) chosen by [`Store::open`]'s
//! caller, and each method would dispatch to a per-backend module with the same
//! function names. The SQL is written to need few changes: the claim's inner
//! `SELECT` gains `FOR UPDATE SKIP LOCKED` (what lets many worker processes
//! share the queue), `BEGIN IMMEDIATE` becomes `BEGIN` with row locks taken by
//! `SELECT … FOR UPDATE`, `json_each($1)` in the claim becomes `= ANY($1)`, and
//! JSON columns may become `jsonb`. Row values, `RETURNING`, `ON CONFLICT`
//! and the text timestamps are common to both.

/// The `jobs` columns that `jobs::from_row` reads, for `SELECT` and
/// `RETURNING` lists (a macro so that `concat!` keeps the SQL `&'static str`).
macro_rules! job_columns {
    () => {
        "id, kind, status, payload, result, error, progress, priority, attempts, max_attempts, \
         cancel_requested, idempotency_key, lease_owner, lease_expires_at, controller_id, \
         created_at, started_at, finished_at, updated_at, owner, owner_key"
    };
}

mod admission;
mod clock;
mod controllers;
mod deletion;
mod error;
mod events;
mod jobs;
mod keys;
mod lease;
mod owners;
mod page;
mod retention;
mod scenarios;
mod stats;
mod trajectories;

use std::path::Path;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::migrate::Migrator;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

pub use admission::{Admission, Admitted, Quota, QuotaRefusal, QuotaScope, Quotas, Usage};
pub use controllers::{ControllerRecord, NewController};
pub use deletion::Removal;
pub use error::StoreError;
pub use events::EventRecord;
pub use jobs::{EnqueueOptions, Enqueued, JobKind, JobRecord, JobStatus};
pub use keys::{KeyRecord, Scope};
pub use lease::{ClaimedJob, LeaseStatus, LeaseToken};
pub use owners::{Owner, Sees};
pub use page::{Cursor, MAX_CURSOR_LEN, MAX_PAGE_LIMIT, Page, PageRequest, Position};
pub use retention::{MAX_DELETE_BYTES, timestamp_before};
pub use scenarios::ScenarioRecord;
pub use trajectories::{Chunk, MAX_CHUNKS_PER_READ, TrajectorySummary};

/// The embedded migrations (`migrations/` at build time).
static MIGRATOR: Migrator = sqlx::migrate!();

/// How long a statement waits for SQLite's write lock before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Connections in the pool. SQLite in WAL mode serves many readers beside one
/// writer; writers queue on the busy timeout.
const MAX_CONNECTIONS: u32 = 8;

/// SQLite settings in force, as reported by [`Store::settings`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StoreSettings {
    /// `"wal"` once the store is open.
    pub journal_mode: String,
    /// `"normal"`: WAL makes it durable across process crashes; a power loss
    /// may lose the last commits but never corrupts the file.
    pub synchronous: String,
    /// Foreign keys are enforced.
    pub foreign_keys: bool,
    /// How long a statement waits for the write lock.
    pub busy_timeout: Duration,
}

/// Handle to the database: cheap to clone (it wraps a connection pool), safe to
/// share between tasks. See the [module docs](self) for its invariants.
#[derive(Clone, Debug)]
pub struct Store {
    pool: SqlitePool,
}

impl Store {
    /// Opens (creating it if missing) the SQLite file at `path`, sets WAL mode,
    /// `synchronous = NORMAL`, foreign keys and the busy timeout on every
    /// connection, and applies the embedded migrations. Re-opening an
    /// up-to-date file applies nothing.
    ///
    /// Open one `Store` per process and clone it; the first open of a new file
    /// should not race another process's first open (both would try to apply
    /// the migrations).
    pub async fn open(path: &Path) -> Result<Store, StoreError> {
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        let pool = SqlitePoolOptions::new()
            .max_connections(MAX_CONNECTIONS)
            .connect_with(options)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Store { pool })
    }

    /// Checks that the database answers (for `/readyz`).
    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    /// The connection settings as SQLite reports them, for diagnostics and
    /// tests (journal mode is a property of the file, the rest of each
    /// connection; all are read on one pooled connection).
    pub async fn settings(&self) -> Result<StoreSettings, StoreError> {
        let mut conn = self.pool.acquire().await?;
        let journal_mode: String = sqlx::query_scalar("PRAGMA journal_mode")
            .fetch_one(&mut *conn)
            .await?;
        let synchronous: i64 = sqlx::query_scalar("PRAGMA synchronous")
            .fetch_one(&mut *conn)
            .await?;
        let foreign_keys: bool = sqlx::query_scalar("PRAGMA foreign_keys")
            .fetch_one(&mut *conn)
            .await?;
        let busy_timeout_ms: i64 = sqlx::query_scalar("PRAGMA busy_timeout")
            .fetch_one(&mut *conn)
            .await?;
        let synchronous = match synchronous {
            0 => "off",
            1 => "normal",
            2 => "full",
            3 => "extra",
            _ => "unknown",
        };
        Ok(StoreSettings {
            journal_mode: journal_mode.to_ascii_lowercase(),
            synchronous: synchronous.to_owned(),
            foreign_keys,
            busy_timeout: Duration::from_millis(u64::try_from(busy_timeout_ms).unwrap_or(0)),
        })
    }

    /// Closes the pool, waiting for connections in use to be returned
    /// (graceful shutdown). Clones of this store stop working too.
    pub async fn close(&self) {
        self.pool.close().await;
    }
}
