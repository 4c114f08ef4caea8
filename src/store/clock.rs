//! Timestamps as sortable text, and JSON columns as text.
//!
//! Times come from the application clock, not from SQL (`now()` differs between
//! backends), formatted as RFC 3339 UTC with exactly three fractional digits so
//! that comparing the text compares the instants (lease expiry is such a
//! comparison).

use std::sync::Mutex;
use std::time::Duration;

use serde_json::Value;
use time::OffsetDateTime;
use time::format_description::FormatItem;
use time::macros::format_description;

use super::StoreError;

const FORMAT: &[FormatItem<'static>] =
    format_description!("[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z");

/// Formats an instant in the stored timestamp format.
pub(crate) fn format(at: OffsetDateTime) -> String {
    let utc = at.to_offset(time::UtcOffset::UTC);
    // The format has only numeric components of a valid date: it cannot fail
    // for years 0..=9999; fall back to RFC 3339 rather than panic beyond that.
    utc.format(FORMAT)
        .or_else(|_| utc.format(&time::format_description::well_known::Rfc3339))
        .unwrap_or_default()
}

/// Parses a stored timestamp (`None` for anything else).
pub(crate) fn parse(text: &str) -> Option<OffsetDateTime> {
    time::PrimitiveDateTime::parse(text, FORMAT)
        .ok()
        .map(time::PrimitiveDateTime::assume_utc)
}

/// The current time, formatted.
pub(crate) fn now() -> String {
    format(OffsetDateTime::now_utc())
}

/// The UUIDv7 clock of this process: it never goes back (a clock stepped
/// backwards reuses the latest instant seen) and counts within a millisecond.
static ID_CLOCK: Mutex<uuid::ContextV7> = Mutex::new(uuid::ContextV7::new());

/// A new row's id (a UUIDv7 string) and creation time, from one reading of
/// [`ID_CLOCK`]: each call's `(created_at, id)` sorts after the previous
/// call's, also within one millisecond, so generating both under the write
/// lock makes newest-first order the commit order.
pub(crate) fn new_row() -> (String, String) {
    let at = uuid::Timestamp::now(&ID_CLOCK);
    let (secs, nanos) = at.to_unix();
    let created_at = i64::try_from(secs)
        .ok()
        .and_then(|s| OffsetDateTime::from_unix_timestamp(s).ok())
        .map_or_else(OffsetDateTime::now_utc, |t| {
            t + time::Duration::nanoseconds(i64::from(nanos))
        });
    (uuid::Uuid::new_v7(at).to_string(), format(created_at))
}

/// Leases longer than this are treated as this long (so the expiry stays a
/// representable four-digit-year date).
const MAX_LEASE: Duration = Duration::from_secs(100 * 365 * 24 * 3600);

/// The current time and the time `lease` from now, formatted.
pub(crate) fn now_and_after(lease: Duration) -> (String, String) {
    let now = OffsetDateTime::now_utc();
    let lease = time::Duration::try_from(lease.min(MAX_LEASE)).unwrap_or(time::Duration::ZERO);
    (format(now), format(now + lease))
}

/// Serializes a JSON value for a TEXT column.
pub(crate) fn json_text(value: &Value) -> String {
    // Serializing a `Value` to a string cannot fail (its keys are strings).
    value.to_string()
}

/// Parses a JSON TEXT column.
pub(crate) fn parse_json(column: &str, text: &str) -> Result<Value, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("{column}: {e}")))
}

/// Parses an optional JSON TEXT column.
pub(crate) fn parse_json_opt(
    column: &str,
    text: Option<String>,
) -> Result<Option<Value>, StoreError> {
    text.map(|t| parse_json(column, &t)).transpose()
}
