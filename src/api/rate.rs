//! Request-rate limits: one token bucket per key and per client address.
//!
//! A bucket holds up to `burst` requests and refills at `per_second`; a
//! request takes one token or is answered 429 with `Retry-After` (when the
//! next token arrives) and the IETF `RateLimit` / `RateLimit-Policy` fields.
//! Buckets live in memory, per process: a limit is per server, not per
//! cluster. The map is bounded: past [`MAX_BUCKETS`] entries, buckets that
//! have refilled completely (indistinguishable from new ones) are dropped.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

/// Buckets kept before full ones are swept.
pub const MAX_BUCKETS: usize = 100_000;

#[derive(Clone, Copy, Debug)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// The buckets of one kind of limit (per key, or per address).
#[derive(Debug)]
pub struct Buckets {
    per_second: f64,
    burst: f64,
    map: Mutex<HashMap<String, Bucket>>,
}

/// A request over the limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refusal {
    /// Seconds until the next token (at least 1).
    pub retry_after_s: u64,
}

impl Buckets {
    /// Buckets refilling at `per_second`, holding `burst` (at least 1).
    pub fn new(per_second: f64, burst: u32) -> Self {
        Buckets {
            per_second,
            burst: f64::from(burst.max(1)),
            map: Mutex::new(HashMap::new()),
        }
    }

    /// The policy, as a `RateLimit-Policy` item: `q` requests per `w` seconds.
    pub fn policy(&self, name: &str) -> String {
        format!(
            "\"{name}\";q={};w={}",
            self.burst as u64,
            (self.burst / self.per_second).ceil().max(1.0) as u64
        )
    }

    /// Takes a token from `who`'s bucket at `now`.
    pub fn take(&self, who: &str, now: Instant) -> Result<(), Refusal> {
        let mut map = self.map.lock().unwrap_or_else(|e| e.into_inner());
        if map.len() >= MAX_BUCKETS && !map.contains_key(who) {
            let (rate, burst) = (self.per_second, self.burst);
            map.retain(|_, b| refill(*b, now, rate, burst) < burst);
        }
        let bucket = map.entry(who.to_owned()).or_insert(Bucket {
            tokens: self.burst,
            at: now,
        });
        let tokens = refill(*bucket, now, self.per_second, self.burst);
        if tokens >= 1.0 {
            *bucket = Bucket {
                tokens: tokens - 1.0,
                at: now,
            };
            Ok(())
        } else {
            *bucket = Bucket { tokens, at: now };
            let wait = (1.0 - tokens) / self.per_second;
            Err(Refusal {
                retry_after_s: wait.ceil().max(1.0) as u64,
            })
        }
    }
}

fn refill(bucket: Bucket, now: Instant, per_second: f64, burst: f64) -> f64 {
    let elapsed = now.saturating_duration_since(bucket.at).as_secs_f64();
    (bucket.tokens + elapsed * per_second).min(burst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_bucket_gives_its_burst_then_refills_at_its_rate() {
        let buckets = Buckets::new(2.0, 3);
        let t0 = Instant::now();
        for _ in 0..3 {
            assert_eq!(buckets.take("a", t0), Ok(()));
        }
        assert_eq!(buckets.take("a", t0), Err(Refusal { retry_after_s: 1 }));
        // Another client has its own bucket.
        assert_eq!(buckets.take("b", t0), Ok(()));
        // Half a second at 2/s is one token.
        let t1 = t0 + Duration::from_millis(500);
        assert_eq!(buckets.take("a", t1), Ok(()));
        assert!(buckets.take("a", t1).is_err());
        assert_eq!(buckets.policy("key"), "\"key\";q=3;w=2");
    }

    #[test]
    fn a_slow_rate_says_how_long_to_wait() {
        let buckets = Buckets::new(0.1, 1);
        let t0 = Instant::now();
        assert!(buckets.take("a", t0).is_ok());
        assert_eq!(buckets.take("a", t0), Err(Refusal { retry_after_s: 10 }));
    }
}
