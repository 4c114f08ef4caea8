//! Plane geometry shared by the core: the math types, angle wrapping, and the
//! three primitive queries (ray–segment, ray–circle, point–segment) that the
//! simulator's hot loop calls millions of times a second.
//!
//! Conventions, once for the whole crate (REP-103): metres, seconds, radians,
//! x forward / y left in the robot frame, counter-clockwise positive. The
//! trigonometry goes through [`libm`] so a trajectory is the same bit for bit
//! on every platform, not just on every thread count.
//!
//! The helpers here are on the simulator's per-step path, so they avoid
//! needless work while giving exactly libm's bits: [`sin_cos`] shares one
//! argument reduction between sine and cosine (`libm::sincos`, which runs the
//! same kernels as `libm::sin` and `libm::cos`), and [`floor_to_i64`] floors
//! with an integer conversion instead of a software `floor` call (floor is
//! exact, so any correct implementation gives the same result).

pub use parry2d_f64::na;

/// A point in the world frame, metres.
pub type Point = na::Point2<f64>;
/// A vector in the world frame, metres.
pub type Vector = na::Vector2<f64>;

/// π, re-exported so the core reads like the paper.
pub const PI: f64 = std::f64::consts::PI;
/// 2π.
pub const TAU: f64 = std::f64::consts::TAU;

/// Degrees to radians (for readable constants).
#[inline]
pub const fn deg(d: f64) -> f64 {
    d * (PI / 180.0)
}

/// Radians to degrees (for messages and pictures).
#[inline]
pub fn to_deg(r: f64) -> f64 {
    r * (180.0 / PI)
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let w = a - TAU * floor((a + PI) / TAU);
    // `w` is in [−π, π); move the lower end to the upper one.
    if w <= -PI { w + TAU } else { w }
}

/// `(sin a, cos a)` through libm, for platform-independent results: bit for
/// bit `(libm::sin(a), libm::cos(a))`, with one argument reduction.
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    libm::sincos(a)
}

/// `floor(x)`, exactly (the same value and sign as `libm::floor`, for every
/// input), without a library call.
#[inline]
pub fn floor(x: f64) -> f64 {
    // 2^52: from there on every f64 is an integer; ±∞ and NaN pass through too.
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x;
    }
    let t = x as i64 as f64; // truncation, exact below 2^52
    let f = if t > x { t - 1.0 } else { t };
    f.copysign(x) // floor(−0.0) = −0.0; elsewhere the sign already agrees
}

/// `floor(x) as i64` (saturating, NaN → 0, like the `as` cast), without a
/// library call.
#[inline]
pub fn floor_to_i64(x: f64) -> i64 {
    let t = x as i64; // truncation toward zero, saturating
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `atan2(y, x)` through libm.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// A robot pose: position and heading (radians, CCW from +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians; kept wrapped to (−π, π].
    pub theta: f64,
}

impl Pose {
    /// The position part.
    #[inline]
    pub fn position(&self) -> Point {
        Point::new(self.x, self.y)
    }
}

/// Distance along a ray `origin + t·dir` (with `|dir| = 1`) to segment `ab`,
/// if the ray hits it at `0 ≤ t ≤ max_t`.
#[inline]
pub fn ray_segment(origin: Point, dir: Vector, a: Point, b: Point, max_t: f64) -> Option<f64> {
    let e = b - a;
    let den = dir.x * e.y - dir.y * e.x;
    if den.abs() < 1e-12 {
        return None; // parallel: a grazing ray does not echo
    }
    let w = a - origin;
    let t = (w.x * e.y - w.y * e.x) / den;
    let s = (w.x * dir.y - w.y * dir.x) / den;
    if (0.0..=max_t).contains(&t) && (0.0..=1.0).contains(&s) {
        Some(t)
    } else {
        None
    }
}

/// Distance along a ray (unit `dir`) to the circle `(c, r)`, if it hits from
/// outside at `0 ≤ t ≤ max_t`. A ray starting inside sees the far wall.
#[inline]
pub fn ray_circle(origin: Point, dir: Vector, c: Point, r: f64, max_t: f64) -> Option<f64> {
    let m = origin - c;
    let b = m.dot(&dir);
    let cc = m.norm_squared() - r * r;
    if cc > 0.0 && b > 0.0 {
        return None; // outside and pointing away
    }
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t = if cc > 0.0 { -b - sq } else { -b + sq };
    (t >= 0.0 && t <= max_t).then_some(t)
}

/// [`ray_segment`] in the simulator's form: the segment given as `a` and its
/// edge `e = b − a` (computed once per gather), and a miss returned as `+∞`,
/// so the caller takes a minimum without branching. A hit gives bit for bit
/// the `t` of [`ray_segment`]: the same quotients and the same tests, only
/// both quotients are always computed (one paired division, no branch).
#[inline]
pub fn ray_edge_t(origin: Point, dir: Vector, a: Point, e: Vector, max_t: f64) -> f64 {
    let den = dir.x * e.y - dir.y * e.x;
    let w = a - origin;
    let t = (w.x * e.y - w.y * e.x) / den;
    let s = (w.x * dir.y - w.y * dir.x) / den;
    // `!(den.abs() < 1e-12)`, not `>=`: a NaN `den` falls through to the
    // range tests in `ray_segment` too (and fails them).
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    let hit = !(den.abs() < 1e-12) & (0.0..=max_t).contains(&t) & (0.0..=1.0).contains(&s);
    if hit { t } else { f64::INFINITY }
}

