//! The one error type of the storage boundary.
//!
//! Callers branch on the kind: [`StoreError::NotFound`] and
//! [`StoreError::Conflict`] are answers about the request (404, 409),
//! [`StoreError::InvalidCursor`] is bad input (400/422), everything else is a
//! failure of the database or of a stored row (500/503).

use super::Backend;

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

/// Why a failed database call may succeed if made again: the database was
/// briefly away or contended, not the request wrong. Everything else is
/// permanent. The name is the `reason` label of
/// `culdesac_db_retries_total`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Transient {
    /// The connection broke or could not be made (reset, closed, refused,
    /// end of stream, a SQLSTATE of class 08): the server went away.
    Connection,
    /// PostgreSQL is shutting down or restarting: `admin_shutdown` 57P01,
    /// `crash_shutdown` 57P02, `cannot_connect_now` 57P03.
    AdminShutdown,
    /// `serialization_failure` 40001.
    Serialization,
    /// `deadlock_detected` 40P01.
    Deadlock,
    /// `too_many_connections` 53300.
    TooManyConnections,
    /// A lock wait gave up: SQLite `BUSY`/`LOCKED`, PostgreSQL
    /// `lock_not_available` 55P03.
    Busy,
    /// No pooled connection became free (or could be opened) in time.
    PoolTimeout,
    /// The database's disk is full: SQLite `FULL`, PostgreSQL `disk_full`
    /// 53100. Nothing was written; freeing space, not changing the request,
    /// makes the same call succeed, so a job's write waits for it like for
    /// a restart (the API answers 507 rather than 503).
    DiskFull,
}

impl Transient {
    /// Every reason, for metrics that list them all.
    pub const ALL: [Transient; 8] = [
        Transient::Connection,
        Transient::AdminShutdown,
        Transient::Serialization,
        Transient::Deadlock,
        Transient::TooManyConnections,
        Transient::Busy,
        Transient::PoolTimeout,
        Transient::DiskFull,
    ];

    /// The metric label.
    pub fn as_str(self) -> &'static str {
        match self {
            Transient::Connection => "connection",
            Transient::AdminShutdown => "admin_shutdown",
            Transient::Serialization => "serialization",
            Transient::Deadlock => "deadlock",
            Transient::TooManyConnections => "too_many_connections",
            Transient::Busy => "busy",
            Transient::PoolTimeout => "pool_timeout",
            Transient::DiskFull => "disk_full",
        }
    }

    /// The reason a database error code names, if it names a transient
    /// one: a SQLite (extended) result code as its decimal text, or a
    /// PostgreSQL SQLSTATE (five characters, often all digits: the backend
    /// tells the two apart, not the text).
    pub fn of_code(backend: Backend, code: &str) -> Option<Transient> {
        if backend == Backend::Sqlite {
            // SQLite's primary result code is the low byte of an extended one.
            return match code.parse::<u32>().ok()? & 0xff {
                5 | 6 => Some(Transient::Busy),
                13 => Some(Transient::DiskFull),
                _ => None,
            };
        }
        match code {
            "57P01" | "57P02" | "57P03" => Some(Transient::AdminShutdown),
            "40001" => Some(Transient::Serialization),
            "40P01" => Some(Transient::Deadlock),
            "53300" => Some(Transient::TooManyConnections),
            "55P03" => Some(Transient::Busy),
            "53100" => Some(Transient::DiskFull),
            _ if code.starts_with("08") => Some(Transient::Connection),
            _ => None,
        }
    }
}

impl StoreError {
    /// Whether (and why) the same call may succeed a moment later; `None`
    /// for a permanent error. See [`Transient`].
    pub fn transient(&self) -> Option<Transient> {
        let StoreError::Database(e) = self else {
            return None;
        };
        match e {
            sqlx::Error::Database(e) => {
                let backend = if e.try_downcast_ref::<sqlx::sqlite::SqliteError>().is_some() {
                    Backend::Sqlite
                } else {
                    Backend::Postgres
                };
                e.code().and_then(|code| Transient::of_code(backend, &code))
            }
            // A connection that broke mid-message, or a SQLite connection
            // whose worker thread died, is gone; the pool opens another.
            sqlx::Error::Io(_) | sqlx::Error::Protocol(_) | sqlx::Error::WorkerCrashed => {
                Some(Transient::Connection)
            }
            sqlx::Error::PoolTimedOut => Some(Transient::PoolTimeout),
            _ => None,
        }
    }

