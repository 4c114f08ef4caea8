//! Who made a row, and whose rows a read sees.
//!
//! Every stored resource (job, scenario, controller) records its [`Owner`]:
//! the principal (an API key's name) and the key. A row made without a key —
//! before keys existed, or while the service ran open — has no owner. Reads
//! by id return the row with its owner and the HTTP layer decides; lists
//! filter in SQL with [`Sees`], so keyset paging stays exact.

/// The principal and key that made a row; both `None` without a key.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Owner {
    /// The principal: the name of the key that made it.
    pub name: Option<String>,
    /// The id of that key.
    pub key_id: Option<String>,
}

/// Whose rows a list returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sees<'a> {
    /// Every row (an admin, the workers).
    Everything,
    /// The rows of one principal; `None` is the rows made without a key.
    Owner(Option<&'a str>),
}

impl Sees<'_> {
    /// `true` when every row is seen (bound to the `$1 OR owner IS NOT DISTINCT FROM $2` of list queries).
    pub(crate) fn all(self) -> bool {
        matches!(self, Sees::Everything)
    }

    /// The principal whose rows are seen (the `$2` of that condition; `IS NOT DISTINCT FROM` is null-safe equality on both backends, so `NULL` selects the rows made without a key).
    pub(crate) fn owner(self) -> Option<String> {
        match self {
            Sees::Everything => None,
            Sees::Owner(name) => name.map(str::to_owned),
        }
    }

    /// Whether a row owned by `owner` is seen.
    pub fn includes(self, owner: Option<&str>) -> bool {
        match self {
            Sees::Everything => true,
            Sees::Owner(name) => name == owner,
        }
    }
}
