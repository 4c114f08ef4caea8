//! JSON text → [`serde_json::Value`], rejecting duplicate object keys.
//!
//! `serde_json::from_slice::<Value>` lets the last of two equal keys win
//! silently, so `{"seed": 1, "seed": 2}` would run seed 2 while a client (or
//! a proxy, or a logging tool) that reads the first one sees seed 1. RFC 8259
//! leaves duplicate names' meaning open; the v1 contract makes them an error.
//!
//! [`parse`] is the one pass that builds the value, so detecting duplicates
//! costs nothing beyond what parsing already did: inserting a key into the
//! object's map reports whether it was already there. The current location is
//! a chain of stack frames ([`Path`]), so no pointer is allocated unless a
//! duplicate is found. A body with both a duplicate key and a syntax error is
//! reported as malformed (the walk continues to the end after a duplicate).

use std::collections::BTreeSet;
use std::fmt;

use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};

/// Duplicates reported at most (the rest are counted in the detail).
pub(super) const MAX_REPORTED: usize = 100;

/// One key that appears more than once in the same object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Duplicate {
    /// RFC 6901 pointer of the repeated member, e.g. `/scenario/world/obstacles/0/radius`.
    pub pointer: String,
    /// The key, unescaped.
    pub key: String,
}

/// Why a body was rejected.
#[derive(Debug)]
pub(super) enum StrictError {
    /// Not JSON (syntax, trailing characters, nesting deeper than 128).
    Malformed(serde_json::Error),
    /// Valid JSON, but some object repeats a key: the first [`MAX_REPORTED`]
    /// duplicates in document order, and how many there are in all.
    Duplicates(Vec<Duplicate>, usize),
}

/// Parses `bytes` as one JSON value, rejecting any object with a repeated key.
pub(super) fn parse(bytes: &[u8]) -> Result<Value, StrictError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let mut found = Found::default();
    let value = ValueSeed {
        path: &Path::Root,
        found: &mut found,
    }
    .deserialize(&mut de)
    .map_err(StrictError::Malformed)?;
    de.end().map_err(StrictError::Malformed)?;
    if found.count > 0 {
        return Err(StrictError::Duplicates(found.reported, found.count));
    }
    Ok(value)
}

#[derive(Default)]
struct Found {
    reported: Vec<Duplicate>,
    count: usize,
}

/// Where the value being parsed sits: a linked list through the parser's
/// stack frames, innermost first.
enum Path<'a> {
    Root,
    Key(&'a Path<'a>, &'a str),
    Index(&'a Path<'a>, usize),
}

impl Path<'_> {
    fn pointer(&self) -> String {
        let mut segments = Vec::new();
        let mut at = self;
        loop {
            match at {
                Path::Root => break,
                Path::Key(parent, key) => {
                    segments.push(key.replace('~', "~0").replace('/', "~1"));
                    at = parent;
                }
                Path::Index(parent, index) => {
                    segments.push(index.to_string());
                    at = parent;
                }
            }
        }
        segments.iter().rev().fold(String::new(), |mut p, s| {
            p.push('/');
            p.push_str(s);
            p
        })
    }
}

struct ValueSeed<'p, 'f> {
    path: &'p Path<'p>,
    found: &'f mut Found,
}