    /// Whether the database gave up waiting for a lock: SQLite's
    /// `SQLITE_BUSY` (and its extended codes) after the busy timeout, or
    /// `SQLITE_LOCKED`; PostgreSQL's `lock_not_available` (55P03) after its
    /// `lock_timeout`. Nothing was written, and the same call can succeed a
    /// moment later, so callers answer 503 with `Retry-After`, not 500.
    pub fn is_busy(&self) -> bool {
        self.transient() == Some(Transient::Busy)
    }

    /// A connection that broke or never answered (transient: see
    /// [`Transient::Connection`]); for callers that give up waiting on one.
    pub fn connection_lost(kind: std::io::ErrorKind, detail: &str) -> Self {
        StoreError::Database(sqlx::Error::Io(std::io::Error::new(
            kind,
            detail.to_owned(),
        )))
    }

    pub(crate) fn not_found(entity: &'static str, id: &str) -> Self {
        StoreError::NotFound {
            entity,
            id: id.to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_sort_into_transient_and_permanent() {
        use Backend::{Postgres, Sqlite};
        for (backend, code, expected) in [
            (Postgres, "57P01", Some(Transient::AdminShutdown)),
            (Postgres, "57P02", Some(Transient::AdminShutdown)),
            (Postgres, "57P03", Some(Transient::AdminShutdown)),
            (Postgres, "40001", Some(Transient::Serialization)),
            (Postgres, "40P01", Some(Transient::Deadlock)),
            (Postgres, "53300", Some(Transient::TooManyConnections)),
            (Postgres, "55P03", Some(Transient::Busy)),
            (Postgres, "53100", Some(Transient::DiskFull)),
            (Postgres, "08006", Some(Transient::Connection)),
            (Postgres, "08003", Some(Transient::Connection)),
            // SQLite: BUSY, BUSY_SNAPSHOT (517), LOCKED, LOCKED_SHAREDCACHE (262), FULL.
            (Sqlite, "5", Some(Transient::Busy)),
            (Sqlite, "517", Some(Transient::Busy)),
            (Sqlite, "6", Some(Transient::Busy)),
            (Sqlite, "262", Some(Transient::Busy)),
            (Sqlite, "13", Some(Transient::DiskFull)),
            // Permanent: unique and foreign-key violations, syntax, SQLite
            // CONSTRAINT, CONSTRAINT_UNIQUE and CORRUPT; a SQLSTATE is not a SQLite code.
            (Postgres, "23505", None),
            (Postgres, "23503", None),
            (Postgres, "42601", None),
            (Sqlite, "19", None),
            (Sqlite, "2067", None),
            (Sqlite, "11", None),
            (Sqlite, "40001", None),
        ] {
            assert_eq!(Transient::of_code(backend, code), expected, "{code}");
        }
        let labels: std::collections::HashSet<_> =
            Transient::ALL.iter().map(|t| t.as_str()).collect();
        assert_eq!(labels.len(), Transient::ALL.len());
        let registered: std::collections::HashSet<_> =
            crate::metrics::DB_RETRY_REASONS.iter().copied().collect();
        assert_eq!(
            labels, registered,
            "every reason is a pre-registered series"
        );
    }

    #[test]
    fn broken_connections_and_pool_timeouts_are_transient_and_the_rest_permanent() {
        let io = std::io::Error::new(std::io::ErrorKind::ConnectionReset, "reset by peer");
        assert_eq!(
            StoreError::Database(sqlx::Error::Io(io)).transient(),
            Some(Transient::Connection)
        );
        assert_eq!(
            StoreError::Database(sqlx::Error::PoolTimedOut).transient(),
            Some(Transient::PoolTimeout)
        );
        for permanent in [
            StoreError::Database(sqlx::Error::RowNotFound),
            StoreError::Database(sqlx::Error::PoolClosed),
            StoreError::Corrupt("x".into()),
            StoreError::Conflict("x".into()),
            StoreError::InvalidCursor,
        ] {
            assert_eq!(permanent.transient(), None, "{permanent}");
        }
    }
}
