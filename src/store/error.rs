//! The one error type of the storage boundary.
//!
//! Callers branch on the kind: [`StoreError::NotFound`] and
//! [`StoreError::Conflict`] are answers about the request (404, 409),
//! [`StoreError::InvalidCursor`] is bad input (400/422), everything else is a
//! failure of the database or of a stored row (500/503).

/// What went wrong in a [`Store`](super::Store) call.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A row the call refers to does not exist.
    #[error("{entity} {id} not found")]
    NotFound {
        /// The kind of row: "job", "scenario", …
        entity: &'static str,
        /// The id that was asked for.
        id: String,
    },
    /// The call contradicts stored state (an idempotency key reused with a
    /// different request, a trajectory chunk out of order, …).
    #[error("conflict: {0}")]
    Conflict(String),
    /// A pagination cursor that this store did not produce.
    #[error("invalid pagination cursor")]
    InvalidCursor,
    /// A stored row that cannot be read back (bad JSON, unknown status, …).
    #[error("corrupt stored row: {0}")]
    Corrupt(String),
    /// The database failed (I/O, lock timeout, constraint, …).
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    /// The embedded migrations could not be applied.
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
}

impl StoreError {
    /// Whether the database gave up waiting for a lock: SQLite's
    /// `SQLITE_BUSY` (and its extended codes) after the busy timeout, or
    /// `SQLITE_LOCKED`; PostgreSQL's `lock_not_available` (55P03) after its
    /// `lock_timeout`. Nothing was written, and the same call can succeed a
    /// moment later, so callers answer 503 with `Retry-After`, not 500.
    pub fn is_busy(&self) -> bool {
        let StoreError::Database(sqlx::Error::Database(e)) = self else {
            return false;
        };
        let Some(code) = e.code() else { return false };
        match code.parse::<u32>() {
            // SQLite's primary result code is the low byte of an extended one.
            Ok(n) => matches!(n & 0xff, 5 | 6),
            Err(_) => code == "55P03",
        }
    }

    pub(crate) fn not_found(entity: &'static str, id: &str) -> Self {
        StoreError::NotFound {
            entity,
            id: id.to_owned(),
        }
    }
}
