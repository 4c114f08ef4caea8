//! Controllers: a kind, its parameters and where they came from.
//!
//! Tuning jobs create controllers on completion through
//! [`Store::complete_tuning`], in the same transaction that completes the job;
//! [`Store::insert_controller`] is for everything else (imports, built-ins the
//! service chooses to persist).

use serde_json::Value;

use super::begin_write;
use super::page::Keyset;
use super::{DbPool, Owner, Page, PageRequest, RowExt, Sees, Store, StoreError, clock};

/// A controller to store.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewController {
    /// The controller family (`"genetic_fuzzy"`, `"pure_fuzzy"`, …).
    pub kind: String,
    /// Its parameters, as the `nav` module reads them.
    pub params: Value,
    /// Provenance, e.g. `{"tuning_job": "<id>"}` or `"builtin"`.
    pub source: Value,
    /// Who stores it (a tuning job's controller belongs to the job's owner).
    pub owner: Owner,
}

/// A stored controller.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerRecord {
    /// Generated id (UUIDv7; UUIDv4 in rows stored by earlier versions).
    pub id: String,
    /// The controller family.
    pub kind: String,
    /// Its parameters.
    pub params: Value,
    /// Provenance.
    pub source: Value,
    /// Insertion time (RFC 3339 UTC, milliseconds).
    pub created_at: String,
    /// Who stored it.
    pub owner: Owner,
}

pub(crate) const INSERT: &str = "INSERT INTO controllers
         (id, kind, params, source, created_at, owner, owner_key)
     VALUES ($1, $2, $3, $4, $5, $6, $7)
     RETURNING id, kind, params, source, created_at, owner, owner_key";

const COLUMNS: &str = "id, kind, params, source, created_at, owner, owner_key";

/// Binds a [`NewController`] to [`INSERT`] under a new id and creation time
/// (build it once the transaction holds the write lock; see
/// [`clock::new_row`]). A macro so the query fits either backend's executor.
macro_rules! insert_query {
    ($controller:expr) => {{
        let controller: &$crate::store::NewController = $controller;
        let (id, created_at) = $crate::store::clock::new_row();
        sqlx::query($crate::store::controllers::INSERT)
            .bind(id)
            .bind(controller.kind.as_str())
            .bind($crate::store::clock::json_text(&controller.params))
            .bind($crate::store::clock::json_text(&controller.source))
            .bind(created_at)
            .bind(controller.owner.name.as_deref())
            .bind(controller.owner.key_id.as_deref())
    }};
}
pub(crate) use insert_query;

pub(crate) fn from_row(row: &impl RowExt) -> Result<ControllerRecord, StoreError> {
    let params = row.text("params")?;
    let source = row.text("source")?;
    Ok(ControllerRecord {
        id: row.text("id")?,
        kind: row.text("kind")?,
        params: clock::parse_json("controllers.params", &params)?,
        source: clock::parse_json("controllers.source", &source)?,
        created_at: row.text("created_at")?,
        owner: Owner {
            name: row.text_opt("owner")?,
            key_id: row.text_opt("owner_key")?,
        },
    })
}

impl Store {
    /// Stores a controller under a new id.
    pub async fn insert_controller(
        &self,
        controller: &NewController,
    ) -> Result<ControllerRecord, StoreError> {
        with_pool!(self, pool => {
            let mut tx = begin_write(pool, "insert_controller").await?;
            lock_inserts!(pool, tx);
            let row = insert_query!(controller).fetch_one(&mut *tx).await?;
            let record = from_row(&row)?;
            tx.commit().await?;
            Ok(record)
        })
    }

    /// The controller with this id, if stored.
    pub async fn get_controller(&self, id: &str) -> Result<Option<ControllerRecord>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLUMNS} FROM controllers WHERE id = $1"
            )))
            .bind(id)
            .fetch_optional(pool)
            .await?;
            row.as_ref().map(from_row).transpose()
        })
    }

    /// Stored controllers that `sees` includes, newest first.
    pub async fn list_controllers(
        &self,
        sees: Sees<'_>,
        page: &PageRequest,
    ) -> Result<Page<ControllerRecord>, StoreError> {
        let keyset = Keyset::from_request(page)?;
        let items = with_pool!(self, pool => {
            let rows = match &keyset.after {
                None => {
                    sqlx::query(sqlx::AssertSqlSafe(format!(
                        "SELECT {COLUMNS} FROM controllers
                         WHERE ($1 OR owner IS NOT DISTINCT FROM $2)
                         ORDER BY created_at DESC, id DESC LIMIT $3"
                    )))
                    .bind(sees.all())
                    .bind(sees.owner())
                    .bind(keyset.fetch_limit())
                    .fetch_all(pool)
                    .await?
                }
                Some((created_at, id)) => {
                    sqlx::query(sqlx::AssertSqlSafe(format!(
                        "SELECT {COLUMNS} FROM controllers
                         WHERE ($1 OR owner IS NOT DISTINCT FROM $2)
                         AND (created_at, id) < ($3, $4)
                         ORDER BY created_at DESC, id DESC LIMIT $5"
                    )))
                    .bind(sees.all())
                    .bind(sees.owner())
                    .bind(created_at)
                    .bind(id)
                    .bind(keyset.fetch_limit())
                    .fetch_all(pool)
                    .await?
                }
            };
            rows.iter().map(from_row).collect::<Result<Vec<_>, _>>()?
        });
        Ok(keyset.finish(items, |c| (&c.created_at, &c.id)))
    }
}
