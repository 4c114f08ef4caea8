//! PostgreSQL for tests: a fresh database per test, dropped after it.
//!
//! The server is `CULDESAC_TEST_POSTGRES` (default
//! `postgres://root@127.0.0.1:5432/postgres`, a database to connect to for
//! `CREATE DATABASE`). Each [`PgDatabase`] is `culdesac_test_<random>` on it.
//! When the server does not answer, a test that needs it prints a loud
//! `SKIPPED` line and returns — unless `CULDESAC_REQUIRE_POSTGRES=1` or
//! `CI` is set (as `.ci/run` does), where it fails instead.

#![allow(dead_code)]

use sqlx::Connection;
use sqlx::postgres::PgConnection;

/// The variable naming the server.
pub const URL_VAR: &str = "CULDESAC_TEST_POSTGRES";
/// The variable that makes PostgreSQL mandatory.
pub const REQUIRE_VAR: &str = "CULDESAC_REQUIRE_POSTGRES";
const DEFAULT_URL: &str = "postgres://root@127.0.0.1:5432/postgres";

/// The server's admin URL.
pub fn admin_url() -> String {
    std::env::var(URL_VAR).unwrap_or_else(|_| DEFAULT_URL.to_owned())
}

fn set(var: &str) -> bool {
    std::env::var(var).is_ok_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// Whether a missing server fails the test (CI) instead of skipping it.
pub fn required() -> bool {
    set(REQUIRE_VAR) || set("CI")
}

/// `url` with its database name replaced by `name`.
fn with_database(url: &str, name: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, Some(q)),
        None => (url, None),
    };
    let scheme_end = base.find("://").map_or(0, |i| i + 3);
    let host_end = base[scheme_end..]
        .find('/')
        .map_or(base.len(), |i| scheme_end + i);
    let mut out = format!("{}/{name}", &base[..host_end]);
    if let Some(q) = query {
        out.push('?');
        out.push_str(q);
    }
    out
}

/// A database made for one test; dropped (with `FORCE`) when this is.
pub struct PgDatabase {
    /// Its URL, for `Store::open_postgres` or `--database`.
    pub url: String,
    name: String,
    admin: String,
}

impl PgDatabase {
    /// A fresh database, or `None` (after a loud message) when no server
    /// answers and PostgreSQL is not required. `test` names the caller in
    /// the message.
    pub async fn create(test: &str) -> Option<PgDatabase> {
        let admin = admin_url();
        let mut conn = match PgConnection::connect(&admin).await {
            Ok(conn) => conn,
            Err(e) => {
                if required() {
                    panic!(
                        "PostgreSQL is required ({REQUIRE_VAR} or CI is set) but {admin} does not answer: {e}"
                    );
                }
                eprintln!(
                    "\n*** SKIPPED {test} on PostgreSQL: {admin} does not answer ({e}). \
                     Set {URL_VAR} to a server, or {REQUIRE_VAR}=1 to make this a failure. ***\n"
                );
                return None;
            }
        };
        let name = format!("culdesac_test_{}", uuid::Uuid::new_v4().simple());
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .execute(&mut conn)
            .await
            .expect("CREATE DATABASE");
        let _ = conn.close().await;
        Some(PgDatabase {
            url: with_database(&admin, &name),
            name,
            admin,
        })
    }
}

impl Drop for PgDatabase {
    fn drop(&mut self) {
        let admin = self.admin.clone();
        let name = self.name.clone();
        // Drop runs outside async: a thread of its own with its own runtime.
        let dropped = std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            runtime.block_on(async {
                let mut conn = PgConnection::connect(&admin).await?;
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "DROP DATABASE IF EXISTS {name} WITH (FORCE)"
                )))
                .execute(&mut conn)
                .await?;
                conn.close().await
            })
        })
        .join();
        if !matches!(dropped, Ok(Ok(()))) {
            eprintln!("warning: could not drop test database {}", self.name);
        }
    }
}
