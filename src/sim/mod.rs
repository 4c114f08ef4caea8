//! The simulator: one episode of one controller in one scenario, step by
//! step, ending in an [`Outcome`].
//!
//! Pure and synchronous: no clock, no I/O, no global randomness. The only
//! randomness is range noise, drawn from a `ChaCha8Rng` seeded with the
//! episode's seed, so the same (scenario, controller, seed) gives the same
//! trajectory bit for bit, on any thread.
//!
//! Each cycle (period `dt`, 0.1 s by default):
//! 1. the sonars fire (all at once, or round robin) at the current pose;
//! 2. the controller decides `(v, ω)` from the ranges, the pose and the goal;
//! 3. termination is checked on the current state — goal reached, a
//!    collision detected by the last move, stall, limit cycle, step limit;
//!    the final sample then records the robot stopped (`v = ω = 0`);
//! 4. the commands pass the robot's limits (speed, turn rate, acceleration)
//!    and a sample is handed to the observer, which may stop the run;
//! 5. the unicycle moves (midpoint heading). If the body would overlap an
//!    obstacle the move is refused and the episode ends in `collision`.

mod detect;
mod record;
mod sensing;

pub use detect::{CycleDetector, StallDetector};
pub(crate) use record::round6;
pub use record::{Metrics, Outcome, Sample};
pub use sensing::{Senses, standard_normal};

use crate::geometry::{Pose, sin_cos, wrap_angle};
use crate::nav::{Controller, Mode, Observation};
use crate::plan::{Planner, PlannerSpec};
use crate::scenario::Scenario;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use std::ops::ControlFlow;

/// Default step limit (3000 s of simulated time at the default 0.1 s period).
pub const DEFAULT_MAX_STEPS: u64 = 30_000;
/// Largest step limit a user may ask for.
pub const MAX_STEPS: u64 = 1_000_000;

/// Receives samples as they are made; `Break` stops the run early (a client
/// that hung up, a cancelled job).
pub trait Observer {
    /// Called once per control cycle, and once for the final state.
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()>;
}

/// Observes nothing (the GA's fitness runs).
impl Observer for () {
    #[inline]
    fn on_sample(&mut self, _: &Sample) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Keeps every sample.
impl Observer for Vec<Sample> {
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()> {
        self.push(sample.clone());
        ControlFlow::Continue(())
    }
}

/// Adapts a closure into an [`Observer`].
pub struct ObserveFn<F>(pub F);

impl<F: FnMut(&Sample) -> ControlFlow<()>> Observer for ObserveFn<F> {
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()> {
        (self.0)(sample)
    }
}

/// What a run returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeReport {
    /// How it ended; `None` when the observer stopped it.
    pub outcome: Option<Outcome>,
    /// Summary numbers (of the part that ran).
    pub metrics: Metrics,
}

/// A planner's in-place turn toward its path commands the angle off over this, seconds.
const ALIGN_TIME: f64 = 0.5;

/// Speeds below this count toward `stall_time_s`, m/s.
const SLOW: f64 = 0.005;

#[inline]
fn approach(current: f64, target: f64, max_change: f64) -> f64 {
    current + (target - current).clamp(-max_change, max_change)
}

/// Runs one episode. `max_steps` must be at most [`MAX_STEPS`] (validated by callers).
pub fn run_episode<O: Observer + ?Sized>(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    seed: u64,
    max_steps: u64,
    observer: &mut O,
) -> EpisodeReport {
    run_planned_episode(
        scenario,
        controller,
        &PlannerSpec::None,
        seed,
        max_steps,
        observer,
    )
}

