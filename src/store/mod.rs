//! Storage and the durable job queue: the only place in culdesac that writes SQL.
//!
//! Everything the service keeps — user scenarios, controllers, jobs (episodes,
//! tuning runs, comparisons), their event logs, GA checkpoints and episode
//! trajectories — lives in one SQLite file or one PostgreSQL database behind
//! the [`Store`] type.
//! The rest of the program calls its async methods and never sees a query.
//!
//! # Invariants
//!
//! * **Only `store` writes SQL.** No other module builds a query or holds the
//!   pool; [`Store`] does not hand it out. This is what makes a second backend
//!   possible (below) and keeps every multi-row change reviewable here.
//! * **No half-written rows.** A change that touches more than one row (claim
//!   plus discarding an old attempt's chunks, a GA generation's event plus
//!   checkpoint plus progress plus deleting the generation's work chunks, a
//!   finished tuning run plus its controller, a trajectory chunk plus the
//!   trajectory summary) runs in one transaction. A process
//!   killed part-way leaves the state from before the transaction.
//! * **Read-then-write transactions start with `BEGIN IMMEDIATE`** on SQLite
//!   (on PostgreSQL: `BEGIN` and row locks, see "Two backends"), which takes
//!   SQLite's write lock up front and so waits on the busy timeout. A deferred
//!   `BEGIN` that reads and then writes can fail with `SQLITE_BUSY_SNAPSHOT`,
//!   which ignores the busy timeout. Single-statement writes run in autocommit
//!   mode, which takes the write lock before reading and is atomic by itself.
//! * **The lease token guards every write a worker makes.** A claim stores a
//!   fresh random token; heartbeat, checkpoint, chunk append, completion,
//!   failure and cancel acknowledgement all match `id AND lease_token AND
//!   status = 'running'`; a work chunk's writes (`chunks.rs`) match the
//!   chunk's own lease token the same way. Once the reaper has requeued a job (its lease expired)
//!   the old token matches nothing, so a worker that was presumed dead cannot
//!   overwrite the new owner's work. An expired lease that has not been reaped
//!   yet is still held: the reaper, not the clock, takes a lease away.
//! * **The database row is the source of truth.** Channels (in-process, or
//!   `NOTIFY`) may wake readers sooner, but a restart recovers everything from
//!   the database: running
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
//! # Two backends
//!
//! The same [`Store`] runs on SQLite (a file path, the default) or on
//! PostgreSQL (a `postgres://` or `postgresql://` URL, see [`Database`]);
//! callers depend on nothing but its methods. The pool is an enum of the two
//! native sqlx pools, and each method's body is written **once**: the
//! `with_pool!` macro expands it for each pool type, so every query runs
//! through its backend's own driver with the same SQL text, binds and row
//! reading. Where the dialects differ, the body picks one of two texts with
//! `DbPool::pick` (a handful of statements: the claim's `FOR UPDATE SKIP
//! LOCKED`, JSON field access, substring search, the batch `IN` list, locks).
//!
//! Why not sqlx's `Any` driver: it converts every value through its own
//! `AnyValue` (a copy of every trajectory chunk read, no `BLOB`/`BYTEA`
//! borrow, a type mapping that decodes SQLite's `EXISTS` integers but not
//! PostgreSQL's `NUMERIC` sums), cannot say `BEGIN IMMEDIATE` per backend, and
//! would put that conversion on the SQLite path that every single-host user
//! runs. The enum costs one `match` per call; the SQLite path runs exactly the
//! statements it ran before (measured with `benches/reads.sh` and
//! `cargo bench --bench episodes`, see `docs/BENCHMARKS.md`). Why not two
//! hand-written modules: most statements are the same text, and duplicated
//! queries drift.
//!
//! What is common SQL on both: `$n` placeholders, row values (`(created_at,
//! id) < ($1, $2)`), `RETURNING`, `ON CONFLICT … DO UPDATE`, `IS NOT DISTINCT
//! FROM` (SQLite 3.39+), `CAST(SUM(…) AS BIGINT)` (a PostgreSQL `SUM` of
//! `BIGINT` is `NUMERIC`), text timestamps and JSON as text. Integers are
//! `BIGINT` in the PostgreSQL schema so one Rust type (`i64`) reads both, and
//! flags are `0/1` integers on both.
//!
//! What differs on PostgreSQL, and why it keeps the invariants above:
//!
//! * **Transactions** are `BEGIN` (read committed) instead of `BEGIN
//!   IMMEDIATE`; a read-then-write transaction locks the rows it reads with
//!   `SELECT … FOR UPDATE` (the job row before a chunk append or an event
//!   insert, so their numbers stay gapless and unique).
//! * **Claims** add `FOR UPDATE SKIP LOCKED` to the inner `SELECT` (of jobs,
//!   and `FOR UPDATE OF c SKIP LOCKED` of work chunks): many worker
//!   processes claim concurrently, each skipping rows another claimer holds,
//!   and none waits.
//! * **Admissions** (and idempotent enqueues) take a transaction-scoped
//!   advisory lock, `pg_advisory_xact_lock`, first. Counting usage and then
//!   inserting is only exact if no other admission runs in between; SQLite's
//!   write lock gives that for free. The advisory lock serialises admissions
//!   and nothing else — a `LOCK TABLE jobs IN SHARE ROW EXCLUSIVE MODE` would
//!   do it too, but would also stall every worker's heartbeat and chunk
//!   write for the admission's duration; `SERIALIZABLE` would turn
//!   contention into retries the caller must handle.
//! * **Ordering** of ids: UUIDv7 ids and `created_at` come from each process's
//!   clock, generated after the transaction took the same advisory lock
//!   (`lock_inserts!`), so inserts of listed rows are serialised as on
//!   SQLite and, within one process, newest first is commit order. Across
//!   processes rows are ordered by their hosts' clocks (keep them in NTP
//!   sync; lease expiry compares them too): a host whose clock lags can
//!   commit a row with a key older than one already committed. A page is
//!   still exact (keyset on a total order); such a row can appear below a
//!   cursor already handed out.
//! * **Waking**: [`Store::notify`] sends `NOTIFY` and [`Store::listen`] gives
//!   a `LISTEN` stream, so streams and idle workers in other processes wake
//!   at once (the rows stay the truth; readers poll as a fallback). On
//!   SQLite there is no such channel and readers in another process poll.
//! * [`Store::settings`] reports SQLite's pragmas; on PostgreSQL it reports
//!   what those settings mean there (see [`StoreSettings`]).

