//! The `culdesac` command line: argument parsing with clap, then a validated
//! configuration handed to the core (`run`, `tune`) or the service (`serve`).

mod compare;
mod export;
mod healthcheck;
mod import;
mod keys;
mod openapi;
mod run;
mod serve;
mod tune;
mod worker;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// culdesac: a Pioneer P3-DX escaping concave traps with the genetic-fuzzy navigator.
#[derive(Debug, Parser)]
#[command(name = "culdesac", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one episode and print `{"outcome": ..., "metrics": {...}}` on stdout.
    Run(run::RunArgs),
    /// Tune the navigator's parameters with the GA and write a controller file.
    Tune(tune::TuneArgs),
    /// Run controllers × scenarios × seeds; print one JSON row per controller × scenario
    /// (`--markdown` writes the table, `--svg` the trajectory grid).
    Compare(compare::CompareArgs),
    /// Print a built-in scenario (a paper world or `trap-N`) as JSON, ready to edit and `run`.
    Scenario {
        /// open, corner, u, loop, recursive-u, snail, dead-end, convex-concave, long-wall, or trap-N.
        name: String,
    },
    /// Serve the HTTP API (see /docs and /openapi.json once running).
    Serve(serve::ServeArgs),
    /// Run job workers only, no HTTP API, on a database shared with `serve` processes.
    Worker(worker::WorkerArgs),
    /// Print the OpenAPI document the server serves at /openapi.json.
    Openapi,
    /// Exit 0 if a running server answers 200 on its readiness URL.
    Healthcheck(healthcheck::HealthcheckArgs),
    /// Import a benchmark map (text, Moving AI, ROS, BARN) as scenario JSON on stdout.
    Import(import::ImportArgs),
    /// Manage API keys: create (prints the token once), list, revoke.
    Keys(keys::KeysArgs),
    /// Write a controller's fuzzy rule base as a fuzzylite FLL file.
    Export(export::ExportArgs),
}

/// Parses the arguments and runs the command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Tune(args) => tune::tune(args),
        Command::Compare(args) => compare::run(args),
        Command::Scenario { name } => run::load_scenario(None, Some(&name)).and_then(|spec| {
            print_line(&serde_json::to_string_pretty(&spec)?)?;
            Ok(ExitCode::SUCCESS)
        }),
        Command::Serve(args) => serve::serve(args),
        Command::Worker(args) => worker::worker(args),
        Command::Openapi => openapi::openapi(),
        Command::Healthcheck(args) => healthcheck::healthcheck(args),
        Command::Import(args) => import::import(args),
        Command::Keys(args) => keys::keys(args),
        Command::Export(args) => export::export(args),
    };
    match result {
        Ok(code) => code,
        // The reader went away (`culdesac openapi | head -c 100`): stop
        // quietly, as Unix tools do, instead of reporting the closed pipe.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("culdesac: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Writes `text` and a newline to stdout. Unlike `println!`, which panics
/// when stdout is a closed pipe, this returns the error, and [`main`] ends
/// quietly on it.
pub(crate) fn print_line(text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}")?;
    out.flush()
}

/// Whether `error` comes from writing to a pipe whose reader has gone.
fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
