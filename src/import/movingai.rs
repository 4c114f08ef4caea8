//! Moving AI `.map` grids, `.scen` problems, and the metric `.scen.tsv`
//! problems of `movingai/converted`.

use super::text::{check_cell, checked_size, count, numbered_lines, read_rows, tokens};
use super::{ImportError, Problem, cell_centre, default_goal_tolerance, grid_size, stem};
use crate::world::GridSpec;

/// The cells of a Moving AI map.
pub const MOVINGAI_CELLS: &str = "'.' 'G' 'S' (passable), '@' 'O' 'T' 'W' (blocked)";

/// Parses a Moving AI `.map` (`type octile`, `height H`, `width W`, `map`,
/// then H rows) into a grid of `cell` metres with its lower-left corner at `[0, 0]`.
pub fn parse_movingai_map(text: &str, cell: f64) -> Result<GridSpec, ImportError> {
    let cell = check_cell(cell).map_err(|message| ImportError::BadParameter {
        name: "cell",
        message,
    })?;
    let mut lines = numbered_lines(text);
    let (mut width, mut height, mut typed) = (None, None, false);
    let mut last = 0;
    let map_line = loop {
        let Some((line, l)) = lines.next() else {
            return Err(ImportError::TruncatedHeader {
                line: last + 1,
                expected: "`type octile`, `height H`, `width W` and `map`".into(),
            });
        };
        last = line;
        let t = tokens(l);
        match t.as_slice() {
            [] => {}
            [(_, "map")] => break line,
            [(_, "type"), (column, kind)] => {
                if *kind != "octile" {
                    return Err(ImportError::Header {
                        line,
                        column: *column,
                        message: format!("the map type must be `octile`, got {kind:?}"),
                    });
                }
                typed = true;
            }
            [(_, "height"), h] => height = Some((line, count(line, *h, "the height")?)),
            [(_, "width"), w] => width = Some((line, count(line, *w, "the width")?)),
            [(column, _), ..] => {
                return Err(ImportError::Header {
                    line,
                    column: *column,
                    message: format!(
                        "expected `type octile`, `height H`, `width W` or `map`, got {l:?}"
                    ),
                });
            }
        }
    };
    let missing = |what: &str| ImportError::Header {
        line: map_line,
        column: 1,
        message: format!("the header has no `{what}` line before `map`"),
    };
    if !typed {
        return Err(missing("type octile"));
    }
    let (hl, h) = height.ok_or_else(|| missing("height H"))?;
    let (wl, w) = width.ok_or_else(|| missing("width W"))?;
    let (w, h) = checked_size(hl.max(wl), w, h)?;
    let rows = read_rows(&mut lines, map_line, w, h, MOVINGAI_CELLS, |c| match c {
        '.' | 'G' | 'S' => Some(b'.'),
        '@' | 'O' | 'T' | 'W' => Some(b'#'),
        _ => None,
    })?;
    Ok(GridSpec {
        cell,
        origin: [0.0, 0.0],
        rows,
    })
}

/// Splits a problem row on tabs (or on whitespace if it has no tab).
fn fields(l: &str) -> Vec<&str> {
    if l.contains('\t') {
        l.split('\t').map(str::trim).collect()
    } else {
        l.split_whitespace().collect()
    }
}

fn field<T: std::str::FromStr>(
    line: usize,
    name: &str,
    s: &str,
    what: &str,
) -> Result<T, ImportError> {
    s.parse().map_err(|_| ImportError::BadField {
        line,
        field: name.into(),
        message: format!("expected {what}, got {s:?}"),
    })
}

/// Parses a Moving AI `.scen` (`version 1`, then tab-separated `bucket map
/// width height start_x start_y goal_x goal_y optimal_length`) into problems
/// on `grid`, named `<map stem>#<index>` (0-based, in file order).
///
/// With `map_name` given (the map's file name), every row must name the same
/// map (directories and extension aside, so `maze-32-32-4.map` matches the
/// converted `maze-32-32-4.txt`); every row must state the grid's size, and its
/// cells must lie on the grid.
pub fn parse_movingai_scen(
    text: &str,
    map_name: Option<&str>,
    grid: &GridSpec,
) -> Result<Vec<Problem>, ImportError> {
    let (w, h) = grid_size(grid);
    let mut lines = numbered_lines(text).filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, l)) if matches!(tokens(l).as_slice(), [(_, "version"), (_, "1" | "1.0")]) => {}
        Some((line, l)) => {
            return Err(ImportError::Header {
                line,
                column: 1,
                message: format!("expected `version 1`, got {l:?}"),
            });
        }
        None => {
            return Err(ImportError::TruncatedHeader {
                line: 1,
                expected: "`version 1`".into(),
            });
        }
    }
    let tolerance = default_goal_tolerance(grid.cell);
    let mut problems = Vec::new();
    for (line, l) in lines {
        let f = fields(l);
        if f.len() != 9 {
            return Err(ImportError::BadField {
                line,
                field: "row".into(),
                message: format!(
                    "expected 9 tab-separated fields (bucket, map, width, height, start_x, start_y, goal_x, goal_y, optimal_length), got {}",
                    f.len()
                ),
            });
        }
        let _: u64 = field(line, "bucket", f[0], "a whole number")?;
        let named = stem(f[1]);
        if let Some(expected) = map_name.map(stem)
            && named != expected
        {
            return Err(ImportError::WrongMap {
                line,
                found: format!("map {:?}", f[1]),
                expected: format!("{expected:?}"),
            });
        }
        let mut n = [0u64; 6];
        for (k, name) in ["width", "height", "start_x", "start_y", "goal_x", "goal_y"]
            .iter()
            .enumerate()
        {
            n[k] = field(line, name, f[k + 2], "a whole number of cells")?;
        }
        let _: f64 = field(line, "optimal_length", f[8], "a number")?;
        if (n[0], n[1]) != (w as u64, h as u64) {
            return Err(ImportError::WrongMap {
                line,
                found: format!("a {}×{} map", n[0], n[1]),
                expected: format!("{w}×{h}"),
            });
        }
        let cell = |which, x: u64, y: u64| {
            if x >= w as u64 || y >= h as u64 {
                return Err(ImportError::OutOfBounds {
                    line,
                    which,
                    x: x as f64,
                    y: y as f64,
                    width: w as f64,
                    height: h as f64,
                    unit: "cells",
                });
            }
            Ok(cell_centre(grid, x as usize, y as usize))
        };
        let start = cell("start", n[2], n[3])?;
        let goal = cell("goal", n[4], n[5])?;
        let name = format!("{named}#{}", problems.len());
        problems.push(Problem::toward_goal(name, start, goal, tolerance));
    }
    Ok(problems)
}

