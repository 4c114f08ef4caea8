//! List parameters and pages, shared by every list endpoint.
//!
//! Lists are newest first with opaque cursors (keyset pagination in the
//! store, [`crate::store::Cursor`]). Built-in items (the paper's scenarios,
//! the default controllers) come before the stored ones; [`merged_page`]
//! pages through both with one kind of cursor: an offset inside the
//! built-ins, the store's cursor after them. A cursor is the store's
//! URL-safe base64 text, so the schema of `cursor` is that alphabet and the
//! store's maximum length; any string of that schema is either a cursor this
//! server handed out or a 400 naming `cursor`.

use std::future::Future;

use axum::extract::{FromRequestParts, Query};
use axum::http::request::Parts;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::ApiError;
use crate::store::{Cursor, MAX_PAGE_LIMIT, PageRequest, StoreError};

/// Items per page when `limit` is not given.
pub const DEFAULT_PAGE_LIMIT: u32 = 20;

// The `cursor` schema below spells the store's limit as a literal.
const _: () = assert!(crate::store::MAX_CURSOR_LEN == 256);

/// Query parameters of a list.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Items per page, 1 to 100 (default 20).
    #[param(minimum = 1, maximum = 100)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page, as it was; omit for the first
    /// page. Anything else is a 400 naming `cursor`.
    #[param(min_length = 1, max_length = 256, pattern = "^[A-Za-z0-9_-]+$")]
    pub cursor: Option<String>,
}

/// The validated list parameters (400 naming `limit` or `cursor` for a bad
/// value or an unparsable query; a cursor is checked when it is used).
#[derive(Debug, Clone)]
pub struct List {
    /// Items wanted.
    pub limit: u32,
    /// Where to continue.
    pub cursor: Option<String>,
}

impl<S: Send + Sync> FromRequestParts<S> for List {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let Query(params) = Query::<ListParams>::try_from_uri(&parts.uri).map_err(|e| {
            let text = e.body_text();
            let parameter = if text.contains("cursor") {
                "cursor"
            } else {
                "limit"
            };
            ApiError::bad_parameter(parameter, text)
        })?;
        let limit = params.limit.unwrap_or(DEFAULT_PAGE_LIMIT);
        if !(1..=MAX_PAGE_LIMIT).contains(&limit) {
            return Err(ApiError::bad_parameter(
                "limit",
                format!("limit must be between 1 and {MAX_PAGE_LIMIT}, got {limit}"),
            ));
        }
        Ok(List {
            limit,
            cursor: params.cursor,
        })
    }
}

/// One page of a list.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Page<T> {
    /// The items, built-ins first, then newest first.
    pub items: Vec<T>,
    /// Pass as `cursor` for the next page; `null` on the last page.
    pub next_cursor: Option<String>,
}

/// A page of stored items only.
pub async fn stored_page<T, F, Fut>(list: &List, fetch: F) -> Result<Page<T>, ApiError>
where
    F: FnOnce(PageRequest) -> Fut,
    Fut: Future<Output = Result<crate::store::Page<T>, StoreError>>,
{
    let page = fetch(PageRequest {
        limit: list.limit,
        cursor: list.cursor.clone(),
    })
    .await?;
    Ok(Page {
        items: page.items,
        next_cursor: page.next_cursor,
    })
}

/// A page of `builtins` followed by stored items, under one cursor.
pub async fn merged_page<T, F, Fut>(
    builtins: Vec<T>,
    list: &List,
    fetch: F,
) -> Result<Page<T>, ApiError>
where
    F: FnOnce(PageRequest) -> Fut,
    Fut: Future<Output = Result<crate::store::Page<T>, ApiError>>,
{
    let offset = |n: usize| Cursor::Offset(u32::try_from(n).unwrap_or(u32::MAX)).encode();
    let (start, store_cursor) = match list.cursor.as_deref() {
        None => (0, None),
        Some(c) => match Cursor::decode(c)? {
            Cursor::Offset(n) => (n as usize, None),
            Cursor::Stored(_) => (builtins.len(), Some(c.to_owned())),
        },
    };
    if start > builtins.len() {
        return Err(StoreError::InvalidCursor.into());
    }
    let limit = list.limit as usize;
    let mut items: Vec<T> = builtins.into_iter().skip(start).take(limit + 1).collect();
    if items.len() > limit {
        items.truncate(limit);
        return Ok(Page {
            items,
            next_cursor: Some(offset(start + limit)),
        });
    }
    let room = limit - items.len();
    if room == 0 {
        // The built-ins filled the page exactly: the stored items come next
        // (the next page may turn out empty).
        return Ok(Page {
            items,
            next_cursor: Some(offset(start + limit)),
        });
    }
    let stored = fetch(PageRequest {
        limit: u32::try_from(room).unwrap_or(MAX_PAGE_LIMIT),
        cursor: store_cursor,
    })
    .await?;
    items.extend(stored.items);
    Ok(Page {
        items,
        next_cursor: stored.next_cursor,
    })
}