/// The `jobs` columns that `jobs::from_row` reads, for `SELECT` and
/// `RETURNING` lists (a macro so that `concat!` keeps the SQL `&'static str`).
macro_rules! job_columns {
    () => {
        "id, kind, status, payload, result, error, progress, priority, attempts, max_attempts, \
         cancel_requested, idempotency_key, lease_owner, lease_expires_at, controller_id, \
         created_at, started_at, finished_at, updated_at, owner, owner_key"
    };
}

/// Runs a body once per backend with `$pool` bound to that backend's native
/// pool: the body is written once and compiled twice (see the module docs).
macro_rules! with_pool {
    ($store:expr, $pool:ident => $body:expr) => {
        match &$store.pool {
            $crate::store::Pool::Sqlite($pool) => $body,
            $crate::store::Pool::Postgres($pool) => $body,
        }
    };
}

/// On PostgreSQL, takes the transaction-scoped advisory lock that
/// serialises admissions and every transaction inserting a listed row (jobs,
/// scenarios, controllers); nothing on SQLite, whose `BEGIN IMMEDIATE`
/// already holds the write lock. Taken before the row's id and `created_at`
/// are generated, it keeps newest first equal to commit order (see "Two
/// backends").
macro_rules! lock_inserts {
    ($pool:expr, $tx:expr) => {
        if $pool.backend() == $crate::store::Backend::Postgres {
            sqlx::query("SELECT pg_advisory_xact_lock($1)")
                .bind($crate::store::ADMISSION_LOCK)
                .execute(&mut *$tx)
                .await?;
        }
    };
}

mod admission;
mod chunks;
pub(crate) mod clock;
pub mod codec;
pub(crate) mod controllers;
mod deletion;
mod error;
mod events;
mod jobs;
mod keys;
mod lease;
mod migrations;
mod owners;
mod page;
mod retention;
mod scenarios;
mod sessions;
mod stats;
mod trajectories;

use std::path::{Path, PathBuf};
use std::time::Duration;

use migrations::{POSTGRES_MIGRATOR, SQLITE_MIGRATOR};
use sqlx::postgres::{PgListener, PgPool, PgPoolOptions};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};

