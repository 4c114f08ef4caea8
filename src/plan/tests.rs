//! Plans with answers worked out by hand.

use super::*;
use crate::geometry::{Point, Pose};
use crate::robot::SONAR_COUNT;
use crate::scenario::{Scenario, ScenarioSpec};

fn scenario(json: &str) -> Scenario {
    serde_json::from_str::<ScenarioSpec>(json)
        .unwrap()
        .build()
        .unwrap()
}

fn length(path: &[Point]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The least costmap distance along a path (sampled every 2 cm).
fn least_distance(map: &Costmap, path: &[Point]) -> f64 {
    let mut least = f64::INFINITY;
    for w in path.windows(2) {
        let n = ((w[1] - w[0]).norm() / 0.02).ceil().max(1.0) as usize;
        for k in 0..=n {
            least = least.min(map.distance_at(w[0] + (w[1] - w[0]) * (k as f64 / n as f64)));
        }
    }
    least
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
    let (planner, path) = first_plan(&s, &params);
    let l = length(&path);
    // Through the corner's clearance disc: between the two legs cut at the
    // corner (|(0,0)→(3.4+r,0.6−r)| + …) and the centre-line staircase 8 m.
    assert!(l > 7.0 && l < 8.0, "{l} {path:?}");
    // Not a staircase: a handful of vertices.
    assert!(path.len() <= 6, "{path:?}");
    let least = least_distance(planner.costmap(), &path);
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
    let (planner, path) = first_plan(&s, &GlobalParams::default());
    let l = length(&path);
    assert!(l > 5.8 && l < 6.5, "{l} {path:?}");
    assert!(least_distance(planner.costmap(), &path) >= s.robot.body_radius);
    // It never enters the U (0.9 < y < 3 with |x| < 0.8).
    assert!(
        path.iter()
            .all(|p| !(p.x.abs() < 0.8 && p.y > 0.9 && p.y < 3.0)),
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
    assert!(
        least_distance(planner.costmap(), &path[path.len() - ahead.len()..]) >= s.robot.body_radius
    );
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
