//! The planner's grid: distances to the nearest known (or seen) obstacle,
//! A* over it, and line-of-sight smoothing (module docs of [`crate::plan`]).

use crate::astar::{GridFrame, search};
use crate::geometry::Point;
use crate::world::World;

/// Most cells of a planner grid; a finer `resolution` on a bigger map is
/// coarsened to stay under it.
pub const MAX_CELLS: usize = 4_000_000;
/// Cost factor of a step at the body radius (the most a free cell costs).
const SOFT_WEIGHT: f64 = 4.0;
/// Cost factor of a step through a lethal cell near the start (escaping).
const ESCAPE_COST: f64 = 10.0;

/// Distances from cell centres to the nearest obstacle, with the body and
/// clearance they are read against.
#[derive(Debug, Clone)]
pub struct Costmap {
    frame: GridFrame,
    dist: Vec<f64>,
    marked: Vec<bool>,
    body: f64,
    clearance: f64,
    cap: f64,
}

impl Costmap {
    /// The grid of `world` around it, `start` and `goal`, for a body of
    /// radius `body` keeping `clearance` where it can, at `resolution`
    /// (coarser if the area needs more than [`MAX_CELLS`] cells).
    pub fn new(
        world: &World,
        body: f64,
        clearance: f64,
        resolution: f64,
        start: Point,
        goal: Point,
    ) -> Costmap {
        let frame = GridFrame::around(
            world.bounds(),
            start,
            goal,
            1.0 + body + clearance,
            resolution,
            MAX_CELLS,
        );
        let cap = body + clearance + frame.cell;
        let mut map = Costmap {
            frame,
            dist: Vec::new(),
            marked: vec![false; frame.len()],
            body,
            clearance,
            cap,
        };
        map.dist = (0..frame.len())
            .map(|i| {
                let c = map.centre(i);
                if world.is_inside_solid(c) {
                    0.0
                } else {
                    world.distance_within(c, cap)
                }
            })
            .collect();
        map
    }

    /// Cell side, metres.
    pub fn cell(&self) -> f64 {
        self.frame.cell
    }

    /// Grid size in cells `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.frame.width, self.frame.height)
    }

    fn centre(&self, i: usize) -> Point {
        self.frame.centre(i)
    }

    fn index_of(&self, p: Point) -> Option<usize> {
        self.frame.index_of(p)
    }

    /// The distance to the nearest known or seen obstacle at `p`'s cell
    /// (0 outside the grid), capped at `body + clearance + cell`.
    pub fn distance_at(&self, p: Point) -> f64 {
        self.index_of(p).map_or(0.0, |i| self.dist[i])
    }

    /// Whether no centre of the body fits in `p`'s cell.
    pub fn lethal_at(&self, p: Point) -> bool {
        self.distance_at(p) < self.body
    }

    /// Records an obstacle point (a sonar echo): every cell within the cap
    /// gets its distance lowered to it. Returns whether the point's cell was
    /// not marked before (a point outside the grid is ignored).
    pub fn mark(&mut self, p: Point) -> bool {
        let Some(k) = self.index_of(p) else {
            return false;
        };
        if self.marked[k] {
            return false;
        }
        self.marked[k] = true;
        let reach = (self.cap / self.frame.cell).ceil() as isize + 1;
        let (kx, ky) = (
            (k % self.frame.width) as isize,
            (k / self.frame.width) as isize,
        );
        for y in (ky - reach).max(0)..=(ky + reach).min(self.frame.height as isize - 1) {
            for x in (kx - reach).max(0)..=(kx + reach).min(self.frame.width as isize - 1) {
                let i = y as usize * self.frame.width + x as usize;
                let d = (self.centre(i) - p).norm();
                if d < self.dist[i] {
                    self.dist[i] = d;
                }
            }
        }
        true
    }

    /// Cost factor of a step into cell `i` (`None` when it is lethal).
    fn factor(&self, i: usize) -> Option<f64> {
        let d = self.dist[i];
        if d < self.body {
            return None;
        }
        if self.clearance <= 0.0 || d >= self.body + self.clearance {
            return Some(1.0);
        }
        let x = (self.body + self.clearance - d) / self.clearance;
        Some(1.0 + SOFT_WEIGHT * x * x)
    }

    /// Whether every point of `a → b` (sampled at half a cell) lies in a cell
    /// at least `need` from obstacles.
    pub fn line_clear(&self, a: Point, b: Point, need: f64) -> bool {
        let n = ((b - a).norm() / (0.5 * self.frame.cell)).ceil().max(1.0) as usize;
        (1..=n).all(|k| {
            let p = a + (b - a) * (k as f64 / n as f64);
            self.index_of(p).is_some_and(|i| self.dist[i] >= need)
        })
    }

    /// A smoothed collision-free path from `from` to `goal` (or, when the
    /// goal's cell is lethal, to a cell within `tolerance` of it), first point
    /// `from`; `None` when there is none on what the map holds.
    pub fn plan(&self, from: Point, goal: Point, tolerance: f64) -> Option<Vec<Point>> {
        let s = self.index_of(from)?;
        let g = self.index_of(goal);
        let goal_open = g.is_some_and(|g| self.factor(g).is_some());
        let escape = self.body + self.clearance + 2.0 * self.frame.cell;
        let step_factor = |i: usize| -> Option<f64> {
            self.factor(i).or_else(|| {
                ((self.centre(i) - from).norm() <= escape && i != usize::MAX).then_some(ESCAPE_COST)
            })
        };
        let is_goal = |i: usize| -> bool {
            if goal_open {
                Some(i) == g
            } else {
                (self.centre(i) - goal).norm() <= tolerance && self.factor(i).is_some()
            }
        };
        let heuristic = |i: usize| (self.centre(i) - goal).norm();
        let cells = search(&self.frame, s, step_factor, heuristic, is_goal)?;
        let mut points: Vec<Point> = cells.iter().map(|&i| self.centre(i)).collect();
        points[0] = from;
        if goal_open {
            let last = points.len() - 1;
            if last == 0 {
                points.push(goal);
            } else {
                points[last] = goal;
            }
        }
        Some(self.smooth(&points, &cells))
    }

    /// Line-of-sight shortening that never lowers the clearance the grid
    /// path had (capped at `body + clearance`).
    fn smooth(&self, points: &[Point], cells: &[usize]) -> Vec<Point> {
        if points.len() <= 2 {
            return points.to_vec();
        }
        let want = self.body + self.clearance;
        let mut out = vec![points[0]];
        let mut i = 0;
        while i + 1 < points.len() {
            let mut best = i + 1;
            let mut least = self.dist[cells[i]].min(self.dist[cells[i + 1]]);
            let mut j = i + 2;
            while j < points.len() {
                least = least.min(self.dist[cells[j]]);
                if self.line_clear(points[i], points[j], least.min(want)) {
                    best = j;
                    j += 1;
                } else {
                    break;
                }
            }
            out.push(points[best]);
            i = best;
        }
        out
    }
}
