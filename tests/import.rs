//! The map importers on the shared benchmark maps (`../shared/maps`), on
//! malformed inputs written inline, and through the CLI.
//!
//! The shared maps are not in the repository. A test that needs one is
//! skipped when it is absent, with a `SKIPPED <test>:` line written straight to the
//! terminal (past the harness's output capture, so `cargo test` shows it) —
//! except when `CI` is set: CI runs with `../shared` beside the checkout, so
//! there an absent map fails the test instead of passing it silently.

use culdesac::import::{self, ImportError, Problem, ProblemChecker};
use culdesac::world::GridSpec;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "support/maps.rs"]
mod maps;
use maps::shared;

fn text(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn size(g: &GridSpec) -> (usize, usize) {
    (g.rows[0].len(), g.rows.len())
}

// --- the shared maps -------------------------------------------------------

#[test]
fn every_barn_world_becomes_24_to_96_rectangles_and_a_scenario_that_builds() {
    let Some(dir) = shared("barn/maps") else {
        return;
    };
    let mut jsons: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    jsons.sort();
    assert_eq!(jsons.len(), 150);
    let (mut fewest, mut most) = (usize::MAX, 0);
    for json in &jsons {
        let imported = import::parse_barn(&text(json), &text(&json.with_extension("txt")))
            .unwrap_or_else(|e| panic!("{}: {e}", json.display()));
        let grid = imported.world.grid.as_ref().unwrap();
        assert_eq!((size(grid), grid.cell), ((50, 104), 0.15));
        let rects = grid.rectangles().len();
        (fewest, most) = (fewest.min(rects), most.max(rects));
        let [spec] = imported.scenarios().collect::<Vec<_>>().try_into().unwrap();
        let name = json.file_stem().unwrap().to_str().unwrap();
        assert_eq!(spec.name.as_deref(), Some(name));
        assert_eq!(
            (spec.start.x, spec.start.y, spec.start.theta),
            (3.75, 3.6, 1.57)
        );
        assert_eq!((spec.goal.x, spec.goal.y), (3.75, 13.6));
        assert_eq!(spec.goal_tolerance, Some(1.0));
        spec.build().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    // The world builder merges row runs first (src/world/grid.rs): 24–96
    // rectangles per world, as ../shared/maps/README.md says for a row-first
    // merge (16–81 column-first).
    assert_eq!((fewest, most), (24, 96), "rectangles per world");
}

#[test]
fn a_moving_ai_scen_yields_one_problem_per_row_at_the_cell_centres() {
    let Some(dir) = shared("movingai/mapf") else {
        return;
    };
    let map = import::parse_movingai_map(&text(&dir.join("maze-32-32-4.map")), 1.0).unwrap();
    assert_eq!(size(&map), (32, 32));
    let scen = text(&dir.join("maze-32-32-4.scen"));
    let problems = import::parse_problems(&scen, "maze-32-32-4.map", &map).unwrap();
    assert_eq!(problems.len(), 200);
    // The first row: 13 maze-32-32-4.map 32 32 28 11 26 9 53.9
    let p = &problems[0];
    assert_eq!(p.name, "maze-32-32-4#0");
    assert_eq!((p.start.x, p.start.y), (28.5, 20.5));
    assert_eq!((p.goal.x, p.goal.y), (26.5, 22.5));
    assert!((p.start.theta - 0.75 * std::f64::consts::PI).abs() < 1e-12);
    assert_eq!(p.goal_tolerance, 0.5);
    // Every cell a row names is free, and every row with distinct cells builds.
    let world = import::grid_world(map.clone());
    for p in &problems {
        for (x, y) in [(p.start.x, p.start.y), (p.goal.x, p.goal.y)] {
            let row = map.rows[(32.0 - y - 0.5) as usize].as_bytes();
            assert_eq!(row[(x - 0.5) as usize], b'.', "{}", p.name);
        }
        let same = (p.start.x, p.start.y) == (p.goal.x, p.goal.y);
        assert_eq!(p.scenario(&world).build().is_ok(), !same, "{}", p.name);
    }
}

#[test]
fn the_problem_checker_agrees_with_the_scenario_builder() {
    let (Some(mapf), Some(conv)) = (shared("movingai/mapf"), shared("movingai/converted")) else {
        return;
    };
    let cases = [
        (
            import::parse_movingai_map(&text(&mapf.join("maze-32-32-4.map")), 1.0).unwrap(),
            text(&mapf.join("maze-32-32-4.scen")),
            "maze-32-32-4.map",
        ),
        (
            import::parse_text(&text(&conv.join("room-32-32-4.txt"))).unwrap(),
            text(&conv.join("room-32-32-4.scen.tsv")),
            "room-32-32-4.txt",
        ),
        (
            import::parse_text(&text(&conv.join("maze-32-32-4.txt"))).unwrap(),
            text(&conv.join("maze-32-32-4.scen.tsv")),
            "maze-32-32-4.txt",
        ),
    ];
    for (grid, scen, name) in cases {
        let problems = import::parse_problems(&scen, name, &grid).unwrap();
        let world = import::grid_world(grid);
        let checker = ProblemChecker::new(&world).unwrap();
        let mut rejected = 0;
        for p in &problems {
            let full = p.scenario(&world).build().map(|_| ());
            assert_eq!(
                checker.check(p).is_ok(),
                full.is_ok(),
                "{}: {full:?}",
                p.name
            );
            rejected += usize::from(full.is_err());
        }
        assert!(rejected > 0, "{name}: the comparison should see rejections");
    }
}

#[test]
fn converted_problems_in_metres_land_on_their_text_maps() {
    let Some(dir) = shared("movingai/converted") else {
        return;
    };
    let grid = import::parse_text(&text(&dir.join("room-64-64-8.txt"))).unwrap();
    assert_eq!((size(&grid), grid.cell), ((64, 64), 0.75));
    let tsv = text(&dir.join("room-64-64-8.scen.tsv"));
    let problems = import::parse_problems(&tsv, "room-64-64-8.txt", &grid).unwrap();
    assert_eq!(problems.len(), 100);
    assert_eq!(problems[7].name, "room-64-64-8#7");
    let world = import::grid_world(grid);
    for p in problems.iter().take(10) {
        p.scenario(&world)
            .build()
            .unwrap_or_else(|e| panic!("{}: {e}", p.name));
    }
}

#[test]
fn a_512_by_512_moving_ai_map_imports_and_builds_with_its_scen() {
    let Some(dir) = shared("movingai/maze512") else {
        return;
    };
    let map = import::parse_movingai_map(&text(&dir.join("maze512-1-0.map")), 1.0).unwrap();
    assert_eq!(size(&map), (512, 512));
    let rects = map.rectangles().len();
    assert!(rects < 512 * 512 / 4, "{rects} rectangles: runs must merge");
    let scen = text(&dir.join("maze512-1-0.map.scen"));
    let problems = import::parse_problems(&scen, "maze512-1-0.map", &map).unwrap();
    assert_eq!(problems.len(), 11_960);
    let world = import::grid_world(map);
    problems[0].scenario(&world).build().unwrap();
}

#[test]
fn the_ros_maps_import_at_their_yaml_origin_and_match_their_text_form() {
    let Some(dir) = shared("rosmaps") else {
        return;
    };
    for (folder, yaml, pgm, txt, origin, cells) in [
        (
            "lse_arena",
            "lse_arena.yaml",
            "lse_arena.pgm",
            "lse_arena.txt",
            [0.0, 0.0],
            (80, 60),
        ),
        (
            "turtlebot3_world",
            "map.yaml",
            "map.pgm",
            "map.txt",
            [-10.0, -10.0],
            (384, 384),
        ),
        (
            "willow_garage",
            "willow-full.yaml",
            "willow-full.pgm",
            "willow-full.txt",
            [0.0, 0.0],
            (584, 526),
        ),
    ] {
        let d = dir.join(folder);
        let y = import::parse_ros_yaml(&text(&d.join(yaml))).unwrap();
        assert!(y.image.ends_with(pgm), "{folder}: {}", y.image);
        let bytes = std::fs::read(d.join(pgm)).unwrap();
        let grid = import::parse_ros(&text(&d.join(yaml)), &bytes).unwrap();
        assert_eq!((grid.origin, size(&grid)), (origin, cells), "{folder}");
        let common = import::parse_text(&text(&d.join(txt))).unwrap();
        assert_eq!(
            (grid.cell, &grid.rows),
            (common.cell, &common.rows),
            "{folder}"
        );
        import::grid_world(grid).build().unwrap();
    }
    // lse_arena is a 4 × 3 m arena; two free spots far from its walls.
    let d = dir.join("lse_arena");
    let grid = import::parse_ros(
        &text(&d.join("lse_arena.yaml")),
        &std::fs::read(d.join("lse_arena.pgm")).unwrap(),
    )
    .unwrap();
    let p = Problem::toward_goal("lse".into(), [0.525, 2.575], [3.525, 0.725], 0.25);
    p.scenario(&import::grid_world(grid)).build().unwrap();
}

#[test]
fn each_shared_format_is_recognised_by_its_content() {
    let Some(dir) = shared("") else {
        return;
    };
    use import::Format::*;
    for (rel, format) in [
        ("barn/maps/barn_000.json", Barn),
        ("barn/maps/barn_000.txt", Text),
        ("movingai/mapf/maze-32-32-2.map", MovingAi),
        ("rosmaps/lse_arena/lse_arena.yaml", Ros),
    ] {
        let bytes = std::fs::read(dir.join(rel)).unwrap();
        assert_eq!(import::detect(&bytes).unwrap(), format, "{rel}");
    }
    let pgm = std::fs::read(dir.join("rosmaps/lse_arena/lse_arena.pgm")).unwrap();
    assert!(
        import::detect(&pgm)
            .unwrap_err()
            .to_string()
            .contains("YAML")
    );
}

// --- malformed inputs --------------------------------------------------------

fn text_err(s: &str) -> ImportError {
    import::parse_text(s).unwrap_err()
}

#[test]
fn a_truncated_header_says_what_it_expected() {
    assert!(matches!(
        text_err(""),
        ImportError::TruncatedHeader { line: 1, .. }
    ));
    let e = text_err("3 2\n...\n");
    assert!(matches!(e, ImportError::Header { line: 1, .. }), "{e}");
    assert!(e.to_string().contains("W H cell_m"), "{e}");
    let e = import::parse_movingai_map("type octile\nheight 2\nwidth 2\n", 1.0).unwrap_err();
    assert!(
        matches!(e, ImportError::TruncatedHeader { line: 4, .. }),
        "{e}"
    );
    let e = import::parse_movingai_map("type octile\nheight 2\nmap\n..\n..\n", 1.0).unwrap_err();
    assert!(e.to_string().contains("no `width W` line"), "{e}");
}

#[test]
fn a_row_of_the_wrong_length_names_its_line_and_row() {
    let e = text_err("3 2 0.5\n...\n..\n");
    assert_eq!(
        e,
        ImportError::RowLength {
            line: 3,
            row: 1,
            found: 2,
            expected: 3
        }
    );
    assert_eq!(
        e.to_string(),
        "line 3: row 1 has 2 cells, the header says 3"
    );
    let e = text_err("3 2 0.5\n...\n");
    assert!(
        matches!(
            e,
            ImportError::RowCount {
                found: 1,
                expected: 2,
                ..
            }
        ),
        "{e}"
    );
    let e = text_err("1 1 0.5\n.\n#\n");
    assert!(matches!(e, ImportError::RowCount { line: 3, .. }), "{e}");
}

#[test]
fn an_unknown_cell_character_names_its_line_and_column() {
    let e = text_err("3 1 0.5\n.x.\n");
    assert!(matches!(
        e,
        ImportError::UnknownCell {
            line: 2,
            column: 2,
            found: 'x',
            ..
        }
    ));
    assert!(
        e.to_string()
            .starts_with("line 2, column 2: unknown cell 'x'"),
        "{e}"
    );
    let e =
        import::parse_movingai_map("type octile\nheight 1\nwidth 2\nmap\n.#\n", 1.0).unwrap_err();
    assert!(matches!(
        e,
        ImportError::UnknownCell {
            line: 5,
            column: 2,
            found: '#',
            ..
        }
    ));
}

#[test]
fn absurd_sizes_are_refused_before_anything_is_allocated() {
    let e = text_err("100000 10000 0.1\n");
    assert!(
        matches!(e, ImportError::TooLarge { width: 100000, .. }),
        "{e}"
    );
    // 2048 × 2049 fits per side but not in cells.
    assert!(matches!(
        text_err("2048 2049 0.1\n"),
        ImportError::TooLarge { .. }
    ));
    let e = import::parse_movingai_map(
        "type octile\nheight 1000000000\nwidth 1000000000\nmap\n",
        1.0,
    )
    .unwrap_err();
    assert!(matches!(e, ImportError::TooLarge { line: 3, .. }), "{e}");
    let e = import::parse_pgm(b"P5\n99999999999999999999999 2\n255\n").unwrap_err();
    assert!(matches!(e, ImportError::TooLarge { .. }), "{e}");
    assert!(matches!(text_err("0 3 0.1\n"), ImportError::Header { .. }));
    let e = text_err("2 1 0.0001\n..\n");
    assert!(e.to_string().contains("cell size must be between"), "{e}");
    let e =
        import::parse_movingai_map("type octile\nheight 1\nwidth 1\nmap\n.\n", 50.0).unwrap_err();
    assert!(
        matches!(e, ImportError::BadParameter { name: "cell", .. }),
        "{e}"
    );
}

#[test]
fn bytes_that_are_not_a_pgm_are_refused_by_their_magic() {
    let e = import::parse_pgm(b"\x89PNG\r\n\x1a\n....").unwrap_err();
    assert!(matches!(e, ImportError::BadMagic { .. }), "{e}");
    assert!(e.to_string().contains("P2 (ASCII) or P5 (binary)"), "{e}");
    assert!(matches!(
        import::parse_pgm(b"P6 1 1 255\n\0\0\0"),
        Err(ImportError::BadMagic { .. })
    ));
}

#[test]
fn pgm_maxval_and_raster_problems_are_named() {
    assert_eq!(
        import::parse_pgm(b"P5 1 1 0\n\0"),
        Err(ImportError::BadMaxval { found: 0 })
    );
    assert_eq!(
        import::parse_pgm(b"P5 1 1 70000\n\0\0"),
        Err(ImportError::BadMaxval { found: 70000 })
    );
    assert_eq!(
        import::parse_pgm(b"P5 2 2 255\n\0\0\0"),
        Err(ImportError::TruncatedRaster {
            found: 3,
            expected: 4
        })
    );
    let e = import::parse_pgm(b"P2 2 1 100\n50 200\n").unwrap_err();
    assert!(matches!(
        e,
        ImportError::PixelAboveMaxval {
            row: 0,
            column: 1,
            value: 200,
            ..
        }
    ));
    let e = import::parse_pgm(b"P5 2 1 100\n\x00\xc8").unwrap_err();
    assert!(
        matches!(e, ImportError::PixelAboveMaxval { column: 1, .. }),
        "{e}"
    );
    let e = import::parse_pgm(b"P2 2 x\n").unwrap_err();
    assert!(e.to_string().contains("expected the height"), "{e}");
}

#[test]
fn bad_yaml_names_the_missing_key_or_the_line_and_key_at_fault() {
    let ok = "image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n";
    assert!(import::parse_ros_yaml(ok).is_ok());
    assert_eq!(
        import::parse_ros_yaml("image: m.pgm\norigin: [0, 0, 0]\n"),
        Err(ImportError::MissingKey { key: "resolution" })
    );
    for (yaml, line, key, says) in [
        (
            "image: m.pgm\nresolution: fast\norigin: [0, 0, 0]\n",
            2,
            "resolution",
            "expected a number",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n",
            3,
            "origin",
            "three numbers",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 1.2]\n",
            3,
            "origin",
            "rotated",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n",
            4,
            "negate",
            "0 or 1",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 1.5\n",
            4,
            "free_thresh",
            "between 0 and 1",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: raw\n",
            4,
            "mode",
            "trinary",
        ),
    ] {
        match import::parse_ros_yaml(yaml) {
            Err(e @ ImportError::BadValue { .. }) => {
                let s = e.to_string();
                assert!(
                    s.starts_with(&format!("YAML line {line}, `{key}`: ")),
                    "{s}"
                );
                assert!(s.contains(says), "{s}");
            }
            other => panic!("{yaml:?}: {other:?}"),
        }
    }
    let e = import::parse_ros_yaml("origin:\n  - 0\n  - 0\n").unwrap_err();
    assert!(matches!(e, ImportError::YamlSyntax { line: 1, .. }), "{e}");
    assert!(e.to_string().contains("[x, y, yaw]"), "{e}");
    let e = import::parse_ros_yaml("image: m.pgm\n  resolution: 0.05\n").unwrap_err();
    assert!(matches!(e, ImportError::YamlSyntax { line: 2, .. }), "{e}");
    let e = import::parse_ros_yaml("image m.pgm\n").unwrap_err();
    assert!(matches!(e, ImportError::YamlSyntax { line: 1, .. }), "{e}");
}

#[test]
fn a_scen_row_naming_another_map_or_cells_off_the_map_is_refused() {
    let grid = import::parse_text("4 3 1\n....\n....\n....\n").unwrap();
    let scen = |row: &str| format!("version 1\n{row}\n");
    let e = import::parse_movingai_scen(
        &scen("0\tother.map\t4\t3\t0\t0\t1\t1\t1.4"),
        Some("m.map"),
        &grid,
    )
    .unwrap_err();
    assert!(matches!(e, ImportError::WrongMap { line: 2, .. }), "{e}");
    assert!(e.to_string().contains("other.map"), "{e}");
    let e = import::parse_movingai_scen(
        &scen("0\tm.map\t4\t4\t0\t0\t1\t1\t1.4"),
        Some("m.map"),
        &grid,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("a 4×4 map, but the map is 4×3"),
        "{e}"
    );
    let e =
        import::parse_movingai_scen(&scen("0\tm.map\t4\t3\t0\t0\t4\t1\t4"), Some("m.map"), &grid)
            .unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 2: the goal (4, 1) lies outside the map (4 × 3 cells)"
    );
    let e = import::parse_movingai_scen(&scen("0\tm.map\t4\t3\tx\t0\t1\t1\t1"), None, &grid)
        .unwrap_err();
    assert!(
        matches!(e, ImportError::BadField { line: 2, ref field, .. } if field == "start_x"),
        "{e}"
    );
    let e =
        import::parse_movingai_scen("0\tm.map\t4\t3\t0\t0\t1\t1\t1\n", None, &grid).unwrap_err();
    assert!(e.to_string().contains("expected `version 1`"), "{e}");
    let tsv = "bucket\tstart_x_m\tstart_y_m\tgoal_x_m\tgoal_y_m\n0\t0.5\t0.5\t9.5\t0.5\n";
    let e = import::parse_converted_scen(tsv, "m.txt", &grid).unwrap_err();
    assert!(
        matches!(
            e,
            ImportError::OutOfBounds {
                which: "goal",
                unit: "m",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn a_barn_json_with_a_missing_field_names_it() {
    let e = import::parse_barn(r#"{"world": 3, "resolution_m": 0.5}"#, "1 1 0.5\n.\n").unwrap_err();
    assert!(matches!(e, ImportError::Json { .. }), "{e}");
    assert!(e.to_string().contains("grid_width"), "{e}");
    let e = import::parse_barn("not json", "1 1 0.5\n.\n").unwrap_err();
    assert!(matches!(e, ImportError::Json { .. }), "{e}");
}

// --- the CLI -----------------------------------------------------------------

fn culdesac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_culdesac"))
        .args(args)
        .output()
        .expect("run culdesac")
}

fn ok_stdout(out: &Output) -> String {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

#[test]
fn an_imported_text_map_with_a_start_and_goal_runs_to_an_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("room.txt");
    let mut rows = vec!["#".repeat(12)];
    rows.extend((0..6).map(|_| format!("#{}#", ".".repeat(10))));
    rows.push("#".repeat(12));
    std::fs::write(&map, format!("12 8 0.5\n{}\n", rows.join("\n"))).unwrap();
    let m = map.to_str().unwrap();
    let json = ok_stdout(&culdesac(&[
        "import",
        m,
        "--start",
        "1.25,1.25",
        "--goal",
        "4.75,2.75",
    ]));
    let spec: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(spec["name"], "room");
    assert_eq!(spec["goal_tolerance"], 0.25);
    let scenario = dir.path().join("room.json");
    std::fs::write(&scenario, json).unwrap();
    let run = ok_stdout(&culdesac(&["run", scenario.to_str().unwrap()]));
    let v: serde_json::Value = serde_json::from_str(&run).unwrap();
    // An empty walled room: the navigator drives straight to the goal.
    assert_eq!(v["outcome"], "reached_goal", "{v}");
    assert_eq!(v["metrics"]["virtual_episodes"], 0, "{v}");
    // A bare map without a problem explains the choices.
    let out = culdesac(&["import", m]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--start") && err.contains("--world-only"),
        "{err}"
    );
    let world: serde_json::Value =
        serde_json::from_str(&ok_stdout(&culdesac(&["import", m, "--world-only"]))).unwrap();
    assert_eq!(world["grid"]["rows"].as_array().unwrap().len(), 8);
}

#[test]
fn a_malformed_map_fails_with_its_path_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("bad.txt");
    std::fs::write(&map, "3 2 0.5\n...\n.x.\n").unwrap();
    let out = culdesac(&["import", map.to_str().unwrap(), "--world-only"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt") && err.contains("line 3, column 2"),
        "{err}"
    );
}

#[test]
fn a_barn_import_runs_and_a_scen_import_prints_an_array() {
    let (Some(barn), Some(mapf)) = (shared("barn/maps"), shared("movingai/mapf")) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let json = ok_stdout(&culdesac(&[
        "import",
        barn.join("barn_000.json").to_str().unwrap(),
    ]));
    let scenario = dir.path().join("barn.json");
    std::fs::write(&scenario, json).unwrap();
    let run = ok_stdout(&culdesac(&[
        "run",
        scenario.to_str().unwrap(),
        "--max-steps",
        "2000",
    ]));
    let v: serde_json::Value = serde_json::from_str(&run).unwrap();
    assert_eq!(v["scenario"], "barn_000");
    // barn_000 is one of the worlds the navigator solves (docs/MAPS.md),
    // in 1340 steps: well within the 2000 given.
    assert_eq!(v["outcome"], "reached_goal", "{v}");
    let out = culdesac(&[
        "import",
        mapf.join("maze-32-32-4.map").to_str().unwrap(),
        "--scen",
        mapf.join("maze-32-32-4.scen").to_str().unwrap(),
    ]);
    let all: Vec<serde_json::Value> = serde_json::from_str(&ok_stdout(&out)).unwrap();
    assert_eq!(all.len(), 199);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("skipped 1") && err.contains("maze-32-32-4#2"),
        "{err}"
    );
}

// --- timing (cargo test --release --test import -- --ignored --nocapture) ----

#[test]
#[ignore = "a measurement, not a check: run with --ignored --nocapture in release"]
fn importing_and_building_a_512_by_512_map_is_timed() {
    let Some(dir) = shared("movingai/maze512") else {
        return;
    };
    let map = text(&dir.join("maze512-1-0.map"));
    let scen = text(&dir.join("maze512-1-0.map.scen"));
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let grid = import::parse_movingai_map(&map, 1.0).unwrap();
        let parsed = t.elapsed();
        let problems = import::parse_problems(&scen, "maze512-1-0.map", &grid).unwrap();
        let world = import::grid_world(grid);
        let scenario = problems[0].scenario(&world).build().unwrap();
        println!(
            "maze512-1-0: parse {parsed:?}, parse + scen + ScenarioSpec::build {:?} ({} primitives)",
            t.elapsed(),
            scenario.world.len()
        );
    }
}
