//! API key tokens: how one is made, shown and recognised.
//!
//! A token is `cds_` followed by 32 bytes from the operating system's
//! random generator in URL-safe base64 (43 characters): 256 bits, never
//! guessable, so the store keeps only its SHA-256 (see `store::keys`).
//! `culdesac keys create` prints it once; nothing can print it again.

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use sha2::{Digest, Sha256};

/// What every token starts with (so a leaked one is easy to recognise and
/// to search for).
pub const TOKEN_PREFIX: &str = "cds_";

/// Characters of a token kept as its public prefix, `cds_` included.
pub const SHOWN_PREFIX_LEN: usize = 12;

/// The length of every token this version makes.
pub const TOKEN_LEN: usize = TOKEN_PREFIX.len() + 43;

/// A new random token.
pub fn new_token() -> Result<String, getrandom::Error> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)?;
    Ok(format!("{TOKEN_PREFIX}{}", URL_SAFE_NO_PAD.encode(bytes)))
}

/// The stored form of a token: its SHA-256, as 64 lowercase hex digits.
pub fn hash(token: &str) -> String {
    Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The part of a token shown in listings.
pub fn shown_prefix(token: &str) -> &str {
    token.get(..SHOWN_PREFIX_LEN).unwrap_or(token)
}

/// Whether `token` has the shape of a token (the prefix and URL-safe base64).
pub fn looks_like_token(token: &str) -> bool {
    token.len() == TOKEN_LEN
        && token.starts_with(TOKEN_PREFIX)
        && token[TOKEN_PREFIX.len()..]
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// Whether `name` can name a principal: 1 to 64 of `A–Z a–z 0–9 . _ -`.
pub fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_distinct_well_formed_and_hash_stably() {
        let a = new_token().unwrap();
        let b = new_token().unwrap();
        assert_ne!(a, b);
        assert!(looks_like_token(&a), "{a}");
        assert_eq!(shown_prefix(&a).len(), SHOWN_PREFIX_LEN);
        assert_eq!(hash(&a), hash(&a));
        assert_ne!(hash(&a), hash(&b));
        // SHA-256 of "abc" (FIPS 180-2 test vector).
        assert_eq!(
            hash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert!(!looks_like_token("cds_short"));
        assert!(!looks_like_token(&a.replace("cds_", "xyz_")));
    }

    #[test]
    fn names_are_checked() {
        assert!(valid_name("alice"));
        assert!(valid_name("ci.runner-2_b"));
        assert!(!valid_name(""));
        assert!(!valid_name("a b"));
        assert!(!valid_name(&"x".repeat(65)));
    }
}
