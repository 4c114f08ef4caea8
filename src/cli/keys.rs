//! `culdesac keys create|list|revoke`: API keys, managed on the database
//! file directly (a running server sees a change on its next request).
//!
//! `create` prints the token once, alone on stdout, so a script can capture
//! it (`TOKEN=$(culdesac keys create …)`); only its hash is stored.

use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use culdesac::store::{Database, Scope, Store};

#[derive(Debug, Args)]
pub struct KeysArgs {
    #[command(subcommand)]
    command: KeysCommand,
}

#[derive(Debug, Subcommand)]
enum KeysCommand {
    /// Create a key and print its token (once: only its hash is stored).
    Create {
        /// The service's database: a SQLite file (created if missing) or a
        /// `postgres://` URL.
        #[arg(long, env = "CULDESAC_DATABASE", default_value = "./culdesac.db")]
        database: Database,
        /// The principal it authenticates, 1–64 of `A–Z a–z 0–9 . _ -`. Keys
        /// with the same name share their resources and quotas.
        #[arg(long)]
        name: String,
        /// read: GET only; write: also create, cancel, delete; admin: every
        /// principal's resources and /metrics.
        #[arg(long, value_enum)]
        scope: ScopeArg,
    },
    /// List keys (never their tokens): id, name, scope, prefix, created,
    /// revoked, and status (`active` or `revoked`).
    List {
        /// The service's database: a SQLite file or a `postgres://` URL.
        #[arg(long, env = "CULDESAC_DATABASE", default_value = "./culdesac.db")]
        database: Database,
    },
    /// Revoke a key, by id, by its prefix (`cds_` and 8 characters) or by the token itself.
    Revoke {
        /// The service's database: a SQLite file or a `postgres://` URL.
        #[arg(long, env = "CULDESAC_DATABASE", default_value = "./culdesac.db")]
        database: Database,
        /// The key's id or prefix, as `keys list` shows them, or the whole token.
        key: String,
        /// Revoke it even if it is the last active key (the service then
        /// answers every request 401) or the last active admin key.
        #[arg(long)]
        yes: bool,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ScopeArg {
    Read,
    Write,
    Admin,
}

impl From<ScopeArg> for Scope {
    fn from(s: ScopeArg) -> Scope {
        match s {
            ScopeArg::Read => Scope::Read,
            ScopeArg::Write => Scope::Write,
            ScopeArg::Admin => Scope::Admin,
        }
    }
}

async fn open(database: &Database) -> Result<Store> {
    Store::connect(database)
        .await
        .with_context(|| format!("cannot open the database {database}"))
}

pub fn keys(args: KeysArgs) -> Result<ExitCode> {
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async {
        match args.command {
            KeysCommand::Create {
                database,
                name,
                scope,
            } => {
                if !culdesac::keys::valid_name(&name) {
                    bail!("--name must be 1 to 64 of A-Z a-z 0-9 . _ -, got {name:?}");
                }
                let store = open(&database).await?;
                let token = culdesac::keys::new_token()
                    .map_err(|e| anyhow::anyhow!("no randomness from the OS: {e}"))?;
                let key = store
                    .insert_key(
                        &name,
                        scope.into(),
                        culdesac::keys::shown_prefix(&token),
                        &culdesac::keys::hash(&token),
                    )
                    .await?;
                store.close().await;
                eprintln!(
                    "created key {} ({}, scope {}); the token is printed once, below:",
                    key.id,
                    key.name,
                    key.scope.as_str()
                );
                super::print_line(&token)?;
            }
            KeysCommand::List { database } => {
                let store = open(&database).await?;
                let keys = store.list_keys().await?;
                store.close().await;
                super::print_line("id\tname\tscope\tprefix\tcreated_at\trevoked_at\tstatus")?;
                let active = keys.iter().filter(|k| k.revoked_at.is_none()).count();
                for k in &keys {
                    super::print_line(&format!(
                        "{}\t{}\t{}\t{}\t{}\t{}\t{}",
                        k.id,
                        k.name,
                        k.scope.as_str(),
                        k.prefix,
                        k.created_at,
                        k.revoked_at.as_deref().unwrap_or("-"),
                        if k.revoked_at.is_none() {
                            "active"
                        } else {
                            "revoked"
                        },
                    ))?;
                }
                if !keys.is_empty() && active == 0 {
                    eprintln!(
                        "no key is active: the service answers every authenticated request 401 \
                         (it fails closed) until `culdesac keys create` makes one"
                    );
                }
            }
            KeysCommand::Revoke { database, key, yes } => {
                let store = open(&database).await?;
                if !yes && let Some(warning) = last_key_warning(&store, &key).await? {
                    store.close().await;
                    bail!("{warning}; pass --yes to revoke it anyway");
                }
                // A whole token (say, one that leaked) is found by its hash;
                // what is stored of it is the hash and the shown prefix.
                let revoked = match culdesac::keys::looks_like_token(&key) {
                    true => match store.key_by_hash(&culdesac::keys::hash(&key)).await {
                        Ok(Some(found)) => store.revoke_key(&found.id).await,
                        other => other,
                    },
                    false => store.revoke_key(&key).await,
                };
                store.close().await;
                match revoked? {
                    Some(k) => eprintln!(
                        "revoked key {} ({}) at {}",
                        k.id,
                        k.name,
                        k.revoked_at.as_deref().unwrap_or("?")
                    ),
                    None if culdesac::keys::looks_like_token(&key) => {
                        bail!("no key has this token")
                    }
                    None => bail!("no key has the id or prefix {key:?}"),
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// What revoking `key` (an id, a prefix or a token) would leave behind, when
/// it is the last active key or the last active admin key; `None` otherwise
/// (or when it names no active key: the revoke itself then says so).
async fn last_key_warning(store: &Store, key: &str) -> Result<Option<String>> {
    let active = store.active_keys().await?;
    let hash = culdesac::keys::looks_like_token(key).then(|| culdesac::keys::hash(key));
    let target = match &hash {
        Some(hash) => store
            .key_by_hash(hash)
            .await?
            .filter(|k| k.revoked_at.is_none()),
        None => {
            let mut named = active.iter().filter(|k| k.id == key || k.prefix == key);
            match (named.next(), named.next()) {
                (Some(one), None) => Some(one.clone()),
                _ => None,
            }
        }
    };
    let Some(target) = target else {
        return Ok(None);
    };
    let others: Vec<_> = active.iter().filter(|k| k.id != target.id).collect();
    let label = format!(
        "key {} ({}, scope {})",
        target.id,
        target.name,
        target.scope.as_str()
    );
    if others.is_empty() {
        return Ok(Some(format!(
            "{label} is the last active key: once it is revoked the service fails closed and \
             answers every authenticated request 401 (with --allow-anonymous, requests without \
             a key act as the anonymous principal) until `culdesac keys create` makes a new \
             one. To rotate a key, create its replacement first, then revoke it"
        )));
    }
    if target.scope == Scope::Admin && !others.iter().any(|k| k.scope == Scope::Admin) {
        return Ok(Some(format!(
            "{label} is the last active admin key: once it is revoked no key can read /metrics \
             or see every principal's resources until an admin key is created"
        )));
    }
    Ok(None)
}