/// [`ray_circle`] with the squared radius precomputed and a miss as `+∞`;
/// a hit gives bit for bit the `t` of [`ray_circle`].
#[inline]
pub fn ray_circle_t(origin: Point, dir: Vector, c: Point, r2: f64, max_t: f64) -> f64 {
    let m = origin - c;
    let b = m.dot(&dir);
    let cc = m.norm_squared() - r2;
    if cc > 0.0 && b > 0.0 {
        return f64::INFINITY; // outside and pointing away
    }
    let disc = b * b - cc;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let sq = disc.sqrt();
    let t = if cc > 0.0 { -b - sq } else { -b + sq };
    if t >= 0.0 && t <= max_t {
        t
    } else {
        f64::INFINITY
    }
}

/// The square of [`point_segment_distance`] (whose value is exactly its
/// square root), with the edge `e = b − a` and `l2 = |e|²` precomputed.
#[inline]
pub fn point_edge_distance_squared(p: Point, a: Point, e: Vector, l2: f64) -> f64 {
    let t = if l2 == 0.0 {
        0.0
    } else {
        ((p - a).dot(&e) / l2).clamp(0.0, 1.0)
    };
    (p - (a + e * t)).norm_squared()
}

/// Distance from point `p` to segment `ab`.
#[inline]
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let e = b - a;
    let l2 = e.norm_squared();
    let t = if l2 == 0.0 {
        0.0
    } else {
        ((p - a).dot(&e) / l2).clamp(0.0, 1.0)
    };
    (p - (a + e * t)).norm()
}

/// Whether the closed segments `ab` and `cd` intersect (touching counts).
pub fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    fn orient(p: Point, q: Point, r: Point) -> f64 {
        (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x)
    }
    fn on_segment(p: Point, q: Point, r: Point) -> bool {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    }
    let d1 = orient(c, d, a);
    let d2 = orient(c, d, b);
    let d3 = orient(a, b, c);
    let d4 = orient(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_lands_in_the_half_open_interval() {
        for k in -5..=5 {
            for a in [-PI, -3.0, -0.5, 0.0, 0.5, 3.0, PI] {
                let w = wrap_angle(a + TAU * k as f64);
                assert!(w > -PI && w <= PI, "{a} + 2π·{k} wrapped to {w}");
                assert!((libm::sin(w) - libm::sin(a)).abs() < 1e-9);
            }
        }
        assert_eq!(wrap_angle(-PI), PI);
    }

    /// A deterministic spread of awkward and ordinary doubles.
    fn test_values() -> Vec<f64> {
        let mut v = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.5,
            -1.5,
            PI,
            -PI,
            TAU,
            -TAU,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            f64::EPSILON,
            -f64::EPSILON,
            1e-9,
            2e-8,
            7.450580596923828e-9,
            1.0536712127723509e-8,
            1.4901161193847656e-8,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_4 * (1.0 + f64::EPSILON),
            2.356194490192345,
            1e6,
            -1e6,
            1e15,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_495.5,
            9.223372036854775e18,
            9.3e18,
            -9.223372036854775e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        // sincos and sin part ways below 2^-26 (sin returns x, sincos k_sin(x)).
        for k in 0..2000 {
            let a = 1.0e-8 + k as f64 * 2.5e-12;
            v.extend([a, -a]);
        }
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for k in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let unit = (x >> 11) as f64 / (1u64 << 53) as f64;
            let scale = [1e-9, 1e-3, 1.0, 4.0, 40.0, 1e4, 1e9][k % 7];
            v.push((unit - 0.5) * 2.0 * scale);
            v.push(f64::from_bits(x)); // any bit pattern
        }
        v
    }

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    #[test]
    fn sin_cos_is_bit_for_bit_libm_sin_and_cos() {
        for a in test_values() {
            let (s, c) = sin_cos(a);
            assert!(
                same(s, libm::sin(a)) && same(c, libm::cos(a)),
                "sin_cos({a:e})"
            );
        }
    }

    #[test]
    fn floor_is_bit_for_bit_libm_floor() {
        for x in test_values() {
            assert!(same(floor(x), libm::floor(x)), "floor({x:e})");
            assert_eq!(
                floor_to_i64(x),
                libm::floor(x) as i64,
                "floor_to_i64({x:e})"
            );
        }
    }

    #[test]
    fn a_ray_hits_a_segment_in_front_and_misses_one_behind() {
        let o = Point::new(0.0, 0.0);
        let d = Vector::new(1.0, 0.0);
        let hit = ray_segment(o, d, Point::new(2.0, -1.0), Point::new(2.0, 1.0), 5.0);
        assert!((hit.unwrap() - 2.0).abs() < 1e-12);
        assert!(ray_segment(o, d, Point::new(-2.0, -1.0), Point::new(-2.0, 1.0), 5.0).is_none());
        assert!(ray_segment(o, d, Point::new(2.0, -1.0), Point::new(2.0, 1.0), 1.5).is_none());
    }

    #[test]
    fn a_ray_hits_a_circle_on_its_near_side() {
        let t = ray_circle(
            Point::new(0.0, 0.0),
            Vector::new(1.0, 0.0),
            Point::new(3.0, 0.0),
            1.0,
            10.0,
        );
        assert!((t.unwrap() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn crossing_segments_intersect_and_parallel_ones_do_not() {
        let p = Point::new;
        assert!(segments_intersect(
            p(0., 0.),
            p(1., 1.),
            p(0., 1.),
            p(1., 0.)
        ));
        assert!(!segments_intersect(
            p(0., 0.),
            p(1., 0.),
            p(0., 1.),
            p(1., 1.)
        ));
        assert!(segments_intersect(
            p(0., 0.),
            p(1., 0.),
            p(1., 0.),
            p(2., 5.)
        ));
    }
}
