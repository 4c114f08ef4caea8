//! The tuned built-in controllers: the navigator with parameters the GA
//! found by `scripts/tuned_recipe.sh` (docs/TUNING.md, "Tuned built-in
//! controllers"), shipped as data with their provenance.
//!
//! Each is a JSON file under `data/tuned/`, compiled in (`include_str!`):
//!
//! ```json
//! {"id": "genetic_fuzzy_tuned", "kind": "genetic_fuzzy", "params": {…},
//!  "provenance": {"recipe": …, "commit": …, "training": …, "validation": …}}
//! ```
//!
//! `params` is exactly the `params` of the controller file `culdesac tune`
//! wrote at the end of the recipe; `provenance` is free-form JSON that
//! `GET /v1/controllers` shows as it is. A tuned kind's parameters are
//! these, and a request's `params` override them field by field, as they
//! override a plain kind's defaults.

use super::NavigatorParams;
use serde_json::Value;
use std::sync::LazyLock;

/// A shipped tuned controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuned {
    /// Its id and kind name (`genetic_fuzzy_tuned`, …).
    pub id: &'static str,
    /// The complete parameters.
    pub params: NavigatorParams,
    /// Where the parameters came from (recipe, seeds, commit, sets, scores).
    pub provenance: Value,
}

/// The cone-sonar controller: tuned with the default 5-ray sonar cones.
pub const CONE: &str = "genetic_fuzzy_tuned";
/// The single-ray controller: tuned with MobileSim's single-ray sonar (`beam_rays = 1`).
pub const RAY1: &str = "genetic_fuzzy_tuned_ray1";

const FILES: [(&str, &str); 2] = [
    (
        CONE,
        include_str!("../../data/tuned/genetic_fuzzy_tuned.json"),
    ),
    (
        RAY1,
        include_str!("../../data/tuned/genetic_fuzzy_tuned_ray1.json"),
    ),
];

fn parse(id: &'static str, text: &str) -> Tuned {
    let file: Value = serde_json::from_str(text)
        .unwrap_or_else(|e| panic!("data/tuned/{id}.json is not JSON: {e}"));
    assert_eq!(file["id"], id, "data/tuned/{id}.json names another id");
    assert_eq!(
        file["kind"], "genetic_fuzzy",
        "data/tuned/{id}.json is not a genetic_fuzzy controller"
    );
    let params: NavigatorParams = crate::validation::from_json_value(file["params"].clone())
        .unwrap_or_else(|e| panic!("data/tuned/{id}.json: invalid params: {e}"));
    let mut v = crate::validation::Validator::new();
    params.validate(&mut v);
    if let Err(e) = v.finish() {
        panic!("data/tuned/{id}.json: params out of bounds: {e}");
    }
    Tuned {
        id,
        params,
        provenance: file["provenance"].clone(),
    }
}

static ALL: LazyLock<Vec<Tuned>> =
    LazyLock::new(|| FILES.iter().map(|(id, text)| parse(id, text)).collect());

/// Every shipped tuned controller: the cone one, then the single-ray one.
pub fn all() -> &'static [Tuned] {
    &ALL
}

/// The shipped controller with this id.
pub fn get(id: &str) -> Option<&'static Tuned> {
    all().iter().find(|t| t.id == id)
}

/// `base` with every field `overrides` names replaced (objects merge
/// recursively, anything else replaces). Parsing the result with the
/// parameters' own deserializer keeps unknown fields and bad values
/// rejected at their pointers.
pub fn merge(mut base: Value, overrides: Value) -> Value {
    match (&mut base, overrides) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                let merged = match b.remove(&k) {
                    Some(old) => merge(old, v),
                    None => v,
                };
                b.insert(k, merged);
            }
            base
        }
        (_, o) => o,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_controller_parses_and_names_its_provenance() {
        // Their genes' bounds: `tuning`'s tests (tuning depends on nav).
        for t in all() {
            assert!(t.provenance["recipe"].is_string(), "{}", t.id);
            assert!(t.provenance["commit"].is_string(), "{}", t.id);
        }
        assert!(get(CONE).is_some() && get(RAY1).is_some());
        assert!(get("genetic_fuzzy").is_none());
    }

    #[test]
    fn merge_replaces_named_fields_and_keeps_the_rest() {
        let base = serde_json::json!({"a": {"x": 1, "y": 2}, "b": 3});
        let out = merge(base, serde_json::json!({"a": {"y": 5, "z": 6}}));
        assert_eq!(
            out,
            serde_json::json!({"a": {"x": 1, "y": 5, "z": 6}, "b": 3})
        );
        assert_eq!(
            merge(serde_json::json!({"a": 1}), serde_json::json!(7)),
            serde_json::json!(7)
        );
    }
}
