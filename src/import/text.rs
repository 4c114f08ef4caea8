//! The common text form: a `W H cell_m` line, then H rows of W cells, top row
//! first; `.` free, `#` occupied, `?` unknown (occupied).

use super::ImportError;
use crate::world::GridSpec;
use crate::world::limits::{MAX_GRID_CELL, MAX_GRID_CELLS, MAX_GRID_SIDE, MIN_GRID_CELL};

/// The cells of the text form.
pub const TEXT_CELLS: &str = "'.' (free), '#' (occupied), '?' (unknown, occupied)";

/// Parses the common text form into a grid with its lower-left corner at the
/// origin `[0, 0]` (set `origin` on the result to move it).
pub fn parse_text(text: &str) -> Result<GridSpec, ImportError> {
    parse_text_as(text, b'#')
}

/// [`parse_text`] for a known map (a scenario's `known_world`): `?` stays
/// `?` (unknown, free for a planner, occupied if it were the truth).
pub fn parse_text_known(text: &str) -> Result<GridSpec, ImportError> {
    parse_text_as(text, b'?')
}

fn parse_text_as(text: &str, unknown: u8) -> Result<GridSpec, ImportError> {
    let mut lines = numbered_lines(text);
    let (line, header) = lines.next().ok_or_else(|| ImportError::TruncatedHeader {
        line: 1,
        expected: "`W H cell_m` (width and height in cells, cell size in metres)".into(),
    })?;
    let tokens = tokens(header);
    if tokens.len() != 3 {
        return Err(ImportError::Header {
            line,
            column: 1,
            message: format!(
                "expected `W H cell_m` (three numbers), found {} field(s)",
                tokens.len()
            ),
        });
    }
    let width = count(line, tokens[0], "the width")?;
    let height = count(line, tokens[1], "the height")?;
    let (width, height) = checked_size(line, width, height)?;
    let cell = cell_size(line, tokens[2])?;
    let rows = read_rows(&mut lines, line, width, height, TEXT_CELLS, |c| match c {
        '.' => Some(b'.'),
        '#' => Some(b'#'),
        '?' => Some(unknown),
        _ => None,
    })?;
    Ok(GridSpec {
        cell,
        origin: [0.0, 0.0],
        rows,
    })
}

/// Lines numbered from 1, without their `\n` / `\r\n`.
pub(super) fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines().enumerate().map(|(i, l)| (i + 1, l))
}

/// Whitespace-separated tokens with their 1-based columns.
pub(super) fn tokens(line: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in line.char_indices().chain([(line.len(), ' ')]) {
        match (c.is_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((line[..s].chars().count() + 1, &line[s..i]));
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// A non-negative integer header field.
pub(super) fn count(
    line: usize,
    (column, s): (usize, &str),
    what: &str,
) -> Result<u64, ImportError> {
    s.parse::<u64>().map_err(|_| ImportError::Header {
        line,
        column,
        message: format!("{what} must be a whole number of cells, got {s:?}"),
    })
}

/// Checks a claimed size against the grid limits before anything is allocated.
pub(super) fn checked_size(
    line: usize,
    width: u64,
    height: u64,
) -> Result<(usize, usize), ImportError> {
    let side = MAX_GRID_SIDE as u64;
    if width == 0 || height == 0 {
        return Err(ImportError::Header {
            line,
            column: 1,
            message: format!("a grid needs at least one cell, got {width}×{height}"),
        });
    }
    if width > side || height > side || width.saturating_mul(height) > MAX_GRID_CELLS as u64 {
        return Err(ImportError::TooLarge {
            line,
            width,
            height,
        });
    }
    // Both fit in a usize: they are at most MAX_GRID_SIDE.
    Ok((width as usize, height as usize))
}

/// A cell size in metres within the world limits.
pub(super) fn cell_size(line: usize, (column, s): (usize, &str)) -> Result<f64, ImportError> {
    let cell: f64 = s.parse().map_err(|_| ImportError::Header {
        line,
        column,
        message: format!("the cell size must be a number of metres, got {s:?}"),
    })?;
    check_cell(cell).map_err(|message| ImportError::Header {
        line,
        column,
        message,
    })
}

/// Checks a cell size against the world limits.
pub(super) fn check_cell(cell: f64) -> Result<f64, String> {
    if cell.is_finite() && (MIN_GRID_CELL..=MAX_GRID_CELL).contains(&cell) {
        Ok(cell)
    } else {
        Err(format!(
            "the cell size must be between {MIN_GRID_CELL} and {MAX_GRID_CELL} m, got {cell}"
        ))
    }
}

/// Reads exactly `height` rows of `width` cells after the header (which ended
/// on `header_line`), mapping each character through `decode` to `#` or `.`;
/// only blank lines may follow.
pub(super) fn read_rows<'a>(
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
    header_line: usize,
    width: usize,
    height: usize,
    allowed: &'static str,
    decode: impl Fn(char) -> Option<u8>,
) -> Result<Vec<String>, ImportError> {
    let mut rows = Vec::with_capacity(height);
    let mut last = header_line;
    for (line, text) in lines.by_ref() {
        last = line;
        if rows.len() == height {
            if text.trim().is_empty() {
                continue;
            }
            return Err(ImportError::RowCount {
                line,
                found: height + 1,
                expected: height,
            });
        }
        let mut row = Vec::with_capacity(width);
        for (k, c) in text.chars().enumerate() {
            let cell = decode(c).ok_or(ImportError::UnknownCell {
                line,
                column: k + 1,
                found: c,
                allowed,
            })?;
            row.push(cell);
        }
        if row.len() != width {
            return Err(ImportError::RowLength {
                line,
                row: rows.len(),
                found: row.len(),
                expected: width,
            });
        }
        // Only ASCII '#' and '.' were pushed.
        rows.push(String::from_utf8(row).unwrap_or_default());
    }
    if rows.len() < height {
        return Err(ImportError::RowCount {
            line: last + 1,
            found: rows.len(),
            expected: height,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn question_marks_become_occupied_cells() {
        let g = parse_text("3 2 0.5\n.?#\n...\n").unwrap();
        assert_eq!(g.rows, vec![".##", "..."]);
        assert_eq!(g.cell, 0.5);
        assert_eq!(g.origin, [0.0, 0.0]);
    }

    #[test]
    fn tokens_carry_their_columns() {
        assert_eq!(tokens("  ab c\td"), vec![(3, "ab"), (6, "c"), (8, "d")]);
    }
}
