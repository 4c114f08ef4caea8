//! User scenarios: JSON documents stored under a generated id.
//!
//! The store keeps the document as given; validating it is the HTTP layer's
//! job (built-in scenarios are not stored at all: the HTTP layer merges them
//! into its listing).

use serde_json::Value;

use super::begin_write;
use super::page::Keyset;
use super::{DbPool, Owner, Page, PageRequest, RowExt, Sees, Store, StoreError, clock};

/// A stored scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioRecord {
    /// Generated id (UUIDv7; UUIDv4 in rows stored by earlier versions).
    pub id: String,
    /// Optional display name.
    pub name: Option<String>,
    /// The scenario document, as stored.
    pub document: Value,
    /// Insertion time (RFC 3339 UTC, milliseconds).
    pub created_at: String,
    /// Who stored it.
    pub owner: Owner,
}

fn from_row(row: &impl RowExt) -> Result<ScenarioRecord, StoreError> {
    let document = row.text("document")?;
    Ok(ScenarioRecord {
        id: row.text("id")?,
        name: row.text_opt("name")?,
        document: clock::parse_json("scenarios.document", &document)?,
        created_at: row.text("created_at")?,
        owner: Owner {
            name: row.text_opt("owner")?,
            key_id: row.text_opt("owner_key")?,
        },
    })
}

const COLUMNS: &str = "id, name, document, created_at, owner, owner_key";

impl Store {
    /// Stores a scenario document under a new id.
    pub async fn insert_scenario(
        &self,
        owner: &Owner,
        name: Option<&str>,
        document: &Value,
    ) -> Result<ScenarioRecord, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "insert_scenario").await?;
        lock_inserts!(pool, tx);
        let (id, created_at) = clock::new_row();
        let row = sqlx::query(
            "INSERT INTO scenarios (id, name, document, created_at, owner, owner_key)
             VALUES ($1, $2, $3, $4, $5, $6)
             RETURNING id, name, document, created_at, owner, owner_key",
        )
        .bind(id)
        .bind(name)
        .bind(clock::json_text(document))
        .bind(created_at)
        .bind(owner.name.as_deref())
        .bind(owner.key_id.as_deref())
        .fetch_one(&mut *tx)
        .await?;
        let record = from_row(&row)?;
        tx.commit().await?;
        Ok(record)
        })
    }

    /// Stores several scenario documents in one transaction (all or none),
    /// in order; they share one insertion time.
    pub async fn insert_scenarios(
        &self,
        owner: &Owner,
        scenarios: &[(Option<String>, Value)],
    ) -> Result<Vec<ScenarioRecord>, StoreError> {
        with_pool!(self, pool => {
        let mut tx = begin_write(pool, "insert_scenarios").await?;
        lock_inserts!(pool, tx);
        let mut now = None;
        let mut records = Vec::with_capacity(scenarios.len());
        for (name, document) in scenarios {
            let (id, created_at) = clock::new_row();
            // Later ids of the batch sort after earlier ones under the first time.
            let now = now.get_or_insert(created_at);
            let row = sqlx::query(
                "INSERT INTO scenarios (id, name, document, created_at, owner, owner_key)
                 VALUES ($1, $2, $3, $4, $5, $6)
                 RETURNING id, name, document, created_at, owner, owner_key",
            )
            .bind(id)
            .bind(name.as_deref())
            .bind(clock::json_text(document))
            .bind(&*now)
            .bind(owner.name.as_deref())
            .bind(owner.key_id.as_deref())
            .fetch_one(&mut *tx)
            .await?;
            records.push(from_row(&row)?);
        }
        tx.commit().await?;
        Ok(records)
        })
    }

    /// The scenario with this id, if stored.
    pub async fn get_scenario(&self, id: &str) -> Result<Option<ScenarioRecord>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT {COLUMNS} FROM scenarios WHERE id = $1"
            )))
            .bind(id)
            .fetch_optional(pool)
            .await?;
            row.as_ref().map(from_row).transpose()
        })
    }

    /// Stored scenarios that `sees` includes, newest first.
    pub async fn list_scenarios(
        &self,
        sees: Sees<'_>,
        page: &PageRequest,
    ) -> Result<Page<ScenarioRecord>, StoreError> {
        let keyset = Keyset::from_request(page)?;
        let items = with_pool!(self, pool => {
            let rows = match &keyset.after {
                None => {
                    sqlx::query(sqlx::AssertSqlSafe(format!(
                        "SELECT {COLUMNS} FROM scenarios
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
                        "SELECT {COLUMNS} FROM scenarios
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
        Ok(keyset.finish(items, |s| (&s.created_at, &s.id)))
    }
}
