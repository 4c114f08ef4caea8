//! A* on an 8-connected grid of square cells: the search that both the
//! efficiency metric's shortest path ([`crate::shortest`]) and the global
//! planner's costmap ([`crate::plan`]) run. They differ in what a cell
//! costs and where the search ends, which they pass in; the expansion
//! order, the tie-breaking and the path read back are this module's, so
//! both stay deterministic in the same way.

use crate::geometry::{Point, Vector};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Where a grid lies: cell `i` is column `i % width`, row `i / width`,
/// rows upward from `origin` (the lower-left corner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridFrame {
    /// The lower-left corner of cell 0.
    pub origin: Point,
    /// Cell side, metres.
    pub cell: f64,
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl GridFrame {
    /// The grid over `bounds` (a world's, if it has any), `start` and
    /// `goal`, `margin` beyond them on every side, with cells of `finest`
    /// metres — coarser when the area would need more than `max_cells`.
    pub fn around(
        bounds: Option<(Point, Point)>,
        start: Point,
        goal: Point,
        margin: f64,
        finest: f64,
        max_cells: usize,
    ) -> GridFrame {
        let (mut lo, mut hi) = (
            Point::new(start.x.min(goal.x), start.y.min(goal.y)),
            Point::new(start.x.max(goal.x), start.y.max(goal.y)),
        );
        if let Some((a, b)) = bounds {
            lo = Point::new(lo.x.min(a.x), lo.y.min(a.y));
            hi = Point::new(hi.x.max(b.x), hi.y.max(b.y));
        }
        let (lo, hi) = (
            lo - Vector::new(margin, margin),
            hi + Vector::new(margin, margin),
        );
        // √(W·H/max) fills the cap if the sides divide evenly; their
        // ceilings can go over it (a thin strip by far), so the cell grows
        // by 0.1 % until ceil(W/s)·ceil(H/s) fits: within 0.1 % of the
        // finest cell that does.
        let (w, h, max) = (hi.x - lo.x, hi.y - lo.y, max_cells as f64);
        let mut cell = finest.max((w * h / max).sqrt());
        while (w / cell).ceil() * (h / cell).ceil() > max {
            cell *= 1.001;
        }
        GridFrame {
            origin: lo,
            cell,
            width: ((hi.x - lo.x) / cell).ceil() as usize,
            height: ((hi.y - lo.y) / cell).ceil() as usize,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The centre of cell `i`.
    pub fn centre(&self, i: usize) -> Point {
        let (x, y) = (i % self.width, i / self.width);
        Point::new(
            self.origin.x + (x as f64 + 0.5) * self.cell,
            self.origin.y + (y as f64 + 0.5) * self.cell,
        )
    }

    /// The cell holding `p`, if it lies on the grid.
    pub fn index_of(&self, p: Point) -> Option<usize> {
        let x = ((p.x - self.origin.x) / self.cell).floor();
        let y = ((p.y - self.origin.y) / self.cell).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height)
            .then(|| y as usize * self.width + x as usize)
    }
}

/// An open-set entry: `f = g + h` and the cell. The heap pops the least
/// `f`, and among equal `f` the lowest cell index.
#[derive(PartialEq)]
struct Open(f64, usize);
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| other.1.cmp(&self.1))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The 8 moves, in the order they are tried.
const MOVES: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// The cheapest cell path from `start` to the first cell popped for which
/// `is_goal` holds, `start` first; `None` when none is reachable.
///
/// A move into cell `j` costs its length (one cell side, or √2 of it
/// diagonally) times `factor(j)`; `None` is impassable. A diagonal move also
/// needs both orthogonal cells beside it passable (no corner cutting).
/// `heuristic` must never overestimate the remaining cost.
pub fn search(
    frame: &GridFrame,
    start: usize,
    factor: impl Fn(usize) -> Option<f64>,
    heuristic: impl Fn(usize) -> f64,
    is_goal: impl Fn(usize) -> bool,
) -> Option<Vec<usize>> {
    let (width, height) = (frame.width as isize, frame.height as isize);
    let n = frame.len();
    let mut cost = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    cost[start] = 0.0;
    open.push(Open(heuristic(start), start));
    let mut reached = None;
    while let Some(Open(_, i)) = open.pop() {
        if closed[i] {
            continue;
        }
        closed[i] = true;
        if is_goal(i) {
            reached = Some(i);
            break;
        }
        let (x, y) = ((i % frame.width) as isize, (i / frame.width) as isize);
        for (dx, dy) in MOVES {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= width || ny >= height {
                continue;
            }
            let j = ny as usize * frame.width + nx as usize;
            if closed[j] {
                continue;
            }
            let Some(f) = factor(j) else {
                continue;
            };
            let length = if dx != 0 && dy != 0 {
                let a = y as usize * frame.width + nx as usize;
                let b = ny as usize * frame.width + x as usize;
                if factor(a).is_none() || factor(b).is_none() {
                    continue;
                }
                frame.cell * std::f64::consts::SQRT_2
            } else {
                frame.cell
            };
            let c = cost[i] + length * f;
            if c < cost[j] {
                cost[j] = c;
                parent[j] = i;
                open.push(Open(c + heuristic(j), j));
            }
        }
    }
    let end = reached?;
    let mut cells = vec![end];
    while let Some(&last) = cells.last() {
        if last == start {
            break;
        }
        cells.push(parent[last]);
    }
    cells.reverse();
    Some(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(width: usize, height: usize) -> GridFrame {
        GridFrame {
            origin: Point::new(0.0, 0.0),
            cell: 1.0,
            width,
            height,
        }
    }

    #[test]
    fn a_frame_never_has_more_than_max_cells_and_is_not_coarser_than_it_must_be() {
        for (w, h, max) in [
            (5000.0, 3000.0, 4_000_000),
            (100.0, 100.0, 4_000_000),
            (7.3, 1234.5, 10_000),
            (1.0, 1.0, 1),
            (999.9, 0.1, 5_000),
        ] {
            let f = GridFrame::around(None, Point::new(0.0, 0.0), Point::new(w, h), 0.0, 1e-3, max);
            assert!(
                f.len() <= max,
                "{w} × {h}: {} × {} > {max}",
                f.width,
                f.height
            );
            // And not coarser than it must be: 0.2 % finer goes over the cap.
            let finer = f.cell / 1.002;
            let n = (w / finer).ceil() * (h / finer).ceil();
            assert!(n > max as f64, "{w} × {h}: {finer} still fits");
        }
    }

    #[test]
    fn cells_and_points_map_both_ways() {
        let f = frame(4, 3);
        assert_eq!(f.centre(5), Point::new(1.5, 1.5));
        assert_eq!(f.index_of(Point::new(1.2, 1.9)), Some(5));
        assert_eq!(f.index_of(Point::new(4.0, 0.5)), None);
        assert_eq!(f.index_of(Point::new(-0.1, 0.5)), None);
    }

    #[test]
    fn the_search_goes_round_a_wall_without_cutting_its_corner() {
        // 5 × 3, a wall in column 2 of rows 0 and 1: from (0,0) to (4,0)
        // the path must climb to row 2 and pass above it.
        let f = frame(5, 3);
        let blocked = [2, 7];
        let free = |i: usize| (!blocked.contains(&i)).then_some(1.0);
        let goal = 4;
        let h = |i: usize| (f.centre(i) - f.centre(goal)).norm();
        let path = search(&f, 0, free, h, |i| i == goal).expect("a way round");
        assert_eq!(path.first(), Some(&0));
        assert_eq!(path.last(), Some(&goal));
        assert!(path.iter().all(|i| !blocked.contains(i)), "{path:?}");
        assert!(path.contains(&12), "passes above the wall: {path:?}");
        // Each step is to a neighbour, and no diagonal step cuts the wall's corner.
        for w in path.windows(2) {
            let (a, b) = (w[0] as isize, w[1] as isize);
            let (dx, dy) = (b % 5 - a % 5, b / 5 - a / 5);
            assert!(dx.abs() <= 1 && dy.abs() <= 1, "{path:?}");
            if dx != 0 && dy != 0 {
                let side = [(a / 5) * 5 + b % 5, (b / 5) * 5 + a % 5];
                assert!(
                    side.iter().all(|s| !blocked.contains(&(*s as usize))),
                    "{path:?}"
                );
            }
        }
    }

    #[test]
    fn a_walled_off_goal_is_unreachable() {
        let f = frame(3, 1);
        assert_eq!(
            search(&f, 0, |i| (i != 1).then_some(1.0), |_| 0.0, |i| i == 2),
            None
        );
    }
}