/// Parses a converted `.scen.tsv` (a header row naming the columns, among
/// them `start_x_m start_y_m goal_x_m goal_y_m`, then one problem per row, in
/// metres) into problems on `grid`, named `<map_name stem>#<index>`.
pub fn parse_converted_scen(
    text: &str,
    map_name: &str,
    grid: &GridSpec,
) -> Result<Vec<Problem>, ImportError> {
    let mut lines = numbered_lines(text).filter(|(_, l)| !l.trim().is_empty());
    let (header_line, header) = lines.next().ok_or_else(|| ImportError::TruncatedHeader {
        line: 1,
        expected: "a header row naming start_x_m, start_y_m, goal_x_m and goal_y_m".into(),
    })?;
    let columns = fields(header);
    let mut at = [0usize; 4];
    for (k, name) in ["start_x_m", "start_y_m", "goal_x_m", "goal_y_m"]
        .iter()
        .enumerate()
    {
        at[k] = columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| ImportError::Header {
                line: header_line,
                column: 1,
                message: format!("the header row has no `{name}` column"),
            })?;
    }
    let (w, h) = grid_size(grid);
    let (width, height) = (w as f64 * grid.cell, h as f64 * grid.cell);
    let tolerance = default_goal_tolerance(grid.cell);
    let mut problems = Vec::new();
    for (line, l) in lines {
        let f = fields(l);
        if f.len() != columns.len() {
            return Err(ImportError::BadField {
                line,
                field: "row".into(),
                message: format!(
                    "expected {} fields like the header, got {}",
                    columns.len(),
                    f.len()
                ),
            });
        }
        let mut v = [0f64; 4];
        for k in 0..4 {
            v[k] = field(line, columns[at[k]], f[at[k]], "a number of metres")?;
            if !v[k].is_finite() {
                return Err(ImportError::BadField {
                    line,
                    field: columns[at[k]].into(),
                    message: "expected a finite number".into(),
                });
            }
        }
        for (which, x, y) in [("start", v[0], v[1]), ("goal", v[2], v[3])] {
            let (dx, dy) = (x - grid.origin[0], y - grid.origin[1]);
            if !(0.0..=width).contains(&dx) || !(0.0..=height).contains(&dy) {
                return Err(ImportError::OutOfBounds {
                    line,
                    which,
                    x,
                    y,
                    width,
                    height,
                    unit: "m",
                });
            }
        }
        let name = format!("{}#{}", stem(map_name), problems.len());
        problems.push(Problem::toward_goal(
            name,
            [v[0], v[1]],
            [v[2], v[3]],
            tolerance,
        ));
    }
    Ok(problems)
}

/// Parses either problem format, told apart by the first line: `version …`
/// is a Moving AI `.scen`, a tab-separated header a converted `.scen.tsv`.
pub fn parse_problems(
    text: &str,
    map_name: &str,
    grid: &GridSpec,
) -> Result<Vec<Problem>, ImportError> {
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    if first.trim_start().starts_with("version") {
        parse_movingai_scen(text, Some(map_name), grid)
    } else if first.contains("start_x_m") {
        parse_converted_scen(text, map_name, grid)
    } else {
        Err(ImportError::Format(format!(
            "line 1: cannot tell the problem format: expected `version 1` (Moving AI .scen) or a header row with start_x_m (converted .scen.tsv), got {first:?}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAP: &str = "type octile\nheight 2\nwidth 3\nmap\n.@G\nSTW\n";

    #[test]
    fn passable_and_blocked_terrain_become_free_and_occupied_cells() {
        let g = parse_movingai_map(MAP, 0.5).unwrap();
        assert_eq!(g.rows, vec![".#.", ".##"]);
        assert_eq!(g.cell, 0.5);
    }

    #[test]
    fn scen_cells_become_centres_with_the_top_row_first() {
        let g = parse_movingai_map(MAP, 1.0).unwrap();
        let scen = "version 1\n0\tm.map\t3\t2\t0\t0\t2\t0\t2.0\n";
        let p = parse_movingai_scen(scen, Some("dir/m.map"), &g).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].name, "m#0");
        assert_eq!((p[0].start.x, p[0].start.y), (0.5, 1.5));
        assert_eq!((p[0].goal.x, p[0].goal.y), (2.5, 1.5));
        assert_eq!(p[0].start.theta, 0.0);
        assert_eq!(p[0].goal_tolerance, 0.5);
    }
}
