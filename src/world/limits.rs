//! The documented size limits of a world. Anything larger is rejected with a
//! message naming the limit.

/// Most obstacles in `world.obstacles`.
pub const MAX_OBSTACLES: usize = 10_000;
/// Most vertices of one polygon (simplicity is checked in O(n²)).
pub const MAX_POLYGON_POINTS: usize = 1_000;
/// Most primitives (segments and circles) after polygons and grid are reduced.
pub const MAX_PRIMITIVES: usize = 400_000;
/// Most rows, and most columns, of a grid.
pub const MAX_GRID_SIDE: usize = 4_096;
/// Most cells of a grid (rows × columns).
pub const MAX_GRID_CELLS: usize = 4_194_304;
/// Smallest grid cell, metres.
pub const MIN_GRID_CELL: f64 = 0.005;
/// Largest grid cell, metres.
pub const MAX_GRID_CELL: f64 = 10.0;
/// Largest |coordinate| anywhere in a world, metres.
pub const MAX_COORDINATE: f64 = 10_000.0;
/// Largest circle radius, metres.
pub const MAX_RADIUS: f64 = 1_000.0;
