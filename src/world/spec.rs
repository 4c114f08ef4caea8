//! The wire shape of a world: what a user writes in a scenario file or sends
//! to `POST /v1/scenarios`. Metres, counter-clockwise polygons or clockwise
//! ones (both windings are accepted).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Obstacles and an optional occupancy grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// Polygons, segments and circles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// An occupancy grid, merged into rectangles when the world is built.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<GridSpec>,
}

/// One obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstacleSpec {
    /// A simple polygon (no self-intersection), at least 3 vertices, either winding.
    Polygon {
        /// Vertices `[x, y]`, metres; the last connects back to the first.
        points: Vec<[f64; 2]>,
    },
    /// A thin wall.
    Segment {
        /// One end `[x, y]`.
        from: [f64; 2],
        /// The other end `[x, y]`.
        to: [f64; 2],
    },
    /// A disc.
    Circle {
        /// Centre `[x, y]`.
        center: [f64; 2],
        /// Radius, metres, > 0.
        radius: f64,
    },
}

/// An occupancy grid: `#` occupied, `.` free; the first row is the top (largest y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Cell side, metres.
    pub cell: f64,
    /// World position of the grid's lower-left corner (as in ROS map_server).
    pub origin: [f64; 2],
    /// Rows of equal length, top row first.
    pub rows: Vec<String>,
}
