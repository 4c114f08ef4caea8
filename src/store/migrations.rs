//! The schema migrations, embedded in the binary.
//!
//! `sqlx::migrate!` would embed them too, but it is a procedural macro, and
//! sqlx's macros crate links both of its drivers — with the whole C of
//! SQLite — into the compiler a second time, built for the build machine:
//! about 50 CPU-seconds of every cold build (docs/BENCHMARKS.md, "Build").
//! Here each file is `include_str!`ed and turned into a [`Migration`] with
//! sqlx's own public constructor, parsing the file name as sqlx does
//! (`<version>_<description>.sql`). Versions, descriptions and checksums
//! are therefore those sqlx computes from the directory — the unit test
//! below compares them — so databases made before open unchanged, and a
//! migration added to the directory but not to the list here fails it.

use std::sync::LazyLock;

use sqlx::SqlStr;
use sqlx::migrate::{Migration, MigrationType, Migrator};

/// One migration file: its name in `migrations/<backend>/` and its text.
struct File {
    name: &'static str,
    sql: &'static str,
}

macro_rules! files {
    ($dir:literal: $($name:literal),+ $(,)?) => {
        &[$(File {
            name: $name,
            sql: include_str!(concat!("../../migrations/", $dir, "/", $name)),
        }),+]
    };
}

const SQLITE: &[File] = files!(
    "sqlite": "0001_initial.sql",
    "0002_keys_and_owners.sql",
    "0003_work_chunks.sql",
    "0004_session_commands.sql",
);
const POSTGRES: &[File] = files!(
    "postgres": "0001_initial.sql",
    "0003_work_chunks.sql",
    "0004_session_commands.sql",
);

/// The SQLite schema (`migrations/sqlite/`). It was in `migrations/` before
/// PostgreSQL came; sqlx records versions and checksums, not paths.
pub(super) static SQLITE_MIGRATOR: LazyLock<Migrator> = LazyLock::new(|| migrator(SQLITE));

/// The PostgreSQL schema (`migrations/postgres/`).
pub(super) static POSTGRES_MIGRATOR: LazyLock<Migrator> = LazyLock::new(|| migrator(POSTGRES));

fn migrator(files: &'static [File]) -> Migrator {
    Migrator::with_migrations(files.iter().map(File::migration).collect())
}

impl File {
    /// The migration sqlx's directory source makes of this file.
    fn migration(&self) -> Migration {
        let (version, rest) = self
            .name
            .split_once('_')
            .expect("a migration's name is <version>_<description>.sql");
        let version = version.parse().expect("a migration's version is a number");
        let migration_type = MigrationType::from_filename(rest);
        let description = rest
            .trim_end_matches(migration_type.suffix())
            .replace('_', " ");
        Migration::new(
            version,
            description.into(),
            migration_type,
            SqlStr::from_static(self.sql),
            self.sql.starts_with("-- no-transaction"),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn summary(m: &Migrator) -> Vec<(i64, String, String, Vec<u8>, bool)> {
        m.iter()
            .map(|m| {
                (
                    m.version,
                    m.description.to_string(),
                    format!("{:?}", m.migration_type),
                    m.checksum.to_vec(),
                    m.no_tx,
                )
            })
            .collect()
    }

    async fn from_directory(dir: &str) -> Migrator {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("migrations")
            .join(dir);
        Migrator::new(path).await.expect("sqlx reads the directory")
    }

    #[tokio::test]
    async fn the_embedded_migrations_are_what_sqlx_reads_from_the_directories() {
        for (dir, embedded) in [
            ("sqlite", &*SQLITE_MIGRATOR),
            ("postgres", &*POSTGRES_MIGRATOR),
        ] {
            let read = from_directory(dir).await;
            assert!(read.iter().next().is_some(), "migrations/{dir} is empty");
            assert_eq!(summary(embedded), summary(&read), "migrations/{dir}");
            let sql = |m: &Migrator| {
                m.iter()
                    .map(|m| m.sql.as_str().to_owned())
                    .collect::<Vec<_>>()
            };
            assert_eq!(sql(embedded), sql(&read), "migrations/{dir}");
        }
    }
}
