//! The shortest collision-free path for the robot's body, for path
//! efficiency (`shortest / actual`).
//!
//! A* on a grid of cells (5 cm, coarser for huge worlds so the grid stays
//! under [`MAX_CELLS`] cells) over the bounding box of the world, the start
//! and the goal plus a 1 m margin. A cell is free when its centre is at
//! least the body radius from every obstacle and not inside a solid — the
//! obstacles are inflated by the body. Moves go to the 8 neighbours; the
//! goal region is the disc of `goal_tolerance`, as for the robot. The grid
//! path is then shortened by line-of-sight smoothing, so the length is within
//! a few centimetres of the true shortest path (never below it, up to the
//! grid's resolution).

use crate::astar::{GridFrame, search};
use crate::geometry::Point;
use crate::scenario::Scenario;

/// Most grid cells the search may use.
pub const MAX_CELLS: usize = 4_000_000;
/// The finest cell, metres.
pub const FINEST_CELL: f64 = 0.05;

fn clear(scenario: &Scenario, p: Point) -> bool {
    let r = scenario.robot.body_radius;
    !scenario.world.is_inside_solid(p) && scenario.world.distance_within(p, r + 1e-9) >= r
}

/// The length of the shortest collision-free path from the start to within
/// `goal_tolerance` of the goal, metres; `None` when the goal is unreachable.
pub fn shortest_path_length(scenario: &Scenario) -> Option<f64> {
    let path = shortest_path(scenario)?;
    Some(path.windows(2).map(|w| (w[1] - w[0]).norm()).sum())
}

/// The shortest path as waypoints (start first, last within the goal tolerance).
pub fn shortest_path(scenario: &Scenario) -> Option<Vec<Point>> {
    let start = scenario.start.position();
    let goal = scenario.goal;
    let grid = GridFrame::around(
        scenario.world.bounds(),
        start,
        goal,
        1.0 + scenario.robot.body_radius,
        FINEST_CELL,
        MAX_CELLS,
    );
    let s = grid.index_of(start)?;
    let mut free: Vec<bool> = (0..grid.len())
        .map(|i| clear(scenario, grid.centre(i)))
        .collect();
    free[s] = true; // the validated start is clear even if its cell centre is not
    let tolerance = scenario.goal_tolerance;
    let here = |i: usize| if i == s { start } else { grid.centre(i) };
    let cells = search(
        &grid,
        s,
        |i| free[i].then_some(1.0),
        |i| ((grid.centre(i) - goal).norm() - tolerance).max(0.0),
        |i| (here(i) - goal).norm() <= tolerance,
    )?;
    let mut points: Vec<Point> = cells.iter().map(|&i| here(i)).collect();
    points = smooth(scenario, &points, grid.cell);
    Some(points)
}

/// Whether the straight segment `a → b` keeps the body clear (sampled at half a cell).
fn visible(scenario: &Scenario, a: Point, b: Point, cell: f64) -> bool {
    let n = ((b - a).norm() / (0.5 * cell)).ceil().max(1.0) as usize;
    (1..n).all(|k| clear(scenario, a + (b - a) * (k as f64 / n as f64)))
}

fn smooth(scenario: &Scenario, points: &[Point], cell: f64) -> Vec<Point> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut out = vec![points[0]];
    let mut i = 0;
    while i + 1 < points.len() {
        let mut j = points.len() - 1;
        while j > i + 1 && !visible(scenario, points[i], points[j], cell) {
            j -= 1;
        }
        out.push(points[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_the_open_the_shortest_path_is_the_straight_line_less_the_tolerance() {
        let s = crate::builtin::builtin("open").unwrap().build().unwrap();
        let l = shortest_path_length(&s).unwrap();
        assert!((l - (5.0 - s.goal_tolerance)).abs() < 0.06, "{l}");
    }

    #[test]
    fn a_u_trap_makes_the_shortest_path_go_around_it() {
        let s = crate::builtin::builtin("u").unwrap().build().unwrap();
        let l = shortest_path_length(&s).unwrap();
        // Around a 2 m wide U: at least the detour past a side wall.
        assert!(l > 5.3 && l < 7.5, "{l}");
    }

    #[test]
    fn a_goal_sealed_in_a_box_is_unreachable() {
        let spec: crate::scenario::ScenarioSpec = serde_json::from_str(
            r#"{"world":{"obstacles":[{"type":"polygon","points":[[2,2],[4,2],[4,4],[2,4]]}]},
                "start":{"x":0,"y":0,"theta":0},"goal":{"x":3,"y":3}}"#,
        )
        .unwrap();
        // The goal is inside the polygon, which validation rejects; use segments instead.
        assert!(spec.build().is_err());
        let spec: crate::scenario::ScenarioSpec = serde_json::from_str(
            r#"{"world":{"obstacles":[
                {"type":"segment","from":[1,1],"to":[5,1]},{"type":"segment","from":[5,1],"to":[5,5]},
                {"type":"segment","from":[5,5],"to":[1,5]},{"type":"segment","from":[1,5],"to":[1,1]}]},
                "start":{"x":0,"y":0,"theta":0},"goal":{"x":3,"y":3}}"#,
        )
        .unwrap();
        assert_eq!(shortest_path_length(&spec.build().unwrap()), None);
    }
}
