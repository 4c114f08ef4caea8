//! The `culdesac` command line: argument parsing with clap, then a validated
//! configuration handed to the core (`run`, `tune`) or the service (`serve`).

mod import;
mod run;
mod tune;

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
    /// Import a benchmark map (text, Moving AI, ROS, BARN) as scenario JSON on stdout.
    Import(import::ImportArgs),
}

/// Parses the arguments and runs the command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Tune(args) => tune::tune(args),
        Command::Import(args) => import::import(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("culdesac: {e:#}");
            ExitCode::from(2)
        }
    }
}
