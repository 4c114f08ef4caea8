//! Lists and their cursors: time-ordered ids, opaque cursors, and the
//! `cursor` schema that says exactly what the server accepts.

use serde_json::{Value, json};

use crate::helpers::*;

const LISTS: [&str; 5] = [
    "/v1/scenarios",
    "/v1/controllers",
    "/v1/episodes",
    "/v1/tuning-jobs",
    "/v1/comparisons",
];

fn is_uuid_v7(id: &str) -> bool {
    let bytes = id.as_bytes();
    id.len() == 36
        && bytes[14] == b'7'
        && id
            .bytes()
            .all(|b| b == b'-' || b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

fn is_cursor_text(c: &str) -> bool {
    (1..=256).contains(&c.len())
        && c.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

async fn store_scenarios(app: &TestApp, n: usize) -> Vec<String> {
    let mut ids = Vec::new();
    for i in 0..n {
        let mut world = crate::scenarios::box_world();
        world["name"] = json!(format!("box {i}"));
        let r = app.post_json("/v1/scenarios", &world).await;
        assert_eq!(r.status(), 201);
        let created: Value = r.json().await.unwrap();
        ids.push(created["id"].as_str().unwrap().to_owned());
    }
    ids
}

#[tokio::test]
async fn new_ids_are_uuid_v7_and_lists_come_back_in_creation_order() {
    let app = spawn_app().await;
    let mut stored = store_scenarios(&app, 12).await;
    assert!(stored.iter().all(|id| is_uuid_v7(id)), "{stored:?}");
    let mut sorted = stored.clone();
    sorted.sort();
    assert_eq!(sorted, stored, "ids sort in creation order");
    let episodes: Vec<String> = {
        let mut ids = Vec::new();
        for seed in 0..5 {
            ids.push(
                app.submit_episode(json!({"scenario_id": "u", "seed": seed, "max_steps": 5}))
                    .await,
            );
        }
        ids
    };
    assert!(episodes.iter().all(|id| is_uuid_v7(id)), "{episodes:?}");

    // Scenarios: built-ins, then stored newest first, in pages of 5 that
    // cross from one to the other.
    let items = all_pages(&app, "/v1/scenarios", 5).await;
    let ids: Vec<&str> = items.iter().map(|s| s["id"].as_str().unwrap()).collect();
    let n = culdesac::builtin::NAMES.len();
    assert_eq!(&ids[..n], culdesac::builtin::NAMES);
    stored.reverse();
    assert_eq!(&ids[n..], stored);

    // Episodes, newest first, one per page.
    let items = all_pages(&app, "/v1/episodes", 1).await;
    let ids: Vec<&str> = items.iter().map(|e| e["id"].as_str().unwrap()).collect();
    let newest_first: Vec<&str> = episodes.iter().rev().map(String::as_str).collect();
    assert_eq!(ids, newest_first);
    app.stop().await;
}

#[tokio::test]
async fn rows_created_while_a_client_pages_appear_neither_twice_nor_in_place_of_others() {
    let app = spawn_app().await;
    let before = store_scenarios(&app, 10).await;
    let n = culdesac::builtin::NAMES.len();
    // Start in the stored part of the list, then keep adding while paging.
    let first = app
        .get_json(&format!("/v1/scenarios?limit={}", n + 2))
        .await;
    let mut seen: Vec<String> = first["items"].as_array().unwrap()[n..]
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_owned())
        .collect();
    let mut cursor = first["next_cursor"].as_str().unwrap().to_owned();
    loop {
        store_scenarios(&app, 2).await;
        let page = app
            .get_json(&format!("/v1/scenarios?limit=3&cursor={cursor}"))
            .await;
        seen.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| s["id"].as_str().unwrap().to_owned()),
        );
        match page["next_cursor"].as_str() {
            Some(c) => cursor = c.to_owned(),
            None => break,
        }
    }
    let mut expected = before;
    expected.reverse();
    assert_eq!(seen, expected, "exactly the rows from before, newest first");
    app.stop().await;
}

