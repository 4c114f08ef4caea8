//! The shared benchmark maps beside the checkout (`../shared/maps`), for the
//! tests that read them: present, or skipped loudly — and in CI (`CI` set)
//! a missing map is a failure, never a silent pass.

#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};

/// Where the shared maps live.
pub const MAPS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/maps");

/// Whether the `CI` environment variable asks for a CI run (set, and not
/// empty, `0` or `false`).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"))
}

/// The shared file or folder `rel`, or `None` (reported as skipped) if
/// absent; in CI an absent map is a failure.
pub fn shared(rel: &str) -> Option<PathBuf> {
    let p = Path::new(MAPS).join(rel);
    if p.exists() {
        return Some(p);
    }
    let why = format!(
        "{} is absent (the shared maps live beside the repository)",
        p.display()
    );
    assert!(!in_ci(), "CI is set, but {why}");
    // Not `println!`: the harness would capture that and show nothing. One
    // write, so the line does not interleave with the harness's own.
    let test = std::thread::current().name().unwrap_or("?").to_owned();
    let _ = std::io::stderr().write_all(format!("SKIPPED {test}: {why}\n").as_bytes());
    None
}
