//! Plans with answers worked out by hand.

use super::*;
use crate::geometry::{Point, Pose, point_segment_distance};
use crate::robot::SONAR_COUNT;
use crate::scenario::{Scenario, ScenarioSpec};
use crate::world::Primitive;

fn scenario(json: &str) -> Scenario {
    serde_json::from_str::<ScenarioSpec>(json)
        .unwrap()
        .build()
        .unwrap()
}

fn length(path: &[Point]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The least distance between two segments: 0 if they cross, else the
/// least of each end's distance to the other segment.
fn segment_distance(p: Point, q: Point, a: Point, b: Point) -> f64 {
    if crate::geometry::segments_intersect(p, q, a, b) {
        return 0.0;
    }
    [
        point_segment_distance(p, a, b),
        point_segment_distance(q, a, b),
        point_segment_distance(a, p, q),
        point_segment_distance(b, p, q),
    ]
    .into_iter()
    .fold(f64::INFINITY, f64::min)
}

/// The least distance from the whole path (every point of every segment,
/// not samples) to the world's walls and discs, by geometry: not with the
/// planner's own costmap, whose cells would share its errors.
fn clearance_along(world: &crate::world::World, path: &[Point]) -> f64 {
    let mut least = f64::INFINITY;
    for w in path.windows(2) {
        for primitive in world.primitives() {
            let d = match primitive {
                Primitive::Segment(s) => segment_distance(w[0], w[1], s.a, s.b),
                Primitive::Circle(c, ball) => {
                    (point_segment_distance(*c, w[0], w[1]) - ball.radius).max(0.0)
                }
            };
            least = least.min(d);
        }
    }
    least
}

/// The least distance from the path's segments to the points `echoes`.
fn clearance_from(echoes: &[Point], path: &[Point]) -> f64 {
    path.windows(2)
        .flat_map(|w| {
            echoes
                .iter()
                .map(move |&e| point_segment_distance(e, w[0], w[1]))
        })
        .fold(f64::INFINITY, f64::min)
}

fn first_plan(s: &Scenario, params: &GlobalParams) -> (Planner, Vec<Point>) {
    let mut planner = Planner::new(s, params);
    let step = planner.step(0.0, s.start, &[f64::INFINITY; SONAR_COUNT]);
    let event = step.event.expect("the first step plans");
    assert_eq!(event.reason, PlanReason::Start);
    let path: Vec<Point> = event.path.iter().map(|p| Point::new(p[0], p[1])).collect();
    (planner, path)
}

#[test]
fn a_straight_corridor_is_one_straight_segment_down_its_middle() {
    // Walls at y = ±0.6 from x = −1 to 7; start (0, 0), goal (6, 0).
    let s = scenario(
        r#"{"world":{"obstacles":[
            {"type":"segment","from":[-1,0.6],"to":[7,0.6]},
            {"type":"segment","from":[-1,-0.6],"to":[7,-0.6]}]},
            "start":{"x":0,"y":0,"theta":0},"goal":{"x":6,"y":0}}"#,
    );
    let (_, path) = first_plan(&s, &GlobalParams::default());
    assert_eq!(path.len(), 2, "{path:?}");
    assert_eq!(path[0], Point::new(0.0, 0.0));
    assert_eq!(path[1], Point::new(6.0, 0.0));
}

