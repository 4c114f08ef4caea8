//! BARN problems: `barn_NNN.json` (start, heading, goal, tolerance) with its
//! `barn_NNN.txt` map in the text form.

use super::{ImportError, Imported, Problem, grid_size, grid_world, parse_text};
use crate::scenario::{GoalSpec, StartSpec};
use serde::Deserialize;

/// The fields of a BARN problem file that culdesac uses (the rest — the
/// reference path, difficulty metrics — is ignored).
#[derive(Debug, Deserialize)]
struct BarnJson {
    world: u32,
    resolution_m: f64,
    grid_width: u64,
    grid_height: u64,
    start_local: [f64; 2],
    start_yaw_rad: f64,
    goal_local: [f64; 2],
    goal_tolerance_m: f64,
}

fn json(pointer: &str, message: String) -> ImportError {
    ImportError::Json {
        pointer: pointer.into(),
        message,
    }
}

/// Parses a BARN problem (`json`) and its map (`map_text`, the text form) into
/// a world and one problem named `barn_NNN`. The JSON's grid size and
/// resolution must match the map's, and its start and goal lie on the map.
pub fn parse_barn(json_text: &str, map_text: &str) -> Result<Imported, ImportError> {
    let b: BarnJson = crate::validation::from_json_str(json_text).map_err(|e| {
        let f = e.first();
        json(&f.pointer, f.message.clone())
    })?;
    let grid = parse_text(map_text)?;
    let (w, h) = grid_size(&grid);
    for (pointer, said, has) in [
        ("/grid_width", b.grid_width, w),
        ("/grid_height", b.grid_height, h),
    ] {
        if said != has as u64 {
            return Err(json(
                pointer,
                format!("the JSON says {said} cells but the map has {has}"),
            ));
        }
    }
    if (b.resolution_m - grid.cell).abs() > 1e-9 {
        return Err(json(
            "/resolution_m",
            format!(
                "the JSON says {} m per cell but the map says {}",
                b.resolution_m, grid.cell
            ),
        ));
    }
    let (width, height) = (w as f64 * grid.cell, h as f64 * grid.cell);
    for (pointer, p) in [
        ("/start_local", b.start_local),
        ("/goal_local", b.goal_local),
    ] {
        let inside = p[0].is_finite()
            && p[1].is_finite()
            && (0.0..=width).contains(&p[0])
            && (0.0..=height).contains(&p[1]);
        if !inside {
            return Err(json(
                pointer,
                format!(
                    "({}, {}) lies outside the map ({width} × {height} m)",
                    p[0], p[1]
                ),
            ));
        }
    }
    if !b.start_yaw_rad.is_finite() {
        return Err(json("/start_yaw_rad", "expected a finite number".into()));
    }
    let problem = Problem {
        name: format!("barn_{:03}", b.world),
        start: StartSpec {
            x: b.start_local[0],
            y: b.start_local[1],
            theta: b.start_yaw_rad,
        },
        goal: GoalSpec {
            x: b.goal_local[0],
            y: b.goal_local[1],
        },
        goal_tolerance: b.goal_tolerance_m,
    };
    Ok(Imported {
        world: grid_world(grid),
        problems: vec![problem],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const JSON: &str = r#"{"world": 7, "resolution_m": 0.5, "grid_width": 4, "grid_height": 4,
        "start_local": [1.0, 0.5], "start_yaw_rad": 1.57, "goal_local": [1.0, 1.75],
        "goal_tolerance_m": 0.3, "metrics": {"x": 1}}"#;

    #[test]
    fn a_barn_problem_keeps_its_heading_and_tolerance() {
        let i = parse_barn(JSON, "4 4 0.5\n....\n....\n....\n....\n").unwrap();
        let p = &i.problems[0];
        assert_eq!(p.name, "barn_007");
        assert_eq!((p.start.x, p.start.y, p.start.theta), (1.0, 0.5, 1.57));
        assert_eq!(p.goal_tolerance, 0.3);
    }

    #[test]
    fn a_json_that_disagrees_with_its_map_names_the_field() {
        let e = parse_barn(JSON, "3 4 0.5\n...\n...\n...\n...\n").unwrap_err();
        assert!(e.to_string().starts_with("/grid_width: "), "{e}");
        let e = parse_barn(r#"{"world": 1}"#, "1 1 0.5\n.\n").unwrap_err();
        assert!(e.to_string().contains("resolution_m"), "{e}");
    }
}
