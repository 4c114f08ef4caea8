//! Keyset pagination, newest first.
//!
//! A page is ordered by `(created_at DESC, id DESC)`; the cursor names the last
//! row of the previous page and the next page starts strictly after it, so
//! rows inserted meanwhile never cause duplicates or gaps (new rows appear on
//! the first page, not in the middle). The cursor is the hex encoding of
//! `created_at` and `id` joined by a space: opaque to clients, URL-safe, and
//! checked on the way back in.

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

fn encode_cursor(created_at: &str, id: &str) -> String {
    let plain = format!("{created_at} {id}");
    plain.bytes().map(|b| format!("{b:02x}")).collect()
}

fn decode_cursor(cursor: &str) -> Result<(String, String), StoreError> {
    if !cursor.len().is_multiple_of(2) || cursor.len() > 512 {
        return Err(StoreError::InvalidCursor);
    }
    let bytes = (0..cursor.len())
        .step_by(2)
        .map(|i| {
            cursor
                .get(i..i + 2)
                .and_then(|pair| u8::from_str_radix(pair, 16).ok())
        })
        .collect::<Option<Vec<u8>>>()
        .ok_or(StoreError::InvalidCursor)?;
    let plain = String::from_utf8(bytes).map_err(|_| StoreError::InvalidCursor)?;
    let (created_at, id) = plain.split_once(' ').ok_or(StoreError::InvalidCursor)?;
    if created_at.is_empty() || id.is_empty() {
        return Err(StoreError::InvalidCursor);
    }
    Ok((created_at.to_owned(), id.to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cursor_decodes_to_what_was_encoded() {
        let cursor = encode_cursor("2026-12-13T19:10:00.123Z", "abc-def");
        assert!(cursor.bytes().all(|b| b.is_ascii_hexdigit()));
        let (at, id) = decode_cursor(&cursor).unwrap();
        assert_eq!(
            (at.as_str(), id.as_str()),
            ("2026-12-13T19:10:00.123Z", "abc-def")
        );
    }

    #[test]
    fn a_foreign_cursor_is_rejected() {
        for bad in ["", "xyz", "abc", "6161", "zz00"] {
            assert!(decode_cursor(bad).is_err(), "{bad:?}");
        }
    }
}