#[test]
fn an_l_is_two_legs_that_keep_the_clearance_at_the_inner_corner() {
    // An L-shaped corridor 1.2 m wide: along +x from (0, 0) to x = 4, then
    // up to (4, 4). The inner corner is at (3.4, 0.6).
    let s = scenario(
        r#"{"world":{"obstacles":[
            {"type":"segment","from":[-0.6,-0.6],"to":[4.6,-0.6]},
            {"type":"segment","from":[4.6,-0.6],"to":[4.6,4.6]},
            {"type":"segment","from":[-0.6,0.6],"to":[3.4,0.6]},
            {"type":"segment","from":[3.4,0.6],"to":[3.4,4.6]},
            {"type":"segment","from":[-0.6,-0.6],"to":[-0.6,0.6]}]},
            "start":{"x":0,"y":0,"theta":0},"goal":{"x":4,"y":4}}"#,
    );
    let params = GlobalParams::default();
    let (_, path) = first_plan(&s, &params);
    let l = length(&path);
    // Through the corner's clearance disc: between the two legs cut at the
    // corner (|(0,0)→(3.4+r,0.6−r)| + …) and the centre-line staircase 8 m.
    assert!(l > 7.0 && l < 8.0, "{l} {path:?}");
    // Not a staircase: a handful of vertices.
    assert!(path.len() <= 6, "{path:?}");
    let least = clearance_along(&s.world, &path);
    let r = s.robot.body_radius;
    assert!(least >= r, "{least}");
    // The inner corner is passed at about body + clearance (0.38 m), not at the body radius.
    let corner = Point::new(3.4, 0.6);
    let nearest = path
        .windows(2)
        .map(|w| crate::geometry::point_segment_distance(corner, w[0], w[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(nearest > r + 0.5 * params.clearance, "{nearest}");
}

#[test]
fn a_u_trap_is_gone_around() {
    // The built-in U: walls x = ±1 (y 1…3) and y = 3; start (0, 0), goal
    // (0, 5). Around the right arm with 0.23 + 0.15 m of clearance:
    // |(0,0)→(1.38,1)| + 2 + |(1.38,3)→(0,5)| ≈ 1.70 + 2 + 2.43 = 6.13 m,
    // less where the clearance is traded for length (the soft cost).
    let s = crate::builtin::builtin("u").unwrap().build().unwrap();
    let (_, path) = first_plan(&s, &GlobalParams::default());
    let l = length(&path);
    assert!(l > 5.8 && l < 6.5, "{l} {path:?}");
    let least = clearance_along(&s.world, &path);
    assert!(least >= s.robot.body_radius, "{least} {path:?}");
    // It never enters the U: no segment of it crosses the mouth's line
    // (y = 1 between the arms) or the bottom wall.
    let mouth = (Point::new(-1.0, 1.0), Point::new(1.0, 1.0));
    assert!(
        path.windows(2)
            .all(|w| !crate::geometry::segments_intersect(w[0], w[1], mouth.0, mouth.1)),
        "{path:?}"
    );
}

#[test]
fn a_goal_sealed_in_by_the_map_gives_no_path_and_the_goal_as_the_carrot() {
    let s = scenario(
        r#"{"world":{"obstacles":[
            {"type":"segment","from":[1,1],"to":[5,1]},{"type":"segment","from":[5,1],"to":[5,5]},
            {"type":"segment","from":[5,5],"to":[1,5]},{"type":"segment","from":[1,5],"to":[1,1]}]},
            "start":{"x":0,"y":0,"theta":0},"goal":{"x":3,"y":3}}"#,
    );
    let mut planner = Planner::new(&s, &GlobalParams::default());
    let step = planner.step(0.0, s.start, &[f64::INFINITY; SONAR_COUNT]);
    assert_eq!(step.state, PlannerState::NoPath);
    assert_eq!(step.carrot, s.goal);
    assert!(step.event.unwrap().path.is_empty());
}

#[test]
fn the_carrot_is_the_lookahead_along_the_path() {
    let s = scenario(
        r#"{"world":{"obstacles":[]},"start":{"x":0,"y":0,"theta":0},"goal":{"x":5,"y":0}}"#,
    );
    let params = GlobalParams {
        lookahead: 0.8,
        ..GlobalParams::default()
    };
    let mut planner = Planner::new(&s, &params);
    let none = [f64::INFINITY; SONAR_COUNT];
    let first = planner.step(0.0, s.start, &none);
    assert!(
        (first.carrot - Point::new(0.8, 0.0)).norm() < 1e-9,
        "{first:?}"
    );
    // Half a metre on, 0.1 m off the line: projection 0.5, carrot 1.3.
    let later = planner.step(
        5.0,
        Pose {
            x: 0.5,
            y: 0.1,
            theta: 0.0,
        },
        &none,
    );
    assert!(later.event.is_none());
    assert!(
        (later.carrot - Point::new(1.3, 0.0)).norm() < 1e-9,
        "{later:?}"
    );
    // Near the end the carrot is the goal.
    let end = planner.step(
        9.0,
        Pose {
            x: 4.6,
            y: 0.0,
            theta: 0.0,
        },
        &none,
    );
    assert_eq!(end.carrot, s.goal);
}

#[test]
fn an_echo_on_the_path_blocks_it_and_the_replan_goes_around_the_echo() {
    // An open known world: the first plan is the straight line to (0, 5).
    let s = scenario(
        r#"{"world":{"obstacles":[]},"start":{"x":0,"y":0,"theta":1.5707963267948966},"goal":{"x":0,"y":5}}"#,
    );
    let mut planner = Planner::new(&s, &GlobalParams::default());
    let none = [f64::INFINITY; SONAR_COUNT];
    let first = planner.step(0.0, s.start, &none);
    assert_eq!(first.event.unwrap().path.len(), 2);
    // At (0, 1), the two front sonars (S3, S4, ±10°) echo 0.25 m ahead.
    let pose = Pose {
        x: 0.0,
        y: 1.0,
        theta: s.start.theta,
    };
    let mut ranges = none;
    ranges[3] = 0.25;
    ranges[4] = 0.25;
    let step = planner.step(3.0, pose, &ranges);
    let event = step.event.expect("a blocked path is replanned");
    assert_eq!(event.reason, PlanReason::Blocked);
    assert_eq!(planner.replans(), 1);
    let path: Vec<Point> = event.path.iter().map(|p| Point::new(p[0], p[1])).collect();
    // The echoes are about 0.25 m + the sonar's mount ahead, near (0, 1.4):
    // the new path keeps the body clear of them (after leaving the robot's
    // own neighbourhood) and is longer than the 4 m straight line.
    let ahead: Vec<Point> = path
        .iter()
        .copied()
        .skip_while(|p| (p - pose.position()).norm() < 0.6)
        .collect();
    assert!(!ahead.is_empty());
    assert!(length(&path) > 4.0, "{path:?}");
    // The echoes, placed as the sonars saw them: each mount, 0.25 m along its heading.
    let echoes: Vec<Point> = [3, 4]
        .iter()
        .map(|&i| {
            let m = s.robot.sonars[i];
            let (sin, cos) = pose.theta.sin_cos();
            let along = pose.theta + m.heading;
            Point::new(
                pose.x + cos * m.x - sin * m.y + 0.25 * along.cos(),
                pose.y + sin * m.x + cos * m.y + 0.25 * along.sin(),
            )
        })
        .collect();
    let least = clearance_from(&echoes, &path[path.len() - ahead.len()..]);
    assert!(least >= s.robot.body_radius, "{least} {echoes:?} {path:?}");
    // Within the replan interval, the same echoes again change nothing.
    let again = planner.step(3.1, pose, &ranges);
    assert!(again.event.is_none());
}

