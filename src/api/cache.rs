//! HTTP caching of completed episodes: validators, `Cache-Control`, `304`,
//! and a bounded in-memory cache of their serialized bodies.
//!
//! # What is cacheable
//!
//! Only a **completed** episode is immutable: its row, its trajectory and its
//! picture never change again (a completed job is never claimed, requeued or
//! failed; deleting it evicts it here, see below). Its `GET /v1/episodes/{id}`, every
//! representation of its trajectory and its `plot.svg` carry a strong `ETag`
//! and `Cache-Control: private, max-age=31536000, immutable` (`private`
//! because issue 11 will make resources belong to an API key), and answer an
//! `If-None-Match` that matches with `304 Not Modified`. Anything else —
//! queued, running, and also failed or cancelled (terminal, but nothing in
//! the contract promises that they stay so) — is `Cache-Control: no-cache`
//! without a validator.
//!
//! # ETags
//!
//! An ETag is a 128-bit FNV-1a hash, as 32 hex digits, of the resource kind,
//! the episode id, its completion (finish time and attempt), the
//! representation (format, `fields`, `every`, `Last-Event-ID` for SSE) and
//! [`ETAG_EPOCH`] — so it is the same on every server holding the same
//! database, and changes with the server version. Bump [`ETAG_EPOCH`] when a
//! representation changes within a version. The episode's own ETag hashes
//! its JSON body as well.
//!
//! A content-coded response is a different representation, so
//! [`etags_per_encoding`] (outside the compression layer) appends the coding:
//! `"<hash>"` identity, `"<hash>-gzip"`, `"<hash>-br"`, `"<hash>-zstd"`.
//! Handlers match `If-None-Match` on the hash, and a 304 repeats the tag the
//! client sent.
//!
//! # The read cache
//!
//! [`ReadCache`] keeps serialized bodies of completed episodes (their JSON
//! view and their SVG picture) keyed by episode id, filled on first read and
//! never holding a non-terminal state. It is bounded by bytes: at most
//! [`CACHE_BUDGET_BYTES`] in all (body + key + ETag + a fixed per-entry
//! overhead), bodies over [`MAX_ENTRY_BYTES`] are not kept, and the least
//! recently used entries go first. Trajectories are not cached: they are
//! streamed from the store.
//!
//! Deleting a completed episode (retention, see [`crate::retention`]) calls
//! [`ReadCache::evict`] after the deletion committed. The id is also
//! remembered (the last [`TOMBSTONES`] evicted ids), and a remembered id is
//! never inserted again: a read that loaded the episode just before it was
//! deleted cannot put it back. (Ids are never reused.)

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex};

use axum::body::{Body, Bytes};
use axum::extract::Request;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::store::{JobRecord, JobStatus, Owner};

/// `Cache-Control` of an immutable (completed) resource.
pub const IMMUTABLE: &str = "private, max-age=31536000, immutable";
/// `Cache-Control` of a resource that may still change.
pub const NO_CACHE: &str = "no-cache";
/// Part of every ETag: changes with the server version, and by hand when a
/// representation changes.
pub const ETAG_EPOCH: &str = concat!("culdesac/", env!("CARGO_PKG_VERSION"), "/1");
/// The most bytes the read cache holds.
pub const CACHE_BUDGET_BYTES: usize = 32 * 1024 * 1024;
/// Bodies larger than this are served but not cached.
pub const MAX_ENTRY_BYTES: usize = 1024 * 1024;
/// Bookkeeping counted per entry on top of its bytes (map slots, the key
/// twice, the `Bytes` and `Arc` headers).
const ENTRY_OVERHEAD: usize = 160;
/// How many evicted ids the cache remembers, refusing to insert them again.
pub const TOMBSTONES: usize = 4096;
/// The content codings the compression layer may apply.
const CODINGS: [&str; 4] = ["gzip", "br", "zstd", "deflate"];

/// What a completed episode answers with, ready to send.
#[derive(Clone, Debug)]
pub struct Cached {
    /// The body.
    pub body: Bytes,
    /// Its strong ETag (identity coding).
    pub etag: HeaderValue,
    /// The episode's completion (see [`completion`]).
    pub completion: Arc<str>,
    /// Whose episode it is: a hit is served only to a caller that may see
    /// it (anyone else gets the 404 of the store path).
    pub owner: Owner,
}

/// What an entry is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// `GET /v1/episodes/{id}`.
    Episode,
    /// `GET /v1/episodes/{id}/plot.svg`.
    Plot,
}