pub use admission::{Admission, Admitted, Quota, QuotaRefusal, QuotaScope, Quotas, Usage};
pub use chunks::{ChunkKey, ChunkReap, ChunkState, ClaimedChunk, MAX_CHUNK_ATTEMPTS};
pub use controllers::{ControllerRecord, NewController};
pub use deletion::Removal;
pub use error::{StoreError, Transient};
pub use events::EventRecord;
pub use jobs::{EnqueueOptions, Enqueued, JobKind, JobRecord, JobStatus};
pub use keys::{KeyRecord, KeyState, Scope};
pub use lease::{ClaimedJob, LeaseStatus, LeaseToken};
pub use owners::{Owner, Sees};
pub use page::{Cursor, MAX_CURSOR_LEN, MAX_PAGE_LIMIT, Page, PageRequest, Position};
pub use retention::{MAX_DELETE_BYTES, timestamp_before};
pub use scenarios::ScenarioRecord;
pub use sessions::SessionEpisode;
pub use trajectories::{Chunk, MAX_CHUNKS_PER_READ, TrajectorySummary};

/// How long a statement waits for SQLite's write lock before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Connections in the pool. SQLite in WAL mode serves many readers beside one
/// writer; writers queue on the busy timeout.
const MAX_CONNECTIONS: u32 = 8;

/// Connections of a PostgreSQL pool per process: every process (API or
/// worker) holds its own pool, so the server's `max_connections` (100 by
/// default) bounds processes × this.
const PG_MAX_CONNECTIONS: u32 = 10;

/// The `NOTIFY` channel that wakes other processes (see [`Store::notify`]).
pub const NOTIFY_CHANNEL: &str = "culdesac_changes";

/// The `pg_advisory_xact_lock` key that serialises admissions and
/// idempotent enqueues on PostgreSQL ("cds" + "adm" in ASCII).
pub(crate) const ADMISSION_LOCK: i64 = 0x0000_6364_7361_646d;

/// Which database a store opens: a SQLite file or a PostgreSQL server.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Database {
    /// A SQLite file, created and migrated on first open.
    Sqlite(PathBuf),
    /// A PostgreSQL URL (`postgres://` or `postgresql://`); the database must
    /// exist, its schema is migrated on first open.
    Postgres(String),
}

impl Database {
    /// Reads `--database`: a `postgres://` or `postgresql://` URL, or else a
    /// SQLite path.
    pub fn parse(text: &str) -> Database {
        let lower = text.get(..13).unwrap_or(text).to_ascii_lowercase();
        if lower.starts_with("postgres://") || lower.starts_with("postgresql://") {
            Database::Postgres(text.to_owned())
        } else {
            Database::Sqlite(PathBuf::from(text))
        }
    }

    /// The backend it names.
    pub fn backend(&self) -> Backend {
        match self {
            Database::Sqlite(_) => Backend::Sqlite,
            Database::Postgres(_) => Backend::Postgres,
        }
    }
}

impl From<PathBuf> for Database {
    fn from(path: PathBuf) -> Self {
        Database::Sqlite(path)
    }
}

impl From<&Path> for Database {
    fn from(path: &Path) -> Self {
        Database::Sqlite(path.to_owned())
    }
}

impl std::str::FromStr for Database {
    type Err = std::convert::Infallible;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Ok(Database::parse(text))
    }
}

impl std::fmt::Display for Database {
    /// The path, or the URL without its password.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Database::Sqlite(path) => write!(f, "{}", path.display()),
            Database::Postgres(url) => f.write_str(&redact_password(url)),
        }
    }
}

/// `postgres://user:secret@host/db` → `postgres://user:***@host/db`.
fn redact_password(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_owned();
    };
    let Some((userinfo, host)) = rest.split_once('@') else {
        return url.to_owned();
    };
    match userinfo.split_once(':') {
        Some((user, _)) => format!("{scheme}://{user}:***@{host}"),
        None => url.to_owned(),
    }
}

/// The two storage engines.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// One SQLite file (one host).
    Sqlite,
    /// A PostgreSQL server (any number of processes and hosts).
    Postgres,
}

/// The settings in force, as reported by [`Store::settings`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StoreSettings {
    /// SQLite: `"wal"` once the store is open. PostgreSQL: `"wal"` too (its
    /// write-ahead log is always on).
    pub journal_mode: String,
    /// SQLite: `"normal"`: WAL makes it durable across process crashes; a
    /// power loss may lose the last commits but never corrupts the file.
    /// PostgreSQL: its `synchronous_commit` (`"on"` by default).
    pub synchronous: String,
    /// Foreign keys are enforced (always, on PostgreSQL).
    pub foreign_keys: bool,
    /// SQLite: how long a statement waits for the write lock. PostgreSQL:
    /// its `lock_timeout` (zero: waits without a limit; row locks are held
    /// only for a transaction's few statements).
    pub busy_timeout: Duration,
}