impl<'de> DeserializeSeed<'de> for ValueSeed<'_, '_> {
    type Value = Value;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

// The leaves are built exactly as `serde_json::Value`'s own `Deserialize` does.
impl<'de> Visitor<'de> for ValueSeed<'_, '_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }

    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }

    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Number::from_f64(v).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }

    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        loop {
            let path = Path::Index(self.path, items.len());
            let seed = ValueSeed {
                path: &path,
                found: &mut *self.found,
            };
            match seq.next_element_seed(seed)? {
                Some(item) => items.push(item),
                None => break,
            }
        }
        Ok(Value::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut members = Map::new();
        // Keys of this object already reported (allocates only on a duplicate).
        let mut repeated = BTreeSet::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = Path::Key(self.path, &key);
            let value = map.next_value_seed(ValueSeed {
                path: &path,
                found: &mut *self.found,
            })?;
            if !members.contains_key(&key) {
                members.insert(key, value);
            } else if !repeated.contains(&key) {
                // (A third occurrence of the same key is the same problem.)
                self.found.count += 1;
                if self.found.reported.len() < MAX_REPORTED {
                    self.found.reported.push(Duplicate {
                        pointer: path.pointer(),
                        key: key.clone(),
                    });
                }
                repeated.insert(key);
            }
        }
        Ok(Value::Object(members))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn duplicates(text: &str) -> Vec<(String, String)> {
        match parse(text.as_bytes()) {
            Err(StrictError::Duplicates(d, count)) => {
                assert_eq!(count, d.len());
                d.into_iter().map(|d| (d.pointer, d.key)).collect()
            }
            other => panic!("{text}: expected duplicates, got {other:?}"),
        }
    }

    #[test]
    fn values_are_what_serde_json_builds() {
        for text in [
            r#"{"a": [1, -2, 3.5, 1.7976931348623157e308, 5e-324, 18446744073709551615, -9223372036854775808, true, null, "\u00e9\n"], "b": {}}"#,
            "[]",
            "0.1",
            r#""x""#,
            r#"{"nested": {"deep": [[{"k": 0.30000000000000004}]]}}"#,
            "  {\"a\":1}  \n",
        ] {
            let strict = parse(text.as_bytes()).unwrap();
            let plain: Value = serde_json::from_str(text).unwrap();
            assert_eq!(strict, plain, "{text}");
        }
    }

    #[test]
    fn a_repeated_top_level_key_is_named_with_its_pointer() {
        assert_eq!(
            duplicates(r#"{"scenario_id":"u","scenario_id":"snail"}"#),
            [("/scenario_id".to_owned(), "scenario_id".to_owned())]
        );
    }

    #[test]
    fn nested_duplicates_point_through_objects_and_arrays() {
        let text = r#"{"scenario": {"world": {"obstacles": [
            {"type": "circle", "center": [0, 0], "radius": 1, "radius": 2}]}}}"#;
        assert_eq!(
            duplicates(text),
            [(
                "/scenario/world/obstacles/0/radius".to_owned(),
                "radius".to_owned()
            )]
        );
    }

    #[test]
    fn keys_are_compared_unescaped_and_escaped_in_the_pointer() {
        assert_eq!(
            duplicates(r#"{"a/b~c": 1, "a\/b\u007ec": 2}"#),
            [("/a~1b~0c".to_owned(), "a/b~c".to_owned())]
        );
    }

    #[test]
    fn every_repeated_key_is_reported_once_in_document_order() {
        assert_eq!(
            duplicates(r#"{"x": 1, "x": 2, "x": 3, "y": [{"z": 0, "z": 0}], "y": 0}"#),
            [
                ("/x".to_owned(), "x".to_owned()),
                ("/y/0/z".to_owned(), "z".to_owned()),
                ("/y".to_owned(), "y".to_owned()),
            ]
        );
    }

    #[test]
    fn equal_keys_in_different_objects_are_fine() {
        let text = r#"{"a": {"k": 1}, "b": {"k": 1}, "c": [{"k": 1}, {"k": 2}]}"#;
        assert!(parse(text.as_bytes()).is_ok());
    }

    #[test]
    fn malformed_json_wins_over_a_duplicate_before_the_error() {
        for text in [r#"{"a": 1, "a": 2,"#, r#"{"a": 1, "a": 2} x"#, ""] {
            assert!(
                matches!(parse(text.as_bytes()), Err(StrictError::Malformed(_))),
                "{text}"
            );
        }
    }

    #[test]
    fn nesting_is_limited_as_serde_json_limits_it() {
        let deep = "[".repeat(200) + &"]".repeat(200);
        assert!(matches!(
            parse(deep.as_bytes()),
            Err(StrictError::Malformed(_))
        ));
        assert!(serde_json::from_str::<Value>(&deep).is_err());
    }

    #[test]
    fn reports_are_capped_and_counted() {
        let members: Vec<String> = (0..150).map(|i| format!(r#""k{i}": [0, 0]"#)).collect();
        let body = format!("{{{0}, {0}}}", members.join(", "));
        match parse(body.as_bytes()) {
            Err(StrictError::Duplicates(d, count)) => {
                assert_eq!((d.len(), count), (MAX_REPORTED, 150));
                assert_eq!(d[0].pointer, "/k0");
            }
            other => panic!("{other:?}"),
        }
    }
}
