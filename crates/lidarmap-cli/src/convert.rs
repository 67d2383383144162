//! `lidarmap convert IN OUT.csv`: any scan file or recording as our CSV, written atomically.
//!
//! By default every scan (of the laser topic, for a bag) is written, one `stamp` group each;
//! `--index N` writes one scan, `--all-fused` the per-beam median of all of them (what
//! `register` reads from the file), `--window START:END` only the scans of a time window (fused
//! with `--all-fused`).

use crate::common::{outln, parse_window, read_options};
use anyhow::Context;
use lidarmap::io::{
    read_scan, read_scans, to_csv_string, write_atomic, write_atomic_with, write_csv_scans,
    ScanSelect,
};
use std::path::PathBuf;

/// Arguments of `lidarmap convert`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scan file or recording (any format `register` reads).
    pub input: PathBuf,
    /// Where to write the CSV.
    pub output: PathBuf,
    /// The bag topic to read [default: the bag's only laser scan topic].
    #[arg(long, value_name = "T")]
    pub topic: Option<String>,
    /// Write only this scan (0-based, in file order).
    #[arg(long, value_name = "N", conflicts_with_all = ["all_fused", "window"])]
    pub index: Option<usize>,
    /// Write one scan: the per-beam median of all scans (of the window, if given).
    #[arg(long)]
    pub all_fused: bool,
    /// Only the scans stamped START to END seconds after the first, e.g. 0:5.
    #[arg(long, value_name = "START:END", value_parser = parse_window)]
    pub window: Option<ScanSelect>,
}

/// Reads the scans asked for, writes them and prints one summary line.
pub fn run(args: Args) -> anyhow::Result<()> {
    let select = args
        .window
        .or((args.all_fused || args.index.is_none()).then_some(ScanSelect::All));
    let opts = read_options(args.topic, args.index, select);
    let what = if args.all_fused || args.index.is_some() {
        let scan = read_scan(&args.input, &opts).context("reading the scans")?;
        write_atomic(&args.output, to_csv_string(&scan).as_bytes()).context("writing the CSV")?;
        format!("1 scan of {} beams", scan.len())
    } else {
        let scans = read_scans(&args.input, &opts).context("reading the scans")?;
        write_atomic_with(&args.output, |mut w| write_csv_scans(&scans, &mut w))
            .context("writing the CSV")?;
        let s = if scans.len() == 1 { "" } else { "s" };
        format!("{} scan{s}", scans.len())
    };
    outln!(
        "{} → {}: {what}",
        args.input.display(),
        args.output.display()
    );
    Ok(())
}
