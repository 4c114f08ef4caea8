//! Keyset pagination, newest first, and the cursors that carry it.
//!
//! A page is ordered by `(created_at DESC, id DESC)`; the cursor names the last
//! row of the previous page and the next page starts strictly after it, so
//! rows inserted meanwhile never cause duplicates or gaps (new rows sort after
//! every existing one — see the id convention in [the module docs](super) —
//! so they appear on the first page, not in the middle). Rows stored before
//! ids were UUIDv7 page by the same key.
//!
//! A [`Cursor`] leaves the server as URL-safe base64 without padding of a
//! versioned binary payload with a checksum: opaque to clients, at most
//! [`MAX_CURSOR_LEN`] characters of `A–Z a–z 0–9 _ -`, and checked on the way
//! back in ([`StoreError::InvalidCursor`] for anything this server did not
//! hand out, including a cursor with one character changed). The checksum
//! catches edits, not forgeries; a forged cursor is only a position in a list
//! its bearer may read anyway.

use base64::Engine as _;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;

use super::StoreError;

/// The largest page size; larger requests are clamped to it.
pub const MAX_PAGE_LIMIT: u32 = 100;

/// A page request: at most `limit` items after `cursor`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PageRequest {
    /// Items wanted, clamped to `1..=MAX_PAGE_LIMIT` (the HTTP layer rejects
    /// values outside that range before they get here).
    pub limit: u32,
    /// `next_cursor` of the previous page; `None` for the first page.
    pub cursor: Option<String>,
}

impl PageRequest {
    /// The first page of `limit` items.
    pub fn first(limit: u32) -> Self {
        PageRequest {
            limit,
            cursor: None,
        }
    }

    /// The page of `limit` items after `cursor`.
    pub fn after(limit: u32, cursor: impl Into<String>) -> Self {
        PageRequest {
            limit,
            cursor: Some(cursor.into()),
        }
    }
}

/// One page of a list.
#[derive(Clone, Debug, PartialEq)]
pub struct Page<T> {
    /// The items, newest first.
    pub items: Vec<T>,
    /// Cursor of the next page; `None` on the last page.
    pub next_cursor: Option<String>,
}

/// The page request as bind values: the clamped limit, and the key
/// `(created_at, id)` the page starts after (none for the first page).
pub(crate) struct Keyset {
    pub limit: u32,
    pub after: Option<(String, String)>,
}

impl Keyset {
    pub(crate) fn from_request(page: &PageRequest) -> Result<Keyset, StoreError> {
        let limit = page.limit.clamp(1, MAX_PAGE_LIMIT);
        let after = page.cursor.as_deref().map(decode_cursor).transpose()?;
        Ok(Keyset { limit, after })
    }

    /// The SQL `LIMIT`: one more than wanted, to learn whether a next page exists.
    pub(crate) fn fetch_limit(&self) -> i64 {
        i64::from(self.limit) + 1
    }

    /// Cuts the fetched rows to the page and computes the next cursor from the
    /// last kept row.
    pub(crate) fn finish<T>(&self, mut items: Vec<T>, key: impl Fn(&T) -> (&str, &str)) -> Page<T> {
        let limit = self.limit as usize;
        let next_cursor = if items.len() > limit {
            items.truncate(limit);
            items.last().map(|last| {
                let (created_at, id) = key(last);
                encode_cursor(created_at, id)
            })
        } else {
            None
        };
        Page { items, next_cursor }
    }
}

/// The longest cursor handed out or accepted, in characters.
pub const MAX_CURSOR_LEN: usize = 256;

/// The payload's format version: a cursor of another version is rejected.
const CURSOR_VERSION: u8 = 1;
const KIND_STORED: u8 = 1;
const KIND_OFFSET: u8 = 2;
const CHECKSUM_LEN: usize = 4;

/// A decoded cursor: where the next page of a list starts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Cursor {
    /// After this many items that come before the stored rows (the HTTP
    /// layer's built-ins); the store itself rejects it.
    Offset(u32),
    /// After this stored row.
    Stored(Position),
}

/// The key of a stored row in list order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Position {
    pub(crate) created_at: String,
    pub(crate) id: String,
}

impl Cursor {
    /// The cursor's text: `base64url(version, kind, body, checksum)`.
    pub fn encode(&self) -> String {
        let mut bytes = vec![CURSOR_VERSION];
        match self {
            Cursor::Offset(n) => {
                bytes.push(KIND_OFFSET);
                bytes.extend_from_slice(&n.to_be_bytes());
            }
            Cursor::Stored(Position { created_at, id }) => {
                bytes.push(KIND_STORED);
                // Timestamps are 24 bytes; a longer one cannot come from this store.
                let len = u8::try_from(created_at.len()).unwrap_or(u8::MAX);
                bytes.push(len);
                bytes.extend_from_slice(&created_at.as_bytes()[..usize::from(len)]);
                bytes.extend_from_slice(id.as_bytes());
            }
        }
        let sum = checksum(&bytes);
        bytes.extend_from_slice(&sum);
        URL_SAFE_NO_PAD.encode(bytes)
    }

