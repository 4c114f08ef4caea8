//! Precise validation errors for everything a user can hand the core.
//!
//! Every error names the offending field with a JSON pointer (RFC 6901) into
//! the document the user sent, and says in one sentence what is wrong, so the
//! HTTP layer can answer RFC 9457 problem+json and the CLI can print a line a
//! person understands. The core validates once at its boundary; after that it
//! is infallible (outcomes such as a collision are values, not errors).

use std::fmt;

mod strict;
pub use strict::Strict;

/// One thing wrong with the input.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldError {
    /// JSON pointer to the field, e.g. `/world/obstacles/2/radius`.
    pub pointer: String,
    /// A human sentence.
    pub message: String,
}

/// All that is wrong with one input (never empty).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ValidationErrors(pub Vec<FieldError>);

impl ValidationErrors {
    /// A single error.
    pub fn one(pointer: impl Into<String>, message: impl Into<String>) -> Self {
        Self(vec![FieldError {
            pointer: pointer.into(),
            message: message.into(),
        }])
    }

    /// The first error (there is always one).
    pub fn first(&self) -> &FieldError {
        &self.0[0]
    }

    /// Prefixes every pointer, for nested documents (`/scenario` + `/goal/x`).
    pub fn under(mut self, prefix: &str) -> Self {
        for e in &mut self.0 {
            e.pointer = format!("{prefix}{}", e.pointer);
        }
        self
    }
}

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            let at = if e.pointer.is_empty() {
                "(document)"
            } else {
                &e.pointer
            };
            write!(f, "{at}: {}", e.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for ValidationErrors {}

/// Collects errors while walking a document.
#[derive(Debug, Default)]
pub struct Validator {
    errors: Vec<FieldError>,
}

impl Validator {
    /// A validator with no errors yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records an error.
    pub fn error(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.errors.push(FieldError {
            pointer: pointer.into(),
            message: message.into(),
        });
    }

    /// Records `message` unless `ok`.
    pub fn check(&mut self, ok: bool, pointer: impl Into<String>, message: impl Into<String>) {
        if !ok {
            self.error(pointer, message);
        }
    }

    /// Checks that `value` is finite and inside `[lo, hi]`; returns whether it is.
    pub fn in_range(&mut self, value: f64, lo: f64, hi: f64, pointer: &str, what: &str) -> bool {
        if !value.is_finite() {
            self.error(pointer, format!("{what} must be a finite number"));
            false
        } else if value < lo || value > hi {
            self.error(
                pointer,
                format!("{what} must be between {lo} and {hi}, got {value}"),
            );
            false
        } else {
            true
        }
    }

    /// Checks that `value` is finite and `lo < value ≤ hi`.
    pub fn positive_up_to(&mut self, value: f64, hi: f64, pointer: &str, what: &str) -> bool {
        if !value.is_finite() {
            self.error(pointer, format!("{what} must be a finite number"));
            false
        } else if value <= 0.0 || value > hi {
            self.error(
                pointer,
                format!("{what} must be greater than 0 and at most {hi}, got {value}"),
            );
            false
        } else {
            true
        }
    }

    /// Whether any error was recorded.
    pub fn has_errors(&self) -> bool {
        !self.errors.is_empty()
    }

    /// `Ok(())` if nothing was recorded.
    pub fn finish(self) -> Result<(), ValidationErrors> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(ValidationErrors(self.errors))
        }
    }
}

/// Deserialises a JSON value into `T` with the JSON Schema's reading of it
/// ([`Strict`]: structs are objects, `5.0` is an integer), turning serde's
/// error into a [`ValidationErrors`] whose pointer is the path of the bad
/// field (so `{"goal": {"xx": 1}}` points at `/goal`, naming the unknown field).
pub fn from_json_value<T: serde::de::DeserializeOwned>(
    value: serde_json::Value,
) -> Result<T, ValidationErrors> {
    if let Some(pointer) = numeric_kind(&value, String::new()) {
        return Err(ValidationErrors::one(
            pointer,
            "a kind is a name (a string), not a number",
        ));
    }
    serde_path_to_error::deserialize(Strict(value)).map_err(path_error)
}

/// The pointer of the first `kind` whose value is not a string. serde's
/// tagged enums (planners, controllers) would take a number there as the
/// index of a variant (`"kind": 0` as the first one), which no schema allows.
fn numeric_kind(value: &serde_json::Value, at: String) -> Option<String> {
    use serde_json::Value;
    match value {
        Value::Object(map) => map.iter().find_map(|(key, v)| {
            let here = format!("{at}/{}", key.replace('~', "~0").replace('/', "~1"));
            if key == "kind" && !v.is_string() && !v.is_null() {
                Some(here)
            } else {
                numeric_kind(v, here)
            }
        }),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, v)| numeric_kind(v, format!("{at}/{i}"))),
        _ => None,
    }
}

/// Like [`from_json_value`], from JSON text (malformed JSON points at `""`).
pub fn from_json_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ValidationErrors> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        let mut message = e.to_string();
        if let Some(i) = message.find(" at line ") {
            message.truncate(i);
        }
        ValidationErrors::one("", message)
    })?;
    from_json_value(value)
}

fn path_error(e: serde_path_to_error::Error<serde_json::Error>) -> ValidationErrors {
    let mut pointer = String::new();
    for seg in e.path().iter() {
        use serde_path_to_error::Segment;
        match seg {
            Segment::Seq { index } => pointer.push_str(&format!("/{index}")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                pointer.push('/');
                pointer.push_str(&key.replace('~', "~0").replace('/', "~1"));
            }
            Segment::Unknown => {}
        }
    }
    let inner = e.into_inner();
    // serde_json appends " at line L column C"; keep the sentence, drop the position.
    let mut message = inner.to_string();
    if let Some(i) = message.find(" at line ") {
        message.truncate(i);
    }
    ValidationErrors::one(pointer, message)
}