/// [`run_episode`] with a planner. With [`PlannerSpec::None`] it is exactly
/// `run_episode`; with a global planner, each cycle the planner sees the
/// ranges and the pose first (marking echoes, replanning) and the
/// controller's real target is its carrot, while the goal test stays on the
/// true goal (`crate::plan`).
pub fn run_planned_episode<O: Observer + ?Sized>(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    planner: &PlannerSpec,
    seed: u64,
    max_steps: u64,
    observer: &mut O,
) -> EpisodeReport {
    let mut planner = planner.global().map(|p| Planner::new(scenario, p));
    let robot = &scenario.robot;
    let world = &scenario.world;
    let dt = robot.control_period;
    let goal = scenario.goal;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut senses = Senses::new(robot, controller.sensing_range());
    let mut pose = scenario.start;
    let (mut v, mut omega) = (0.0_f64, 0.0_f64);
    let mut m = Metrics {
        min_clearance_m: f64::INFINITY,
        ..Metrics::default()
    };
    let mut clearance_sum = 0.0;
    let mut clearance = senses.clearance(world, pose.position());
    let mut stall = StallDetector::new(pose.position(), 0.0);
    // Distance to the goal from the current pose (updated after each move).
    let mut goal_distance = (goal - pose.position()).norm();
    let mut cycle = CycleDetector::new(goal_distance);
    let mut last_mode = Mode::Real;
    let mut collided = false;
    let mut cycled = false;
    let mut stalled = false;

    let outcome = loop {
        let t = m.steps as f64 * dt;
        let ranges = if m.steps == 0 {
            *senses.sense_all(world, pose, &mut rng)
        } else {
            *senses.sense(world, pose, &mut rng)
        };
        let planned = planner.as_mut().map(|p| p.step(t, pose, &ranges));
        let decision = controller.decide(&Observation {
            t,
            dt,
            pose,
            goal: planned.as_ref().map_or(goal, |p| p.carrot),
            ranges: &ranges,
            sonars: &robot.sonars,
        });
        let tel = decision.telemetry;
        if tel.mode == Mode::Virtual && last_mode == Mode::Real {
            m.virtual_episodes += 1;
        }
        last_mode = tel.mode;
        m.max_abs_delta_rad = m.max_abs_delta_rad.max(tel.delta.abs());

        let ended = if goal_distance <= scenario.goal_tolerance {
            Some(Outcome::ReachedGoal)
        } else if collided {
            Some(Outcome::Collision)
        } else if stalled {
            Some(Outcome::Stall)
        } else if cycled {
            Some(Outcome::LimitCycle)
        } else if m.steps >= max_steps {
            Some(Outcome::Timeout)
        } else {
            None
        };
        if ended.is_none() {
            // A planner aligning the robot with a new path turns it in place.
            let (v_want, w_want) = match planned.as_ref().and_then(|p| p.turn) {
                Some(off) => (0.0, off / ALIGN_TIME),
                None => (decision.v, decision.omega),
            };
            let v_cmd = v_want.clamp(-robot.max_speed, robot.max_speed);
            let w_cmd = w_want.clamp(-robot.max_turn_rate, robot.max_turn_rate);
            let limit = if v_cmd.abs() > v.abs() {
                robot.max_acceleration
            } else {
                robot.max_deceleration
            };
            v = approach(v, v_cmd, limit * dt);
            omega = approach(omega, w_cmd, robot.max_angular_acceleration * dt);
        } else {
            v = 0.0;
            omega = 0.0;
        }
        let sample = Sample {
            t,
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            v,
            omega,
            ranges: ranges.map(|r| r.is_finite().then_some(r)),
            grades: tel.grades,
            mode: tel.mode,
            sense: tel.sense,
            delta: tel.delta,
            turn_sum: tel.turn_sum,
            target_angle: tel.target_angle,
            steer: tel.steer,
            clearance,
            waypoint: planned.as_ref().map(|p| [p.carrot.x, p.carrot.y]),
            planner: planned.as_ref().map(|p| p.state),
            plan: planned.and_then(|p| p.event),
        };
        let flow = observer.on_sample(&sample);
        if let Some(outcome) = ended {
            m.final_goal_distance_m = goal_distance;
            break Some(outcome);
        }
        if flow.is_break() {
            m.final_goal_distance_m = goal_distance;
            break None;
        }

        // Move.
        let (sin, cos) = sin_cos(pose.theta + 0.5 * omega * dt);
        let next = Pose {
            x: pose.x + v * dt * cos,
            y: pose.y + v * dt * sin,
            theta: wrap_angle(pose.theta + omega * dt),
        };
        let next_clearance = senses.clearance(world, next.position());
        if next_clearance < 0.0 {
            // The move is refused: the robot spends the cycle against the
            // obstacle, and the next iteration ends the episode.
            m.steps += 1;
            collided = true;
            continue;
        }
        let moved = (next.position() - pose.position()).norm();
        m.steps += 1;
        m.path_length_m += moved;
        m.total_turn_rad += wrap_angle(next.theta - pose.theta).abs();
        m.effort_m += (v.abs() + 0.5 * robot.wheel_track * omega.abs()) * dt;
        if v.abs() < SLOW {
            m.stall_time_s += dt;
        }
        pose = next;
        clearance = next_clearance;
        m.min_clearance_m = m.min_clearance_m.min(clearance);
        clearance_sum += clearance;
        let t_next = m.steps as f64 * dt;
        goal_distance = (goal - pose.position()).norm();
        stalled = stall.update(pose.position(), t_next);
        cycled = cycle.update(pose.position(), pose.theta, goal_distance, moved);
    };
    m.time_s = m.steps as f64 * dt;
    if m.steps > 0 {
        m.mean_clearance_m = clearance_sum / m.steps as f64;
    } else {
        m.min_clearance_m = clearance;
        m.mean_clearance_m = clearance;
    }
    if let Some(p) = &planner {
        m.replans = Some(p.replans());
    }
    EpisodeReport {
        outcome,
        metrics: m,
    }
}

impl EpisodeReport {
    /// Fills `metrics.path_efficiency` when the goal was reached: the
    /// shortest collision-free path for the body on the true world over the
    /// distance driven (at most 1). One A* on the truth; the episode job and
    /// `culdesac run` call it for planned episodes (comparisons have their
    /// own per-scenario efficiency column).
    pub fn with_path_efficiency(mut self, scenario: &Scenario) -> EpisodeReport {
        if self.outcome == Some(Outcome::ReachedGoal) && self.metrics.path_length_m > 0.0 {
            self.metrics.path_efficiency = crate::shortest::shortest_path_length(scenario)
                .map(|l| (l / self.metrics.path_length_m).min(1.0));
        }
        self
    }
}

#[cfg(test)]
mod golden;