#[tokio::test]
async fn cursors_are_opaque_and_anything_else_is_a_400_naming_cursor() {
    let app = spawn_app().await;
    store_scenarios(&app, 3).await;
    // Cursors handed out: inside the built-ins, and among stored rows.
    let inside = app.get_json("/v1/scenarios?limit=2").await["next_cursor"]
        .as_str()
        .unwrap()
        .to_owned();
    let n = culdesac::builtin::NAMES.len();
    let stored = app
        .get_json(&format!("/v1/scenarios?limit={}", n + 1))
        .await["next_cursor"]
        .as_str()
        .unwrap()
        .to_owned();
    for c in [&inside, &stored] {
        assert!(is_cursor_text(c), "{c}");
    }
    let mut edited = stored.clone().into_bytes();
    let middle = edited.len() / 2;
    edited[middle] = if edited[middle] == b'A' { b'B' } else { b'A' };
    let edited = String::from_utf8(edited).unwrap();
    let long = "A".repeat(257);
    // The formats before opaque cursors: `b<index>`, `s<hex>`, hex.
    let legacy = ["b2", "s", "s3230", "3230323620616263"];
    let garbage = [
        "",
        "zz",
        "A",
        "AAAA",
        "%2B%2F",
        "a=b",
        long.as_str(),
        edited.as_str(),
    ];
    for list in LISTS {
        for bad in legacy.iter().chain(&garbage) {
            let path = format!("{list}?cursor={bad}");
            let body = assert_problem_of(app.get(&path).await, 400, list).await;
            assert_eq!(body["errors"][0]["parameter"], "cursor", "{path}: {body}");
        }
    }
    // A position inside the built-ins means nothing to a list without them.
    for list in ["/v1/episodes", "/v1/tuning-jobs", "/v1/comparisons"] {
        let body = assert_problem(app.get(&format!("{list}?cursor={inside}")).await, 400).await;
        assert_eq!(body["errors"][0]["parameter"], "cursor");
    }
    app.stop().await;
}

/// Strings the `cursor` schema allows, from a fixed pseudo-random sequence.
fn schema_valid_cursors() -> Vec<String> {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    (0..300)
        .map(|i| {
            let len = match i % 3 {
                0 => 1 + (next() % 8) as usize,
                1 => 30 + (next() % 70) as usize,
                _ => 1 + (next() % 256) as usize,
            };
            (0..len)
                .map(|_| ALPHABET[(next() % 64) as usize] as char)
                .collect()
        })
        .collect()
}

#[tokio::test]
async fn what_the_cursor_schema_allows_is_answered_200_or_400_never_worse() {
    let app = spawn_app().await;
    let doc = app.get_json("/openapi.json").await;
    let cursor = doc["paths"]["/v1/episodes"]["get"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "cursor")
        .unwrap()["schema"]
        .clone();
    assert_eq!(
        cursor,
        json!({"type": "string", "minLength": 1, "maxLength": 256, "pattern": "^[A-Za-z0-9_-]+$"})
    );
    for c in schema_valid_cursors() {
        for list in ["/v1/scenarios", "/v1/episodes"] {
            let r = app.get(&format!("{list}?cursor={c}")).await;
            let status = r.status().as_u16();
            assert!(status == 200 || status == 400, "{list} {c}: {status}");
            if status == 400 {
                assert_problem(r, 400).await;
            }
        }
    }
    app.stop().await;
}

#[tokio::test]
async fn the_document_declares_what_the_layers_answer_on_every_operation() {
    let app = spawn_app().await;
    let doc = app.get_json("/openapi.json").await;
    let mut bodies = 0;
    let mut lists = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let responses = &op["responses"];
            let problem = |status: &str| {
                responses[status]["content"]["application/problem+json"]["schema"]["$ref"]
                    == "#/components/schemas/Problem"
            };
            if op.get("requestBody").is_some() {
                bodies += 1;
                for status in ["400", "408", "413", "415", "422"] {
                    assert!(problem(status), "{method} {path} does not declare {status}");
                }
            }
            let pages = op["parameters"]
                .as_array()
                .is_some_and(|ps| ps.iter().any(|p| p["name"] == "cursor"));
            if pages {
                lists += 1;
                assert!(problem("400"), "{method} {path} does not declare 400");
            }
        }
    }
    // Bodies: scenarios, import, episodes, tuning, comparisons; sessions, step, steps, episode tables.
    assert_eq!((bodies, lists), (9, LISTS.len()));
    let problem = &doc["components"]["schemas"]["Problem"]["properties"];
    for field in ["instance", "request_id"] {
        assert_eq!(problem[field]["type"], "string", "{field}");
        assert!(problem[field]["description"].is_string(), "{field}");
    }
    app.stop().await;
}