type Key = (Kind, Arc<str>);

struct Slot {
    value: Cached,
    tick: u64,
    cost: usize,
}

#[derive(Default)]
struct Lru {
    map: HashMap<Key, Slot>,
    /// Recency: tick of last use → key; the first is the least recent.
    order: BTreeMap<u64, Key>,
    tick: u64,
    bytes: usize,
    /// Evicted ids, oldest first, at most [`TOMBSTONES`]; and as a set.
    gone: VecDeque<Arc<str>>,
    gone_set: HashSet<Arc<str>>,
}

/// A byte-bounded LRU map of completed episodes' bodies (see the module
/// documentation). Cheap to share behind an `Arc`; one short lock per call.
pub struct ReadCache {
    inner: Mutex<Lru>,
    budget: usize,
    max_entry: usize,
}

impl Default for ReadCache {
    fn default() -> Self {
        ReadCache::new(CACHE_BUDGET_BYTES, MAX_ENTRY_BYTES)
    }
}

impl ReadCache {
    /// A cache of at most `budget` bytes, keeping bodies of at most
    /// `max_entry` bytes.
    pub fn new(budget: usize, max_entry: usize) -> Self {
        ReadCache {
            inner: Mutex::new(Lru::default()),
            budget,
            max_entry,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Lru> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The entry for `id`, marking it as recently used.
    pub fn get(&self, kind: Kind, id: &str) -> Option<Cached> {
        let key: Key = (kind, Arc::from(id));
        let mut lru = self.lock();
        lru.tick += 1;
        let tick = lru.tick;
        let slot = lru.map.get_mut(&key)?;
        let old = std::mem::replace(&mut slot.tick, tick);
        let value = slot.value.clone();
        if let Some(k) = lru.order.remove(&old) {
            lru.order.insert(tick, k);
        }
        Some(value)
    }

    /// Keeps `value` for `id` (unless it is too large), evicting the least
    /// recently used entries to stay within the budget.
    pub fn insert(&self, kind: Kind, id: &str, value: Cached) {
        let cost = value.body.len()
            + value.etag.len()
            + value.completion.len()
            + 2 * id.len()
            + ENTRY_OVERHEAD;
        if value.body.len() > self.max_entry || cost > self.budget {
            return;
        }
        let key: Key = (kind, Arc::from(id));
        let mut lru = self.lock();
        if lru.gone_set.contains(id) {
            return;
        }
        if let Some(old) = lru.map.remove(&key) {
            lru.order.remove(&old.tick);
            lru.bytes -= old.cost;
        }
        while lru.bytes + cost > self.budget {
            let Some((_, victim)) = lru.order.pop_first() else {
                break;
            };
            if let Some(slot) = lru.map.remove(&victim) {
                lru.bytes -= slot.cost;
            }
        }
        lru.tick += 1;
        let tick = lru.tick;
        lru.order.insert(tick, key.clone());
        lru.map.insert(key, Slot { value, tick, cost });
        lru.bytes += cost;
    }

    /// Drops every entry of `id` (a deleted episode) and refuses to keep it
    /// again.
    pub fn evict(&self, id: &str) {
        let id: Arc<str> = Arc::from(id);
        let mut lru = self.lock();
        for kind in [Kind::Episode, Kind::Plot] {
            if let Some(slot) = lru.map.remove(&(kind, Arc::clone(&id))) {
                lru.order.remove(&slot.tick);
                lru.bytes -= slot.cost;
            }
        }
        if lru.gone_set.insert(Arc::clone(&id)) {
            lru.gone.push_back(id);
            while lru.gone.len() > TOMBSTONES {
                if let Some(old) = lru.gone.pop_front() {
                    lru.gone_set.remove(&old);
                }
            }
        }
    }

    /// Entries and bytes held.
    #[cfg(test)]
    fn usage(&self) -> (usize, usize) {
        let lru = self.lock();
        (lru.map.len(), lru.bytes)
    }
}

/// The completion of a completed job — its finish time and attempt — or
/// `None` for any other status (which is not cacheable).
pub fn completion(job: &JobRecord) -> Option<Arc<str>> {
    (job.status == JobStatus::Completed).then(|| {
        Arc::from(format!(
            "{}#{}",
            job.finished_at.as_deref().unwrap_or(""),
            job.attempts
        ))
    })
}

/// A strong ETag: the 128-bit FNV-1a hash of `parts` (each length-prefixed)
/// and [`ETAG_EPOCH`], quoted.
pub fn strong_etag(parts: &[&[u8]]) -> HeaderValue {
    const OFFSET: u128 = 0x6c62272e07bb014262b821756295c58d;
    const PRIME: u128 = 0x0000000001000000000000000000013b;
    let mut hash = OFFSET;
    let mut feed = |bytes: &[u8]| {
        for b in (bytes.len() as u64).to_le_bytes().iter().chain(bytes) {
            hash ^= u128::from(*b);
            hash = hash.wrapping_mul(PRIME);
        }
    };
    feed(ETAG_EPOCH.as_bytes());
    for part in parts {
        feed(part);
    }
    HeaderValue::from_str(&format!("\"{hash:032x}\"")).expect("hex is a valid header value")
}

/// The opaque part of an entity tag (`W/"abc"` → `abc`), if it is one.
fn opaque(tag: &str) -> Option<&str> {
    let tag = tag.trim();
    let tag = tag.strip_prefix("W/").unwrap_or(tag);
    tag.strip_prefix('"')?.strip_suffix('"')
}

/// The entity tag in `If-None-Match` that matches `etag` (ours, identity)
/// under weak comparison, in any content coding; `*` matches too. Returns
/// the tag as the client sent it (without `W/`), for the 304.
fn matching_tag(headers: &HeaderMap, etag: &HeaderValue) -> Option<String> {
    let ours = opaque(etag.to_str().ok()?)?;
    for value in headers.get_all(header::IF_NONE_MATCH) {
        let Ok(value) = value.to_str() else { continue };
        for tag in value.split(',') {
            if tag.trim() == "*" {
                return Some(format!("\"{ours}\""));
            }
            let Some(theirs) = opaque(tag) else { continue };
            let same = theirs == ours
                || theirs.strip_prefix(ours).is_some_and(|rest| {
                    rest.strip_prefix('-')
                        .is_some_and(|coding| CODINGS.contains(&coding))
                });
            if same {
                return Some(format!("\"{theirs}\""));
            }
        }
    }
    None
}

/// Whether the request's `If-None-Match` matches `etag`.
pub fn not_modified(headers: &HeaderMap, etag: &HeaderValue) -> bool {
    matching_tag(headers, etag).is_some()
}

/// Adds `Cache-Control` (and the `ETag` when given) and `Vary` to a response.
pub fn set_headers(headers: &mut HeaderMap, etag: Option<&HeaderValue>, vary: &'static str) {
    match etag {
        Some(etag) => {
            headers.insert(header::ETAG, etag.clone());
            headers.insert(header::CACHE_CONTROL, HeaderValue::from_static(IMMUTABLE));
        }
        None => {
            headers.insert(header::CACHE_CONTROL, HeaderValue::from_static(NO_CACHE));
        }
    }
    headers.insert(header::VARY, HeaderValue::from_static(vary));
}

/// `304 Not Modified` with the validator and caching headers, no body.
pub fn not_modified_response(etag: &HeaderValue, vary: &'static str) -> Response {
    let mut response = (StatusCode::NOT_MODIFIED, Body::empty()).into_response();
    set_headers(response.headers_mut(), Some(etag), vary);
    response
}

/// A cached body as a full answer: 304 when `If-None-Match` matches, else
/// 200 with `content_type`.
pub fn respond(
    hit: Cached,
    request: &HeaderMap,
    content_type: &'static str,
    vary: &'static str,
) -> Response {
    if not_modified(request, &hit.etag) {
        return not_modified_response(&hit.etag, vary);
    }
    let mut response = Body::from(hit.body).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    set_headers(headers, Some(&hit.etag), vary);
    response
}

/// Middleware outside the compression layer: a compressed 200 gets the
/// coding appended to its ETag (`"<hash>"` → `"<hash>-gzip"`), and a 304
/// repeats the tag of `If-None-Match` that matched, so each content coding
/// has its own strong validator.
pub async fn etags_per_encoding(request: Request, next: Next) -> Response {
    let if_none_match = request
        .headers()
        .contains_key(header::IF_NONE_MATCH)
        .then(|| request.headers().clone());
    let mut response = next.run(request).await;
    let Some(etag) = response.headers().get(header::ETAG).cloned() else {
        return response;
    };
    if response.status() == StatusCode::NOT_MODIFIED {
        if let Some(sent) = if_none_match
            .as_ref()
            .and_then(|h| matching_tag(h, &etag))
            .and_then(|t| HeaderValue::from_str(&t).ok())
        {
            response.headers_mut().insert(header::ETAG, sent);
        }
        return response;
    }
    let coding = response
        .headers()
        .get(header::CONTENT_ENCODING)
        .and_then(|v| v.to_str().ok())
        .filter(|c| CODINGS.contains(c));
    if let (Some(coding), Some(ours)) = (coding, etag.to_str().ok().and_then(opaque))
        && let Ok(coded) = HeaderValue::from_str(&format!("\"{ours}-{coding}\""))
    {
        response.headers_mut().insert(header::ETAG, coded);
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cached(body: &str) -> Cached {
        Cached {
            body: Bytes::from(body.to_owned()),
            etag: strong_etag(&[body.as_bytes()]),
            completion: Arc::from("t#1"),
            owner: Owner::default(),
        }
    }

    #[test]
    fn the_cache_stays_within_its_budget_and_evicts_the_least_recently_used() {
        let entry = 1000 + ENTRY_OVERHEAD + 34 + 3 + 2;
        let cache = ReadCache::new(3 * entry, 2000);
        let body = "x".repeat(1000);
        for id in ["a", "b", "c"] {
            cache.insert(Kind::Episode, id, cached(&body));
        }
        assert_eq!(cache.usage(), (3, 3 * entry));
        assert!(cache.get(Kind::Episode, "a").is_some()); // b is now the oldest
        cache.insert(Kind::Episode, "d", cached(&body));
        assert!(cache.get(Kind::Episode, "b").is_none());
        assert!(cache.get(Kind::Episode, "a").is_some());
        assert!(cache.get(Kind::Episode, "c").is_some());
        assert!(cache.get(Kind::Plot, "a").is_none(), "kinds are separate");
        let (n, bytes) = cache.usage();
        assert!(n == 3 && bytes <= 3 * entry);
        cache.insert(Kind::Episode, "e", cached(&"y".repeat(2001)));
        assert!(cache.get(Kind::Episode, "e").is_none(), "too large to keep");
    }

    #[test]
    fn an_evicted_episode_is_gone_and_cannot_be_put_back() {
        let cache = ReadCache::new(1 << 20, 1 << 16);
        cache.insert(Kind::Episode, "a", cached("body of a"));
        cache.insert(Kind::Plot, "a", cached("<svg/>"));
        cache.insert(Kind::Episode, "b", cached("body of b"));
        cache.evict("a");
        assert!(cache.get(Kind::Episode, "a").is_none());
        assert!(cache.get(Kind::Plot, "a").is_none());
        assert!(cache.get(Kind::Episode, "b").is_some());
        let (n, bytes) = cache.usage();
        assert_eq!(n, 1);
        let b = 9 + 34 + 3 + 2 + ENTRY_OVERHEAD;
        assert_eq!(bytes, b, "the evicted entries' bytes are released");
        // A read that loaded "a" before it was deleted cannot re-insert it.
        cache.insert(Kind::Episode, "a", cached("body of a"));
        assert!(cache.get(Kind::Episode, "a").is_none());
        // Tombstones are bounded: the oldest are forgotten.
        for i in 0..TOMBSTONES {
            cache.evict(&format!("x{i}"));
        }
        cache.insert(Kind::Episode, "a", cached("body of a"));
        assert!(cache.get(Kind::Episode, "a").is_some());
        assert_eq!(cache.lock().gone.len(), TOMBSTONES);
    }

    #[test]
    fn etags_are_stable_strong_and_match_in_any_coding() {
        let etag = strong_etag(&[b"episode", b"id"]);
        assert_eq!(etag, strong_etag(&[b"episode", b"id"]));
        assert_ne!(etag, strong_etag(&[b"episodei", b"d"]));
        let s = etag.to_str().unwrap();
        assert!(s.starts_with('"') && s.ends_with('"') && s.len() == 34);
        let ours = &s[1..33];
        let inm = |v: &str| {
            let mut h = HeaderMap::new();
            h.insert(header::IF_NONE_MATCH, HeaderValue::from_str(v).unwrap());
            matching_tag(&h, &etag)
        };
        assert_eq!(inm(s).as_deref(), Some(s));
        assert_eq!(inm(&format!("W/{s}")).as_deref(), Some(s));
        assert_eq!(
            inm(&format!("\"other\", \"{ours}-gzip\"")),
            Some(format!("\"{ours}-gzip\""))
        );
        assert_eq!(inm("*").as_deref(), Some(s));
        assert_eq!(inm(&format!("\"{ours}-rot13\"")), None);
        assert_eq!(inm("\"other\""), None);
    }
}
