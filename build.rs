//! Re-embed `migrations/` (via `sqlx::migrate!()`) whenever a migration changes.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
}