#[test]
fn stalled_progress_replans_after_stall_time() {
    let s = scenario(
        r#"{"world":{"obstacles":[]},"start":{"x":0,"y":0,"theta":0},"goal":{"x":5,"y":0}}"#,
    );
    let params = GlobalParams::default();
    let mut planner = Planner::new(&s, &params);
    let none = [f64::INFINITY; SONAR_COUNT];
    planner.step(0.0, s.start, &none);
    let before = planner.step(params.stall_time - 0.1, s.start, &none);
    assert!(before.event.is_none());
    let at = planner.step(params.stall_time, s.start, &none);
    assert_eq!(at.event.unwrap().reason, PlanReason::Stall);
}

#[test]
fn unknown_cells_of_a_known_map_are_free_for_the_planner() {
    // The truth has no obstacle; the known map has a column of `?` across
    // the way (free for the planner) — the plan is the straight line.
    let s = scenario(
        r#"{"world":{"obstacles":[]},
            "known_world":{"grid":{"cell":0.5,"origin":[1,-5],"rows":
              ["?","?","?","?","?","?","?","?","?","?","?","?","?","?","?","?","?","?","?","?"]}},
            "start":{"x":0,"y":0,"theta":0},"goal":{"x":3,"y":0}}"#,
    );
    let (_, path) = first_plan(&s, &GlobalParams::default());
    assert_eq!(path.len(), 2, "{path:?}");
    // The same column of `#` is a wall the plan goes around.
    let s = scenario(
        r##"{"world":{"obstacles":[]},
            "known_world":{"grid":{"cell":0.5,"origin":[1,-2],"rows":["#","#","#","#","#","#","#","#"]}},
            "start":{"x":0,"y":0,"theta":0},"goal":{"x":3,"y":0}}"##,
    );
    let (_, path) = first_plan(&s, &GlobalParams::default());
    assert!(length(&path) > 4.0, "{path:?}");
}

#[test]
fn out_of_range_parameters_name_their_field() {
    let spec: PlannerSpec =
        serde_json::from_str(r#"{"kind":"global","lookahead":0,"clearance":3}"#).unwrap();
    let e = spec.validate().unwrap_err();
    let pointers: Vec<&str> = e.0.iter().map(|f| f.pointer.as_str()).collect();
    assert_eq!(pointers, ["/clearance", "/lookahead"]);
    assert!(serde_json::from_str::<PlannerSpec>(r#"{"kind":"global","lookahed":1}"#).is_err());
    assert_eq!(
        serde_json::from_str::<PlannerSpec>(r#"{"kind":"none"}"#).unwrap(),
        PlannerSpec::None
    );
}

#[test]
fn a_huge_map_is_coarsened_to_at_most_max_cells_and_a_small_one_keeps_its_resolution() {
    let world = |json: &str| {
        serde_json::from_str::<crate::world::WorldSpec>(json)
            .unwrap()
            .build()
            .unwrap()
    };
    // 5 km × 3 km at 5 cm would be 6·10⁹ cells.
    let huge = world(r#"{"obstacles":[{"type":"segment","from":[0,0],"to":[5000,3000]}]}"#);
    let map = Costmap::new(
        &huge,
        0.23,
        0.15,
        0.05,
        Point::new(-1.0, 0.0),
        Point::new(5001.0, 3000.0),
    );
    let (w, h) = map.size();
    assert!(w * h <= MAX_CELLS, "{w} × {h}");
    assert!(
        w * h > MAX_CELLS / 4,
        "not coarser than it must be: {w} × {h}"
    );
    assert!(map.cell() > 0.05);
    let small = world(r#"{"obstacles":[{"type":"segment","from":[0,0],"to":[5,3]}]}"#);
    let map = Costmap::new(
        &small,
        0.23,
        0.15,
        0.05,
        Point::new(-1.0, 0.0),
        Point::new(6.0, 3.0),
    );
    assert_eq!(map.cell(), 0.05);
}