/// The pool of one backend.
#[derive(Clone, Debug)]
pub(crate) enum Pool {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// What a method body needs of its backend's pool beyond sqlx's `Executor`.
pub(crate) trait DbPool {
    /// The sqlx database type.
    type Db: sqlx::Database;

    /// The backend.
    fn backend(&self) -> Backend;

    /// One of two statement texts, for where the dialects differ.
    fn pick(&self, sqlite: &'static str, postgres: &'static str) -> &'static str {
        match self.backend() {
            Backend::Sqlite => sqlite,
            Backend::Postgres => postgres,
        }
    }

    /// `FOR UPDATE` on PostgreSQL (lock the row read), nothing on SQLite
    /// (the transaction already holds the write lock).
    fn for_update(&self) -> &'static str {
        self.pick("", " FOR UPDATE")
    }

    /// Begins a read-then-write transaction: `BEGIN IMMEDIATE` on SQLite,
    /// `BEGIN` on PostgreSQL (whose callers lock rows as they read them).
    fn begin_rw(
        &self,
    ) -> impl Future<Output = Result<sqlx::Transaction<'static, Self::Db>, sqlx::Error>> + Send;
}

/// Begins a read-then-write transaction (`BEGIN IMMEDIATE` on SQLite, `BEGIN`
/// on PostgreSQL, see [`DbPool::begin_rw`]): how every write transaction
/// starts. It records how long it waited for a connection and (on SQLite)
/// the write lock as `culdesac_db_wait_seconds{what}` (`what` names the
/// operation: `enqueue`, `claim`, …).
async fn begin_write<P: DbPool>(
    pool: &P,
    what: &'static str,
) -> Result<sqlx::Transaction<'static, P::Db>, sqlx::Error> {
    let start = std::time::Instant::now();
    let tx = pool.begin_rw().await;
    crate::metrics::db_wait(what, start.elapsed());
    tx
}

impl DbPool for SqlitePool {
    type Db = sqlx::Sqlite;
    fn backend(&self) -> Backend {
        Backend::Sqlite
    }
    fn begin_rw(
        &self,
    ) -> impl Future<Output = Result<sqlx::Transaction<'static, sqlx::Sqlite>, sqlx::Error>> + Send
    {
        self.begin_with("BEGIN IMMEDIATE")
    }
}

impl DbPool for PgPool {
    type Db = sqlx::Postgres;
    fn backend(&self) -> Backend {
        Backend::Postgres
    }
    fn begin_rw(
        &self,
    ) -> impl Future<Output = Result<sqlx::Transaction<'static, sqlx::Postgres>, sqlx::Error>> + Send
    {
        sqlx::Pool::begin(self)
    }
}

/// Reading a column the same way from either backend's rows.
pub(crate) trait RowExt {
    /// A `TEXT NOT NULL` column.
    fn text(&self, column: &str) -> Result<String, StoreError>;
    /// A nullable `TEXT` column.
    fn text_opt(&self, column: &str) -> Result<Option<String>, StoreError>;
    /// An integer column (`INTEGER` / `BIGINT`).
    fn int(&self, column: &str) -> Result<i64, StoreError>;
    /// A `BLOB` / `BYTEA` column.
    fn bytes(&self, column: &str) -> Result<Vec<u8>, StoreError>;
}

macro_rules! row_ext {
    ($row:ty) => {
        impl RowExt for $row {
            fn text(&self, column: &str) -> Result<String, StoreError> {
                Ok(self.try_get(column)?)
            }
            fn text_opt(&self, column: &str) -> Result<Option<String>, StoreError> {
                Ok(self.try_get(column)?)
            }
            fn int(&self, column: &str) -> Result<i64, StoreError> {
                Ok(self.try_get(column)?)
            }
            fn bytes(&self, column: &str) -> Result<Vec<u8>, StoreError> {
                Ok(self.try_get(column)?)
            }
        }
    };
}
row_ext!(sqlx::sqlite::SqliteRow);
row_ext!(sqlx::postgres::PgRow);

/// Handle to the database: cheap to clone (it wraps a connection pool), safe to
/// share between tasks. See the [module docs](self) for its invariants.
#[derive(Clone, Debug)]
pub struct Store {
    pool: Pool,
}

