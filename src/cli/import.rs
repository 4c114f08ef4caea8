//! `culdesac import`: a benchmark map (and its problems) as scenario JSON.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use culdesac::import::{self, Format, Problem, ProblemChecker};
use culdesac::world::WorldSpec;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const AFTER_HELP: &str = "\
Output (stdout, JSON):
  a BARN file, or a map with --start/--goal   one scenario
  a map with --scen                           an array of scenarios
  a map with --world-only                     the world alone ({\"obstacles\": [], \"grid\": ...})
Every scenario printed builds: it is valid for `culdesac run` and as the service's scenario.
A --scen row that does not build (say, start = goal) is skipped and reported on stderr.
A bare map has no problem: give --start and --goal, --scen, or --world-only.

Formats: text (below), movingai (.map, --cell metres per cell, default 1), ros (the
map_server YAML; its PGM is read from beside it), barn (barn_NNN.json; barn_NNN.txt is
read from beside it). Without --format the format is detected from the content.

The text form: a first line `W H cell_m` (width and height in cells, cell side in
metres), then H rows of W cells, the top row first (the first row is the map's top
edge, y = H × cell_m; the lower-left corner is at 0,0): `.` free, `#` occupied,
`?` unknown (imported as occupied; kept as unknown in a --known map). An 8 × 5 example
(examples/maps/room.txt is a 16 × 10 room in the same form):
  8 5 0.5
  ########
  #......#
  #..##..#
  #......#
  ########
A start or goal outside the map is refused.
Problems from cells start at the cell centre facing the goal, tolerance max(0.25, cell/2).";

#[derive(Debug, Args)]
#[command(
    after_help = "A bare map needs --start and --goal, --scen or --world-only; see --help.",
    after_long_help = AFTER_HELP
)]
pub struct ImportArgs {
    /// Map file: text, Moving AI .map, ROS map_server .yaml or BARN barn_NNN.json.
    file: PathBuf,
    /// Problems on the map: a Moving AI .scen or a converted .scen.tsv (prints an array).
    #[arg(long, conflicts_with_all = ["start", "world_only"])]
    scen: Option<PathBuf>,
    /// Import only the first N problems of --scen.
    #[arg(long, requires = "scen")]
    limit: Option<usize>,
    /// Metres per cell of a Moving AI map (default 1).
    #[arg(long)]
    cell: Option<f64>,
    /// The map's format; detected from the content when omitted.
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Start `x,y` or `x,y,theta` (metres, radians; without theta, facing the goal).
    #[arg(
        long,
        requires = "goal",
        allow_hyphen_values = true,
        conflicts_with = "world_only"
    )]
    start: Option<String>,
    /// Goal `x,y` (metres).
    #[arg(long, requires = "start", allow_hyphen_values = true)]
    goal: Option<String>,
    /// Print the world alone, with no start or goal.
    #[arg(long)]
    world_only: bool,
    /// A second map, what a global planner is told (the scenarios' `known_world`; the
    /// first map stays the truth). Any format; its `?` / unknown cells stay unknown.
    #[arg(long, conflicts_with = "world_only")]
    known: Option<PathBuf>,
    /// The known map's format; detected from the content when omitted.
    #[arg(long, value_enum, requires = "known")]
    known_format: Option<FormatArg>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum FormatArg {
    Text,
    Movingai,
    Ros,
    Barn,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Format {
        match f {
            FormatArg::Text => Format::Text,
            FormatArg::Movingai => Format::MovingAi,
            FormatArg::Ros => Format::Ros,
            FormatArg::Barn => Format::Barn,
        }
    }
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

fn read_text(path: &Path) -> Result<String> {
    String::from_utf8(read(path)?).with_context(|| format!("{} is not UTF-8 text", path.display()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Reads the map (and the files it names) into a world and its own problems.
fn load(args: &ImportArgs) -> Result<(Format, WorldSpec, Vec<Problem>)> {
    load_map(&args.file, args.format, args.cell, false)
}

/// Reads one map; `known` keeps its unknown cells as `?` (a known map).
fn load_map(
    path: &Path,
    format_arg: Option<FormatArg>,
    cell: Option<f64>,
    known: bool,
) -> Result<(Format, WorldSpec, Vec<Problem>)> {
    let bytes = read(path)?;
    let format = match format_arg {
        Some(f) => f.into(),
        None => import::detect(&bytes).with_context(|| format!("{}", path.display()))?,
    };
    if cell.is_some() && format != Format::MovingAi {
        bail!(
            "--cell applies to Moving AI maps only: a {} map states its own cell size",
            format.as_str()
        );
    }
    let text = || {
        String::from_utf8(bytes.clone())
            .with_context(|| format!("{} is not UTF-8 text", path.display()))
    };
    // Say how the format was chosen: a JSON file that is not a BARN problem
    // should not read as "not a valid BARN map" with no hint why BARN.
    let how = if format_arg.is_some() {
        String::new()
    } else {
        format!(
            " (its format was detected from the content as {}; give --format to choose another)",
            format.as_str()
        )
    };
    let bad = || {
        format!(
            "{} is not a valid {} map{how}",
            path.display(),
            format.as_str()
        )
    };
    let (world, problems) = match format {
        Format::Text => {
            let parse = if known {
                import::parse_text_known
            } else {
                import::parse_text
            };
            (
                import::grid_world(parse(&text()?).with_context(bad)?),
                vec![],
            )
        }
        Format::MovingAi => {
            let grid =
                import::parse_movingai_map(&text()?, cell.unwrap_or(1.0)).with_context(bad)?;
            (import::grid_world(grid), vec![])
        }
        Format::Ros => {
            let yaml = import::parse_ros_yaml(&text()?).with_context(bad)?;
            let image = path.parent().unwrap_or(Path::new("")).join(&yaml.image);
            let pgm = import::parse_pgm(&read(&image)?)
                .with_context(|| format!("{} is not a valid PGM image", image.display()))?;
            let grid = if known {
                import::ros_grid_known(&yaml, &pgm)
            } else {
                import::ros_grid(&yaml, &pgm)
            };
            (import::grid_world(grid), vec![])
        }
        Format::Barn => {
            let map = path.with_extension("txt");
            let imported = import::parse_barn(
                &text()?,
                &read_text(&map).with_context(|| {
                    format!(
                        "a BARN problem is read with the {} beside it{how}",
                        map.display()
                    )
                })?,
            )
            .with_context(|| {
                format!(
                    "{} with {} is not a valid BARN problem{how}",
                    path.display(),
                    map.display()
                )
            })?;
            (imported.world, imported.problems)
        }
    };
    Ok((format, world, problems))
}

/// `x,y` or (with `theta`) `x,y,theta`.
fn numbers(s: &str, what: &str, theta: bool) -> Result<Vec<f64>> {
    let expected = if theta { "x,y or x,y,theta" } else { "x,y" };
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 2 || (theta && v.len() == 3))
        .with_context(|| format!("{what} {s:?}: expected {expected} (numbers)"))?;
    Ok(v)
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    Ok(())
}

pub fn import(args: ImportArgs) -> Result<ExitCode> {
    let (format, world, own) = load(&args)?;
    let known = match &args.known {
        None => None,
        Some(path) => {
            let (_, known, _) = load_map(path, args.known_format, args.cell, true)?;
            known
                .build_optimistic()
                .with_context(|| format!("the known map {} is invalid", path.display()))?;
            Some(known)
        }
    };
    let grid = world
        .grid
        .as_ref()
        .context("an imported world has a grid")?;
    if args.world_only {
        world.build().context("the imported world is invalid")?;
        print_json(&world)?;
        return Ok(ExitCode::SUCCESS);
    }
    if format == Format::Barn && (args.scen.is_some() || args.start.is_some()) {
        bail!("a BARN file brings its own problem: --scen and --start do not apply");
    }
    if let Some(scen) = &args.scen {
        let mut problems = import::parse_problems(&read_text(scen)?, &file_name(&args.file), grid)
            .with_context(|| {
                format!(
                    "{} is not a valid problem file for {}",
                    scen.display(),
                    args.file.display()
                )
            })?;
        if let Some(n) = args.limit {
            problems.truncate(n);
        }
        return print_scenarios(&world, known.as_ref(), &problems);
    }
    let problem = if let (Some(start), Some(goal)) = (&args.start, &args.goal) {
        let s = numbers(start, "--start", true)?;
        let g = numbers(goal, "--goal", false)?;
        let name = import::stem(&file_name(&args.file)).to_string();
        let mut p = Problem::toward_goal(
            name,
            [s[0], s[1]],
            [g[0], g[1]],
            import::default_goal_tolerance(grid.cell),
        );
        if let Some(&theta) = s.get(2) {
            p.start.theta = theta;
        }
        p
    } else if let Some(p) = own.into_iter().next() {
        p
    } else {
        bail!(
            "{} is a map without a problem: give --start x,y[,theta] and --goal x,y, a problem file with --scen, or --world-only",
            args.file.display()
        );
    };
    ProblemChecker::new(&world)
        .context("the imported world is invalid")?
        .check(&problem)
        .with_context(|| format!("the imported scenario {} is invalid", problem.name))?;
    let mut scenario = problem.scenario(&world);
    scenario.known_world = known;
    print_json(&scenario)?;
    Ok(ExitCode::SUCCESS)
}

/// Prints the problems that build as a JSON array, one scenario at a time
/// (each carries the whole grid); reports the others on stderr.
fn print_scenarios(
    world: &WorldSpec,
    known: Option<&WorldSpec>,
    problems: &[Problem],
) -> Result<ExitCode> {
    if problems.is_empty() {
        bail!("the problem file holds no problem");
    }
    let checker = ProblemChecker::new(world).context("the imported world is invalid")?;
    let checked: Vec<Result<(), String>> = problems
        .par_iter()
        .map(|p| {
            checker
                .check(p)
                .map_err(|e| e.to_string().replace('\n', "; "))
        })
        .collect();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let (mut kept, mut skipped) = (0usize, Vec::new());
    out.write_all(b"[")?;
    for (p, ok) in problems.iter().zip(checked) {
        match ok {
            Ok(()) => {
                out.write_all(if kept == 0 { b"\n" } else { b",\n" })?;
                let mut scenario = p.scenario(world);
                scenario.known_world = known.cloned();
                serde_json::to_writer_pretty(&mut out, &scenario)?;
                kept += 1;
            }
            Err(e) => skipped.push(format!("{}: {e}", p.name)),
        }
    }
    out.write_all(b"\n]\n")?;
    out.flush()?;
    if !skipped.is_empty() {
        eprintln!(
            "culdesac: imported {kept} of {} problems; skipped {} that do not build:",
            problems.len(),
            skipped.len()
        );
        for s in skipped.iter().take(10) {
            eprintln!("  {s}");
        }
        if skipped.len() > 10 {
            eprintln!("  … and {} more", skipped.len() - 10);
        }
    }
    if kept == 0 {
        bail!("no problem of the file builds");
    }
    Ok(ExitCode::SUCCESS)
}
