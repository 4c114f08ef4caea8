//! Checking many problems on one map without rebuilding the map for each.

use super::Problem;
use crate::geometry::Point;
use crate::robot::Robot;
use crate::validation::{ValidationErrors, Validator};
use crate::world::{World, WorldSpec};

/// A built map against which problems are checked as [`ScenarioSpec::build`]
/// would check them with the default robot — but building the world once,
/// not once per problem (a 512×512 maze takes about 0.1 s to build).
///
/// [`ScenarioSpec::build`]: crate::scenario::ScenarioSpec::build
#[derive(Debug)]
pub struct ProblemChecker {
    world: World,
    body_radius: f64,
}

impl ProblemChecker {
    /// Validates and builds `world` (pointers under `/world`).
    pub fn new(world: &WorldSpec) -> Result<Self, ValidationErrors> {
        Ok(ProblemChecker {
            world: world.build().map_err(|e| e.under("/world"))?,
            body_radius: Robot::default().body_radius,
        })
    }

    /// Whether `problem` makes a scenario that builds; the reasons if not
    /// (pointers relative to the scenario, as [`ScenarioSpec::build`] gives them).
    ///
    /// [`ScenarioSpec::build`]: crate::scenario::ScenarioSpec::build
    pub fn check(&self, problem: &Problem) -> Result<(), ValidationErrors> {
        // Every rule that does not involve obstacles: the scenario builder's
        // own, on an empty world.
        let empty = WorldSpec {
            obstacles: Vec::new(),
            grid: None,
        };
        problem.scenario(&empty).build()?;
        // The rules that do: the builder's own, on the world built once.
        let mut v = Validator::new();
        let start = Point::new(problem.start.x, problem.start.y);
        let goal = Point::new(problem.goal.x, problem.goal.y);
        crate::scenario::check_placement(&self.world, self.body_radius, start, goal, &mut v);
        v.finish()
    }
}
