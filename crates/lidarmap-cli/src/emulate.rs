//! `lidarmap emulate`: a SCIP 2.0 sensor on a loopback port, a UTM-30LX-EW serving simulated
//! scans of a bundled world, to try `lidarmap capture` without hardware. It runs until Ctrl-C
//! (or for `--seconds`), and listens on 127.0.0.1 only.

use crate::common::outln;
use anyhow::{anyhow, Context};
use lidarmap::capture::emulator::{Emulator, EmulatorConfig};
use lidarmap::sim::WorldKind;
use std::io::Write;
use std::time::Duration;

/// Arguments of `lidarmap emulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// World: room, l-corridor, corridor, office or floor.
    #[arg(long, default_value = "office")]
    pub world: WorldKind,
    /// Which of the world's sensors (0-based).
    #[arg(long, default_value_t = 0)]
    pub sensor: usize,
    /// Distinct scans served, in turn.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Walking people, at new places in every scan.
    #[arg(long, default_value_t = 0)]
    pub people: usize,
    /// Seed of the noise, dropouts and people.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// TCP port on 127.0.0.1 (0: a free one).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Stop after this long [s] instead of at Ctrl-C.
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
}

/// Serves until Ctrl-C or `--seconds`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config =
        EmulatorConfig::simulated(args.world, args.sensor, args.frames, args.people, args.seed)
            .map_err(|e| anyhow!(e))?;
    let emulator = Emulator::start_on(config, args.port)
        .with_context(|| format!("starting the emulator on 127.0.0.1:{}", args.port))?;
    let (tx, rx) = std::sync::mpsc::channel();
    ctrlc::set_handler(move || {
        let _ = tx.send(());
    })
    .context("installing the Ctrl-C handler")?;
    outln!(
        "{}: SCIP 2.0 emulator of a UTM-30LX-EW ({}, sensor {}, {} frames, {} people); Ctrl-C stops it",
        emulator.url(),
        args.world,
        args.sensor,
        args.frames,
        args.people
    );
    std::io::stdout()
        .flush()
        .map_err(crate::common::StdoutFailed)?;
    match args.seconds {
        Some(s) if s.is_finite() && s >= 0.0 => {
            let _ = rx.recv_timeout(Duration::from_secs_f64(s.min(1e6)));
        }
        Some(s) => anyhow::bail!("--seconds {s} is not a non-negative number"),
        None => {
            let _ = rx.recv();
        }
    }
    drop(emulator);
    Ok(())
}