/// Notifications from other processes (PostgreSQL `LISTEN`), from
/// [`Store::listen`].
pub struct Listener {
    inner: PgListener,
}

impl Listener {
    /// The next notification's payload (what [`Store::notify`] sent). An
    /// error means the connection dropped: sqlx reconnects on the next call,
    /// and notifications sent meanwhile are lost (readers poll anyway).
    pub async fn recv(&mut self) -> Result<String, StoreError> {
        Ok(self.inner.recv().await?.payload().to_owned())
    }
}

impl Store {
    /// Opens the database `database` names (see [`Store::open`] and
    /// [`Store::open_postgres`]).
    pub async fn connect(database: &Database) -> Result<Store, StoreError> {
        match database {
            Database::Sqlite(path) => Store::open(path).await,
            Database::Postgres(url) => Store::open_postgres(url).await,
        }
    }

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
        SQLITE_MIGRATOR.run(&pool).await?;
        Ok(Store {
            pool: Pool::Sqlite(pool),
        })
    }

    /// Connects to the PostgreSQL database at `url` and applies the embedded
    /// migrations. Any number of processes may open the same database at
    /// once: sqlx's migrator takes an advisory lock, so concurrent first
    /// opens apply the schema once.
    pub async fn open_postgres(url: &str) -> Result<Store, StoreError> {
        let pool = PgPoolOptions::new()
            .max_connections(PG_MAX_CONNECTIONS)
            .acquire_timeout(BUSY_TIMEOUT)
            .connect(url)
            .await?;
        POSTGRES_MIGRATOR.run(&pool).await?;
        Ok(Store {
            pool: Pool::Postgres(pool),
        })
    }

    /// The backend this store runs on.
    pub fn backend(&self) -> Backend {
        with_pool!(self, pool => pool.backend())
    }

    /// Checks that the database answers (for `/readyz`).
    pub async fn ping(&self) -> Result<(), StoreError> {
        with_pool!(self, pool => sqlx::query("SELECT 1").execute(pool).await.map(drop)?);
        Ok(())
    }

    /// Wakes the other processes on this database (PostgreSQL `NOTIFY` on
    /// [`NOTIFY_CHANNEL`] with `payload`); nothing on SQLite, whose readers in
    /// other processes poll. Delivery is best effort: the rows are the truth.
    pub async fn notify(&self, payload: &str) -> Result<(), StoreError> {
        if let Pool::Postgres(pool) = &self.pool {
            sqlx::query("SELECT pg_notify($1, $2)")
                .bind(NOTIFY_CHANNEL)
                .bind(payload)
                .execute(pool)
                .await?;
        }
        Ok(())
    }

    /// A stream of other processes' [`Store::notify`] payloads (PostgreSQL
    /// `LISTEN` on its own connection); `None` on SQLite.
    pub async fn listen(&self) -> Result<Option<Listener>, StoreError> {
        let Pool::Postgres(pool) = &self.pool else {
            return Ok(None);
        };
        let mut inner = PgListener::connect_with(pool).await?;
        inner.listen(NOTIFY_CHANNEL).await?;
        Ok(Some(Listener { inner }))
    }

    /// The connection settings as the database reports them, for diagnostics
    /// and tests (on SQLite journal mode is a property of the file, the rest
    /// of each connection; all are read on one pooled connection).
    pub async fn settings(&self) -> Result<StoreSettings, StoreError> {
        match &self.pool {
            Pool::Sqlite(pool) => sqlite_settings(pool).await,
            Pool::Postgres(pool) => {
                let mut conn = pool.acquire().await?;
                let synchronous: String = sqlx::query_scalar("SHOW synchronous_commit")
                    .fetch_one(&mut *conn)
                    .await?;
                let lock_timeout_ms: String = sqlx::query_scalar(
                    "SELECT setting FROM pg_settings WHERE name = 'lock_timeout'",
                )
                .fetch_one(&mut *conn)
                .await?;
                Ok(StoreSettings {
                    journal_mode: "wal".to_owned(),
                    synchronous,
                    foreign_keys: true,
                    busy_timeout: Duration::from_millis(lock_timeout_ms.parse().unwrap_or(0)),
                })
            }
        }
    }

    /// Closes the pool, waiting for connections in use to be returned
    /// (graceful shutdown). Clones of this store stop working too.
    pub async fn close(&self) {
        with_pool!(self, pool => pool.close().await);
    }
}

async fn sqlite_settings(pool: &SqlitePool) -> Result<StoreSettings, StoreError> {
    let mut conn = pool.acquire().await?;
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
