//! What can be wrong with an imported map or problem file.

use crate::validation::ValidationErrors;
use crate::world::limits::{MAX_GRID_CELLS, MAX_GRID_SIDE};
use thiserror::Error;

/// One precise reason an import failed. Lines and columns are 1-based and
/// count from the start of the input the parser was handed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ImportError {
    /// The input ends before the header is complete.
    #[error("line {line}: the header ends early, expected {expected}")]
    TruncatedHeader {
        /// The line where more was expected.
        line: usize,
        /// What was expected there.
        expected: String,
    },
    /// A header field is malformed or out of range.
    #[error("line {line}, column {column}: {message}")]
    Header {
        /// Line of the field.
        line: usize,
        /// Column where the field starts.
        column: usize,
        /// A sentence.
        message: String,
    },
    /// The header claims a grid beyond the world limits (checked before allocating).
    #[error(
        "line {line}: a {width}×{height} grid is too large (at most {MAX_GRID_SIDE} cells per side and {MAX_GRID_CELLS} cells in all)"
    )]
    TooLarge {
        /// Line of the header field.
        line: usize,
        /// Claimed width, cells.
        width: u64,
        /// Claimed height, cells.
        height: u64,
    },
    /// A grid row has the wrong number of cells.
    #[error("line {line}: row {row} has {found} cells, the header says {expected}")]
    RowLength {
        /// Line of the row.
        line: usize,
        /// Row index, 0 = top.
        row: usize,
        /// Cells found.
        found: usize,
        /// Cells the header promised.
        expected: usize,
    },
    /// The grid has fewer or more rows than the header says.
    #[error("line {line}: the map has {found} rows, the header says {expected}")]
    RowCount {
        /// Line where the mismatch shows (the end, or the first extra row).
        line: usize,
        /// Rows found (at least, for extra rows).
        found: usize,
        /// Rows the header promised.
        expected: usize,
    },
    /// A cell character the format does not define.
    #[error("line {line}, column {column}: unknown cell {found:?} (expected one of {allowed})")]
    UnknownCell {
        /// Line of the row.
        line: usize,
        /// Column of the character (1-based, in characters).
        column: usize,
        /// The character.
        found: char,
        /// The characters the format allows.
        allowed: &'static str,
    },
    /// The bytes are not a PGM image.
    #[error(
        "not a PGM image: it starts with {found:?}, expected the magic P2 (ASCII) or P5 (binary)"
    )]
    BadMagic {
        /// The first bytes, escaped.
        found: String,
    },
    /// A PGM header field (width, height, maxval) or ASCII pixel is missing or malformed.
    #[error("PGM byte {offset}: {message}")]
    Pgm {
        /// Byte offset of the problem.
        offset: usize,
        /// A sentence.
        message: String,
    },
    /// The PGM maxval is outside 1–65535.
    #[error("PGM maxval {found} is not between 1 and 65535")]
    BadMaxval {
        /// The maxval found.
        found: u64,
    },
    /// A pixel value above the maxval.
    #[error("PGM pixel at row {row}, column {column} is {value}, above the maxval {maxval}")]
    PixelAboveMaxval {
        /// Row, 0 = top.
        row: usize,
        /// Column, 0 = left.
        column: usize,
        /// The value.
        value: u64,
        /// The maxval.
        maxval: u64,
    },
    /// The PGM raster is shorter than width × height.
    #[error("the PGM raster ends early: {found} of {expected} pixels")]
    TruncatedRaster {
        /// Pixels read.
        found: usize,
        /// Pixels expected.
        expected: usize,
    },
    /// A YAML line that is not `key: value`.
    #[error("YAML line {line}: {message}")]
    YamlSyntax {
        /// The line.
        line: usize,
        /// A sentence.
        message: String,
    },
    /// A required YAML key is absent.
    #[error("the YAML has no `{key}` key (map_server needs image, resolution and origin)")]
    MissingKey {
        /// The key.
        key: &'static str,
    },
    /// A YAML value of the wrong type or range.
    #[error("YAML line {line}, `{key}`: {message}")]
    BadValue {
        /// The line.
        line: usize,
        /// The key.
        key: String,
        /// A sentence.
        message: String,
    },
    /// A problem row that names another map, or whose size differs from the map's.
    #[error("line {line}: the problem names {found}, but the map is {expected}")]
    WrongMap {
        /// The row's line.
        line: usize,
        /// What the row says.
        found: String,
        /// What the map is.
        expected: String,
    },
    /// A problem row with a missing or malformed field.
    #[error("line {line}, field `{field}`: {message}")]
    BadField {
        /// The row's line.
        line: usize,
        /// The field's name.
        field: String,
        /// A sentence.
        message: String,
    },
    /// A start or goal outside the map.
    #[error("line {line}: the {which} ({x}, {y}) lies outside the map ({width} × {height} {unit})")]
    OutOfBounds {
        /// The row's line (0 when not from a file).
        line: usize,
        /// `start` or `goal`.
        which: &'static str,
        /// x (cells or metres).
        x: f64,
        /// y (cells or metres).
        y: f64,
        /// The map's width in `unit`.
        width: f64,
        /// The map's height in `unit`.
        height: f64,
        /// `cells` or `m`.
        unit: &'static str,
    },
    /// A JSON document (BARN) with a missing, malformed or inconsistent field.
    #[error("{pointer}: {message}")]
    Json {
        /// JSON pointer to the field.
        pointer: String,
        /// A sentence.
        message: String,
    },
    /// A parameter the caller chose (not the file) is out of range.
    #[error("{name}: {message}")]
    BadParameter {
        /// The parameter, e.g. `cell`.
        name: &'static str,
        /// A sentence.
        message: String,
    },
    /// The format could not be recognised, or this input is not importable alone.
    #[error("{0}")]
    Format(String),
}

impl ImportError {
    /// The error as a [`ValidationErrors`] pointing at `pointer` (the field of
    /// the request that carried the file), for the HTTP layer.
    pub fn into_validation(self, pointer: &str) -> ValidationErrors {
        ValidationErrors::one(pointer, self.to_string())
    }
}
