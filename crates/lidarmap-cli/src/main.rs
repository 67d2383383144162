//! `lidarmap`: global registration of fixed 2D LIDAR scans with no initial guess.
//!
//! One file per subcommand, each a thin call into the library with a `pub fn run(args)`.
//! Every error ends the process with one line on stderr, `lidarmap: <what>: <why>`, nothing on
//! stdout and exit status 2; clap's usage errors keep clap's own message and status (2).

mod bench;
mod capture;
mod common;
mod config;
mod convert;
mod demo;
mod emulate;
mod features;
mod inspect;
mod map;
mod register;
mod simulate;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Exit status for bad input: an unreadable file, a parse error, a bad configuration.
const EXIT_BAD_INPUT: u8 = 2;

/// Global registration of fixed 2D LIDAR scans with no initial guess.
#[derive(Debug, Parser)]
#[command(name = "lidarmap", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Map a bundled simulated site (8 sensors on a 204 m² floor) and compare with the truth.
    Demo(demo::Args),
    /// Place every sensor of a site file in one frame and write the map and the extrinsics.
    Map(map::Args),
    /// Find sensor B's pose in sensor A's frame from one scan of each.
    Register(Box<register::Args>),
    /// Draw one scan's groups, segments and edge points as SVG.
    Features(features::Args),
    /// Print the default configuration or check a configuration file.
    Config(config::Args),
    /// Reports: registration accuracy (simulated, real CARMEN pairs) and map building by site size.
    Bench(bench::Args),
    /// Simulate a scan of a bundled world from one of its sensors (CSV).
    Simulate(simulate::Args),
    /// Capture scans from a live SCIP 2.0 sensor (Hokuyo UTM-30LX-EW over TCP, or serial/USB).
    Capture(capture::Args),
    /// Serve simulated scans as a SCIP 2.0 sensor on a loopback port, for trying `capture`.
    Emulate(emulate::Args),
    /// List what a scan file or recording holds: topics, scans, beams, FOV, rate.
    Inspect(inspect::Args),
    /// Convert a scan file or recording (ROS bag, MCAP, .db3, …) to our CSV.
    Convert(convert::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => demo::run(args),
        Command::Map(args) => map::run(args),
        Command::Register(args) => register::run(*args),
        Command::Features(args) => features::run(args),
        Command::Config(args) => config::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Capture(args) => capture::run(args),
        Command::Emulate(args) => emulate::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Convert(args) => convert::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // `lidarmap … | head`: the reader has what it wanted.
        Err(e) if common::StdoutFailed::reader_gone(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lidarmap: {}", common::one_line(&e));
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
