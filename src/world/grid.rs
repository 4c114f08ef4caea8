//! Occupancy grids to rectangles.
//!
//! Unknown cells (`?`) are occupied here, as the maps README asks of a
//! ground robot (a planner's optimistic view maps them to free first, see
//! [`super::WorldSpec::build_optimistic`]). Runs of occupied cells in a row are merged, then runs with the same column
//! span in consecutive rows are merged into one rectangle. A 512×512 maze
//! becomes a few thousand rectangles instead of a quarter of a million boxes.

use super::GridSpec;
use crate::geometry::Point;

/// Merges the `#` (and `?`) cells of `rows` (top row first) into rectangles of cells:
/// `(row_top, row_bottom_inclusive, col_start, col_end_exclusive)`.
pub fn merge_occupied_runs(rows: &[&[u8]]) -> Vec<(usize, usize, usize, usize)> {
    let mut done = Vec::new();
    // Open rectangles: (col_start, col_end, row_top), sorted by column.
    let mut open: Vec<(usize, usize, usize)> = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        let mut runs = Vec::new();
        let mut c = 0;
        while c < row.len() {
            if matches!(row[c], b'#' | b'?') {
                let start = c;
                while c < row.len() && matches!(row[c], b'#' | b'?') {
                    c += 1;
                }
                runs.push((start, c));
            } else {
                c += 1;
            }
        }
        let mut next_open = Vec::with_capacity(runs.len());
        let mut j = 0;
        for (c0, c1) in runs {
            while j < open.len() && (open[j].0, open[j].1) < (c0, c1) {
                let (a, b, top) = open[j];
                done.push((top, r - 1, a, b));
                j += 1;
            }
            if j < open.len() && (open[j].0, open[j].1) == (c0, c1) {
                next_open.push(open[j]);
                j += 1;
            } else {
                next_open.push((c0, c1, r));
            }
        }
        for &(a, b, top) in &open[j..] {
            done.push((top, r - 1, a, b));
        }
        open = next_open;
    }
    let last = rows.len().saturating_sub(1);
    for (a, b, top) in open {
        done.push((top, last, a, b));
    }
    done
}

impl GridSpec {
    /// The occupied rectangles in world coordinates `(lower-left, upper-right)`.
    pub fn rectangles(&self) -> Vec<(Point, Point)> {
        let rows: Vec<&[u8]> = self.rows.iter().map(|r| r.as_bytes()).collect();
        let n = rows.len();
        merge_occupied_runs(&rows)
            .into_iter()
            .map(|(top, bottom, c0, c1)| {
                let x0 = self.origin[0] + c0 as f64 * self.cell;
                let x1 = self.origin[0] + c1 as f64 * self.cell;
                let y0 = self.origin[1] + (n - 1 - bottom) as f64 * self.cell;
                let y1 = self.origin[1] + (n - top) as f64 * self.cell;
                (Point::new(x0, y0), Point::new(x1, y1))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(rects: &[(usize, usize, usize, usize)]) -> usize {
        rects
            .iter()
            .map(|(t, b, c0, c1)| (b - t + 1) * (c1 - c0))
            .sum()
    }

    #[test]
    fn merged_rectangles_cover_exactly_the_occupied_cells() {
        let rows = ["##.##", "##.##", "#####", "....#"];
        let bytes: Vec<&[u8]> = rows.iter().map(|r| r.as_bytes()).collect();
        let rects = merge_occupied_runs(&bytes);
        let occupied = rows
            .iter()
            .flat_map(|r| r.bytes())
            .filter(|&b| b == b'#')
            .count();
        assert_eq!(cells(&rects), occupied);
        assert_eq!(rects.len(), 4);
        for (r, row) in bytes.iter().enumerate() {
            for (c, &b) in row.iter().enumerate() {
                let covered = rects
                    .iter()
                    .filter(|&&(t, bo, c0, c1)| r >= t && r <= bo && c >= c0 && c < c1)
                    .count();
                assert_eq!(covered, usize::from(b == b'#'), "cell ({r},{c})");
            }
        }
    }

    #[test]
    fn a_full_grid_is_one_rectangle() {
        let rows: Vec<String> = (0..64).map(|_| "#".repeat(64)).collect();
        let bytes: Vec<&[u8]> = rows.iter().map(|r| r.as_bytes()).collect();
        assert_eq!(merge_occupied_runs(&bytes), vec![(0, 63, 0, 64)]);
    }
}
