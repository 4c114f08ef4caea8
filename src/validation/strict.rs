//! Reading a JSON value exactly as its JSON Schema reads it.
//!
//! serde's derived code is more lenient than the published schema in two
//! ways, and a client generated from the schema (or a contract tester) can
//! tell:
//!
//! - a struct also deserialises from an array of its fields in order, so
//!   `"robot": []` or `"goal": [1, 2]` would pass where the schema says
//!   `object`;
//! - an integer field refuses `5.0`, which JSON Schema counts as the integer
//!   5 (an integer is any number with a zero fractional part).
//!
//! [`Strict`] is a `serde::Deserializer` over an owned [`Value`] that behaves
//! like `serde_json::Value`'s own, except that structs accept objects only
//! and integers accept integral floats. Every other value reaches the visitor
//! unchanged, so numbers round-trip bit for bit.

use serde::de::value::{MapAccessDeserializer, MapDeserializer, SeqDeserializer};
use serde::de::{self, Deserializer, IntoDeserializer, Unexpected, Visitor};
use serde_json::{Number, Value};

/// A JSON value read with the schema's rules (see the module docs).
#[derive(Debug)]
pub struct Strict(pub Value);

type Error = serde_json::Error;

fn unexpected(value: &Value) -> Unexpected<'_> {
    match value {
        Value::Null => Unexpected::Unit,
        Value::Bool(b) => Unexpected::Bool(*b),
        Value::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), _, _) => Unexpected::Unsigned(u),
            (_, Some(i), _) => Unexpected::Signed(i),
            (_, _, Some(f)) => Unexpected::Float(f),
            _ => Unexpected::Other("number"),
        },
        Value::String(s) => Unexpected::Str(s),
        Value::Array(_) => Unexpected::Seq,
        Value::Object(_) => Unexpected::Map,
    }
}

/// `5.0` as the integer 5; any other number as it is.
fn integral(n: &Number) -> Option<Value> {
    let f = n.as_f64()?;
    if n.is_f64() && f.fract() == 0.0 && f.abs() < 9_007_199_254_740_992.0 {
        // Below 2^53 in magnitude every integral f64 is an exact i64.
        let i = f as i64;
        return Some(Value::from(i));
    }
    None
}

impl IntoDeserializer<'_, Error> for Strict {
    type Deserializer = Strict;
    fn into_deserializer(self) -> Strict {
        self
    }
}

macro_rules! integer {
    ($($method:ident)*) => {$(
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
            match &self.0 {
                Value::Number(n) => match integral(n) {
                    Some(i) => Strict(i).deserialize_any(visitor),
                    None => self.deserialize_any(visitor),
                },
                _ => self.deserialize_any(visitor),
            }
        }
    )*};
}

impl<'de> Deserializer<'de> for Strict {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_unit(),
            Value::Bool(b) => visitor.visit_bool(b),
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    visitor.visit_u64(u)
                } else if let Some(i) = n.as_i64() {
                    visitor.visit_i64(i)
                } else {
                    visitor.visit_f64(n.as_f64().unwrap_or(f64::NAN))
                }
            }
            Value::String(s) => visitor.visit_string(s),
            Value::Array(items) => {
                let mut seq = SeqDeserializer::new(items.into_iter().map(Strict));
                let value = visitor.visit_seq(&mut seq)?;
                seq.end()?;
                Ok(value)
            }
            Value::Object(map) => {
                let mut access = MapDeserializer::new(map.into_iter().map(|(k, v)| (k, Strict(v))));
                let value = visitor.visit_map(&mut access)?;
                access.end()?;
                Ok(value)
            }
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_none(),
            _ => visitor.visit_some(self),
        }
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match &self.0 {
            Value::Object(_) => self.deserialize_any(visitor),
            other => Err(de::Error::invalid_type(unexpected(other), &visitor)),
        }
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.0 {
            Value::String(s) => visitor.visit_enum(s.into_deserializer()),
            Value::Object(map) if map.len() == 1 => {
                let access = MapDeserializer::new(map.into_iter().map(|(k, v)| (k, Strict(v))));
                visitor.visit_enum(MapAccessDeserializer::new(access))
            }
            other => Err(de::Error::invalid_type(unexpected(&other), &visitor)),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_newtype_struct(self)
    }

    integer! {
        deserialize_u8 deserialize_u16 deserialize_u32 deserialize_u64 deserialize_u128
        deserialize_i8 deserialize_i16 deserialize_i32 deserialize_i64 deserialize_i128
    }

    serde::forward_to_deserialize_any! {
        bool f32 f64 char str string bytes byte_buf unit unit_struct seq tuple
        tuple_struct map identifier ignored_any
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;
    use serde_json::json;

    use super::Strict;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Point {
        x: f64,
        #[serde(default)]
        n: Option<u32>,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    struct Outer {
        p: Option<Point>,
        seeds: Vec<u64>,
        #[serde(default)]
        kind: Option<Kind>,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(rename_all = "snake_case")]
    enum Kind {
        Plain,
    }

    fn read<T: for<'de> Deserialize<'de>>(v: serde_json::Value) -> Result<T, String> {
        T::deserialize(Strict(v)).map_err(|e| e.to_string())
    }

    #[test]
    fn a_struct_given_as_an_array_is_refused() {
        let e = read::<Outer>(json!({"p": [1.0], "seeds": []})).unwrap_err();
        assert!(
            e.contains("invalid type: sequence, expected struct Point"),
            "{e}"
        );
        // serde_json's own Value accepts it: the reason this module exists.
        assert!(serde_json::from_value::<Outer>(json!({"p": [1.0], "seeds": []})).is_ok());
    }

    #[test]
    fn integral_floats_are_integers_and_other_floats_are_not() {
        let o: Outer =
            read(json!({"p": {"x": 2, "n": 5.0}, "seeds": [1.0, 18446744073709551615u64]}))
                .unwrap();
        assert_eq!(o.p, Some(Point { x: 2.0, n: Some(5) }));
        assert_eq!(o.seeds, vec![1, u64::MAX]);
        let e = read::<Outer>(json!({"p": {"x": 1, "n": 5.5}, "seeds": []})).unwrap_err();
        assert!(e.contains("invalid type: floating point `5.5`"), "{e}");
        let e = read::<Outer>(json!({"seeds": [-1.0]})).unwrap_err();
        assert!(e.contains("invalid value: integer `-1`"), "{e}");
    }

    #[test]
    fn floats_reach_the_visitor_unchanged() {
        let x: f64 = 0.1 + 0.2;
        let p: Point = read(json!({"x": x})).unwrap();
        assert_eq!(p.x.to_bits(), x.to_bits());
    }

    #[test]
    fn unknown_fields_nulls_and_unit_enums_behave_as_serde_json() {
        let e = read::<Point>(json!({"x": 1, "y": 2})).unwrap_err();
        assert!(e.contains("unknown field `y`"), "{e}");
        let o: Outer = read(json!({"p": null, "seeds": [], "kind": "plain"})).unwrap();
        assert_eq!(o.kind, Some(Kind::Plain));
        assert!(read::<Outer>(json!({"seeds": [], "kind": "other"})).is_err());
    }
}
