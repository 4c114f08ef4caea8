//! API keys: created and revoked by `culdesac keys`, looked up by the HTTP
//! layer on every request that carries one.
//!
//! The store never sees a token, only its SHA-256 (hex). A token is 32 bytes
//! from the operating system's generator, so a fast hash is enough: a slow
//! password hash protects guessable secrets, and these are not guessable.
//! The lookup is by the hash's unique index, so no comparison of secrets
//! happens in application code.

use super::begin_write;
use super::{RowExt, Store, StoreError, clock};

/// What a key may do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Scope {
    /// Read its principal's resources (and the built-ins).
    Read,
    /// Also create, cancel and delete them.
    Write,
    /// Everything, on every principal's resources; metrics.
    Admin,
}

impl Scope {
    /// Every scope, weakest first.
    pub const ALL: [Scope; 3] = [Scope::Read, Scope::Write, Scope::Admin];

    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Scope::Read => "read",
            Scope::Write => "write",
            Scope::Admin => "admin",
        }
    }

    /// The scope with this stored name.
    pub fn from_name(name: &str) -> Option<Scope> {
        Scope::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

/// What the key table says about authentication as a whole.
///
/// A service runs open only in [`KeyState::Never`]: keys are revoked, never
/// deleted, so once a key has existed the service never falls back to open
/// mode. Revoking the last active key leaves [`KeyState::AllRevoked`], in
/// which every request without a key is refused (fail closed), unless the
/// operator passed `--allow-anonymous`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyState {
    /// No key was ever created.
    Never,
    /// At least one key is active.
    Active,
    /// Keys exist, and every one of them is revoked.
    AllRevoked,
}

/// A stored key (never its token).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeyRecord {
    /// Generated id (UUIDv7).
    pub id: String,
    /// The principal it authenticates.
    pub name: String,
    /// What it may do.
    pub scope: Scope,
    /// The token's first characters, to recognise it.
    pub prefix: String,
    /// When it was created.
    pub created_at: String,
    /// When it was revoked, if it was.
    pub revoked_at: Option<String>,
}

fn from_row(row: &impl RowExt) -> Result<KeyRecord, StoreError> {
    let scope = row.text("scope")?;
    Ok(KeyRecord {
        id: row.text("id")?,
        name: row.text("name")?,
        scope: Scope::from_name(&scope)
            .ok_or_else(|| StoreError::Corrupt(format!("unknown key scope {scope:?}")))?,
        prefix: row.text("prefix")?,
        created_at: row.text("created_at")?,
        revoked_at: row.text_opt("revoked_at")?,
    })
}

const COLUMNS: &str = "id, name, scope, prefix, created_at, revoked_at";

impl Store {
    /// Stores a new key under `hash` (the SHA-256 of its token, hex).
    pub async fn insert_key(
        &self,
        name: &str,
        scope: Scope,
        prefix: &str,
        hash: &str,
    ) -> Result<KeyRecord, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "insert_key").await?;
        let (id, created_at) = clock::new_row();
        let row = sqlx::query(
            "INSERT INTO api_keys (id, name, scope, prefix, hash, created_at)
             VALUES ($1, $2, $3, $4, $5, $6)
             RETURNING id, name, scope, prefix, created_at, revoked_at",
        )
        .bind(id)
        .bind(name)
        .bind(scope.as_str())
        .bind(prefix)
        .bind(hash)
        .bind(created_at)
        .fetch_one(&mut *tx)
        .await?;
        let key = from_row(&row)?;
        tx.commit().await?;
        Ok(key)
        })
    }

    /// The key whose token hashes to `hash`, revoked or not.
    pub async fn key_by_hash(&self, hash: &str) -> Result<Option<KeyRecord>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLUMNS} FROM api_keys WHERE hash = $1"
            )))
            .bind(hash)
            .fetch_optional(pool)
            .await?;
            row.as_ref().map(from_row).transpose()
        })
    }

    /// Every key, oldest first.
    pub async fn list_keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLUMNS} FROM api_keys ORDER BY created_at, id"
            )))
            .fetch_all(pool)
            .await?;
            rows.iter().map(from_row).collect()
        })
    }

    /// Whether keys exist, and whether one of them is active (see
    /// [`KeyState`]): one statement, so the two answers are of one moment.
    pub async fn key_state(&self) -> Result<KeyState, StoreError> {
        let (any, active): (bool, bool) = with_pool!(self, pool => {
            sqlx::query_as(
                "SELECT EXISTS (SELECT 1 FROM api_keys),
                        EXISTS (SELECT 1 FROM api_keys WHERE revoked_at IS NULL)",
            )
            .fetch_one(pool)
            .await?
        });
        Ok(match (any, active) {
            (_, true) => KeyState::Active,
            (true, false) => KeyState::AllRevoked,
            (false, false) => KeyState::Never,
        })
    }

    /// The keys that are not revoked, oldest first.
    pub async fn active_keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        Ok(self
            .list_keys()
            .await?
            .into_iter()
            .filter(|k| k.revoked_at.is_none())
            .collect())
    }

    /// Revokes the key with this id, or the one key whose token starts with
    /// this prefix. Returns the key as it is now (revoking twice keeps the
    /// first time), `None` when nothing matches, and a conflict when a prefix
    /// matches several keys.
    pub async fn revoke_key(&self, id_or_prefix: &str) -> Result<Option<KeyRecord>, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "revoke_key").await?;
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLUMNS} FROM api_keys WHERE id = $1 OR prefix = $1"
        )))
        .bind(id_or_prefix)
        .fetch_all(&mut *tx)
        .await?;
        let key = match rows.as_slice() {
            [one] => from_row(one)?,
            _ => {
                tx.rollback().await?;
                if rows.is_empty() {
                    return Ok(None);
                }
                return Err(StoreError::Conflict(format!(
                    "{id_or_prefix:?} names {} keys; give the key's id",
                    rows.len()
                )));
            }
        };
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE api_keys SET revoked_at = COALESCE(revoked_at, $2) WHERE id = $1
             RETURNING {COLUMNS}"
        )))
        .bind(&key.id)
        .bind(clock::now())
        .fetch_one(&mut *tx)
        .await?;
        let key = from_row(&row)?;
        tx.commit().await?;
        Ok(Some(key))
        })
    }
}
