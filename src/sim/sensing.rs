//! The sonar ring against the world, fast.
//!
//! One BVH query gathers the primitives within reach of the robot plus a
//! margin; that short list stays valid until the robot has moved more than
//! the margin, so most steps do no tree query at all. The eight beams (one
//! ray or a cone of rays each) are then tested against the short list, with
//! the ray fan rotated by one `sin_cos` of the heading instead of calling
//! trigonometry per ray. The body's clearance comes from the same list.

use crate::geometry::{Point, Pose, sin_cos};
use crate::robot::{Robot, SONAR_COUNT, SonarGeometry, rotate, to_world};
use crate::world::World;
use rand_chacha::ChaCha8Rng;
use rand_core::Rng;

/// How far the robot may drift from the gather centre before re-gathering, metres.
const GATHER_MARGIN: f64 = 0.25;

/// The robot's senses for one episode.
#[derive(Debug, Clone)]
pub struct Senses {
    geometry: SonarGeometry,
    cast_range: f64,
    min_range: f64,
    noise_sigma: f64,
    body_radius: f64,
    /// Distance from the centre within which everything relevant lies.
    horizon: f64,
    near: Vec<u32>,
    gathered_at: Option<Point>,
    round_robin: Option<RoundRobin>,
    ranges: [f64; SONAR_COUNT],
}

#[derive(Debug, Clone)]
struct RoundRobin {
    per_step: f64,
    credit: f64,
    next: usize,
}

impl Senses {
    /// Senses for `robot`, reading out to `sensing_range` (the controller's clip).
    pub fn new(robot: &Robot, sensing_range: f64) -> Self {
        let geometry = SonarGeometry::new(robot);
        let cast_range = sensing_range.min(robot.max_range);
        let horizon = (geometry.reach + cast_range).max(robot.body_radius);
        Senses {
            cast_range,
            min_range: robot.min_range,
            noise_sigma: robot.noise_sigma,
            body_radius: robot.body_radius,
            horizon,
            near: Vec::with_capacity(64),
            gathered_at: None,
            round_robin: robot.round_robin.then(|| RoundRobin {
                per_step: robot.control_period / robot.firing_interval,
                credit: 0.0,
                next: 0,
            }),
            ranges: [f64::INFINITY; SONAR_COUNT],
            geometry,
        }
    }

    /// The distance from the robot's centre within which clearance is exact;
    /// farther obstacles count as this far.
    pub fn horizon(&self) -> f64 {
        self.horizon
    }

    fn refresh_neighbourhood(&mut self, world: &World, p: Point) {
        let stale = match self.gathered_at {
            Some(c) => (p - c).norm_squared() > GATHER_MARGIN * GATHER_MARGIN,
            None => true,
        };
        if stale {
            world.gather(p, self.horizon + GATHER_MARGIN, &mut self.near);
            self.gathered_at = Some(p);
        }
    }

    /// Fires the sonars due this cycle and returns the current ranges
    /// (∞ = no echo within the cast range).
    pub fn sense(
        &mut self,
        world: &World,
        pose: Pose,
        rng: &mut ChaCha8Rng,
    ) -> &[f64; SONAR_COUNT] {
        let p = pose.position();
        self.refresh_neighbourhood(world, p);
        let (sin, cos) = sin_cos(pose.theta);
        let (first, count) = match &mut self.round_robin {
            None => (0, SONAR_COUNT),
            Some(rr) => {
                rr.credit += rr.per_step;
                let n = (rr.credit.floor() as usize).min(SONAR_COUNT);
                rr.credit -= n as f64;
                let first = rr.next;
                rr.next = (rr.next + n) % SONAR_COUNT;
                (first, n)
            }
        };
        for k in 0..count {
            let i = (first + k) % SONAR_COUNT;
            let reading = self.cast_sonar(world, i, p, sin, cos);
            self.ranges[i] = self.measure(reading, rng);
        }
        &self.ranges
    }

    /// Fires every sonar at once (used for the first cycle of an episode).
    pub fn sense_all(
        &mut self,
        world: &World,
        pose: Pose,
        rng: &mut ChaCha8Rng,
    ) -> &[f64; SONAR_COUNT] {
        let p = pose.position();
        self.refresh_neighbourhood(world, p);
        let (sin, cos) = sin_cos(pose.theta);
        for i in 0..SONAR_COUNT {
            let reading = self.cast_sonar(world, i, p, sin, cos);
            self.ranges[i] = self.measure(reading, rng);
        }
        &self.ranges
    }

    #[inline]
    fn cast_sonar(&self, world: &World, i: usize, p: Point, sin: f64, cos: f64) -> f64 {
        let origin = to_world(p, self.geometry.origins[i], sin, cos);
        let rays = self.geometry.rays;
        let mut best = f64::INFINITY;
        for d in &self.geometry.directions[i * rays..(i + 1) * rays] {
            let dir = rotate(*d, sin, cos);
            let limit = best.min(self.cast_range);
            for &j in &self.near {
                if let Some(t) = world.primitive(j).cast(origin, dir, limit) {
                    best = best.min(t);
                }
            }
        }
        best
    }

    /// Hardware effects: the minimum range, then Gaussian noise on echoes.
    #[inline]
    fn measure(&self, reading: f64, rng: &mut ChaCha8Rng) -> f64 {
        if !reading.is_finite() {
            return f64::INFINITY;
        }
        let mut d = reading.max(self.min_range);
        if self.noise_sigma > 0.0 {
            d = (d + self.noise_sigma * standard_normal(rng)).max(self.min_range);
        }
        if d >= self.cast_range {
            f64::INFINITY
        } else {
            d
        }
    }

    /// Distance from the body surface to the nearest obstacle, saturating at
    /// `horizon − body_radius`; negative means overlap.
    #[inline]
    pub fn clearance(&mut self, world: &World, p: Point) -> f64 {
        self.refresh_neighbourhood(world, p);
        let mut nearest = self.horizon;
        for &j in &self.near {
            nearest = nearest.min(world.primitive(j).distance(p));
        }
        nearest - self.body_radius
    }
}

/// A standard normal deviate by Box–Muller from one 64-bit draw pair
/// (libm trigonometry: the same numbers on every platform).
pub fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = ((rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64); // (0, 1]
    let u2 = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64); // [0, 1)
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
}