    /// Reads a cursor this server handed out; anything else is
    /// [`StoreError::InvalidCursor`].
    pub fn decode(text: &str) -> Result<Cursor, StoreError> {
        if text.is_empty() || text.len() > MAX_CURSOR_LEN {
            return Err(StoreError::InvalidCursor);
        }
        let bytes = URL_SAFE_NO_PAD
            .decode(text)
            .map_err(|_| StoreError::InvalidCursor)?;
        let (payload, sum) = bytes
            .split_last_chunk::<CHECKSUM_LEN>()
            .ok_or(StoreError::InvalidCursor)?;
        if checksum(payload) != *sum {
            return Err(StoreError::InvalidCursor);
        }
        match payload {
            [CURSOR_VERSION, KIND_OFFSET, n @ ..] => {
                let n: [u8; 4] = n.try_into().map_err(|_| StoreError::InvalidCursor)?;
                Ok(Cursor::Offset(u32::from_be_bytes(n)))
            }
            [CURSOR_VERSION, KIND_STORED, len, rest @ ..] => {
                let (created_at, id) = rest
                    .split_at_checked(usize::from(*len))
                    .ok_or(StoreError::InvalidCursor)?;
                let text = |b: &[u8]| {
                    std::str::from_utf8(b)
                        .ok()
                        .filter(|s| !s.is_empty())
                        .map(str::to_owned)
                        .ok_or(StoreError::InvalidCursor)
                };
                Ok(Cursor::Stored(Position {
                    created_at: text(created_at)?,
                    id: text(id)?,
                }))
            }
            _ => Err(StoreError::InvalidCursor),
        }
    }
}

/// FNV-1a, 32 bits, big-endian: a cheap check against edited cursors.
fn checksum(bytes: &[u8]) -> [u8; CHECKSUM_LEN] {
    let hash = bytes.iter().fold(0x811c_9dc5_u32, |h, &b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    });
    hash.to_be_bytes()
}

fn encode_cursor(created_at: &str, id: &str) -> String {
    Cursor::Stored(Position {
        created_at: created_at.to_owned(),
        id: id.to_owned(),
    })
    .encode()
}

fn decode_cursor(cursor: &str) -> Result<(String, String), StoreError> {
    match Cursor::decode(cursor)? {
        Cursor::Stored(Position { created_at, id }) => Ok((created_at, id)),
        Cursor::Offset(_) => Err(StoreError::InvalidCursor),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_cursor_text(c: &str) -> bool {
        !c.is_empty()
            && c.len() <= MAX_CURSOR_LEN
            && c.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    }

    #[test]
    fn a_cursor_decodes_to_what_was_encoded() {
        let id = "0193f6a2-7c1e-7b3a-9d2e-5f4c3b2a1908";
        let cursor = encode_cursor("2026-12-13T19:10:00.123Z", id);
        assert!(is_cursor_text(&cursor), "{cursor}");
        let (at, got) = decode_cursor(&cursor).unwrap();
        assert_eq!(
            (at.as_str(), got.as_str()),
            ("2026-12-13T19:10:00.123Z", id)
        );
        for n in [0, 1, 9, u32::MAX] {
            let c = Cursor::Offset(n).encode();
            assert!(is_cursor_text(&c), "{c}");
            assert_eq!(Cursor::decode(&c).unwrap(), Cursor::Offset(n));
        }
    }

    #[test]
    fn the_longest_stored_key_fits_the_documented_length() {
        // Ids are 36 characters and timestamps 24; leave room for both to grow.
        let c = encode_cursor(&"9".repeat(64), &"f".repeat(100));
        assert!(is_cursor_text(&c), "{} characters", c.len());
    }

    #[test]
    fn a_foreign_cursor_is_rejected() {
        let old_hex = "323032362d31322d31335431393a31303a30302e3132335a20616263";
        for bad in [
            "", "xyz", "abc", "6161", "zz00", "b0", "s", old_hex, "AQ", "A", "====", "a+b/",
        ] {
            assert!(Cursor::decode(bad).is_err(), "{bad:?}");
        }
        assert!(Cursor::decode(&"A".repeat(MAX_CURSOR_LEN + 4)).is_err());
    }

    #[test]
    fn an_edited_cursor_is_rejected() {
        let cursor = encode_cursor(
            "2026-12-13T19:10:00.123Z",
            "0193f6a2-7c1e-7b3a-9d2e-5f4c3b2a1908",
        );
        let alphabet = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
        for i in 0..cursor.len() {
            for &c in alphabet {
                let mut edited = cursor.clone().into_bytes();
                if edited[i] == c {
                    continue;
                }
                edited[i] = c;
                let edited = String::from_utf8(edited).unwrap();
                // The last character carries only some bits of the payload:
                // a change in the others is not an edit of the bytes.
                if let Ok(decoded) = Cursor::decode(&edited) {
                    assert_eq!(i, cursor.len() - 1, "{edited} decoded to {decoded:?}");
                    assert_eq!(
                        URL_SAFE_NO_PAD.decode(&edited).ok(),
                        URL_SAFE_NO_PAD.decode(&cursor).ok()
                    );
                }
            }
        }
        // Truncated or extended.
        assert!(Cursor::decode(&cursor[..cursor.len() - 2]).is_err());
        assert!(Cursor::decode(&format!("{cursor}AA")).is_err());
    }

    #[test]
    fn an_offset_cursor_is_not_a_store_position() {
        assert!(decode_cursor(&Cursor::Offset(3).encode()).is_err());
    }
}
