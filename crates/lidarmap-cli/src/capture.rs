//! `lidarmap capture URL -n 40 -o l1.csv`: scans from a live SCIP 2.0 sensor, as CSV: their
//! per-beam median (the default, as `register` fuses a multi-scan file) or all of them.
//!
//! Progress goes to stderr (only when it is a terminal). Ctrl-C makes the session send QT, so
//! the laser stops, and ends the command with an error. The output is written atomically once
//! every scan has arrived: on any error nothing is written.

use crate::common::outln;
use anyhow::{anyhow, Context};
use indicatif::{ProgressBar, ProgressStyle};
use lidarmap::capture::{capture, Acquire, Capture, CaptureParams, SensorUrl};
use lidarmap::io::{to_csv_string, write_atomic, write_csv_scans, StampedScan};
use lidarmap::scan::fuse_median;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Arguments of `lidarmap capture`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sensor: tcp://HOST[:PORT] (a UTM-30LX-EW out of the box: tcp://192.168.0.10:10940)
    /// or serial://DEVICE (a USB sensor: serial:///dev/ttyACM0).
    pub sensor: String,
    /// Scans to take.
    #[arg(short = 'n', long = "scans", default_value_t = 40)]
    pub scans: usize,
    /// Output CSV.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// How the scans become one: the per-beam median of valid returns.
    #[arg(long, value_enum, default_value_t = Fuse::Median)]
    pub fuse: Fuse,
    /// Write every scan instead (a `stamp` column: seconds since the first scan).
    #[arg(long, conflicts_with = "fuse")]
    pub all: bool,
    /// md: one command streams every scan; gd: one command per scan.
    #[arg(long, value_enum, default_value_t = AcquireArg::Md)]
    pub acquire: AcquireArg,
    /// Longest wait to connect, to send a command and for each line of a reply [ms].
    #[arg(long, value_name = "MS", default_value_t = CaptureParams::default().timeout_ms)]
    pub timeout_ms: u64,
}

/// How the scans become one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Fuse {
    /// The per-beam median of valid returns; beams returning in fewer than half are dropped.
    Median,
}

/// `--acquire`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AcquireArg {
    /// MD: continuous, no scan missed.
    Md,
    /// GD: the latest scan, one request each.
    Gd,
}

/// Captures, then writes the fused scan or all scans.
pub fn run(args: Args) -> anyhow::Result<()> {
    let url: SensorUrl = args.sensor.parse().map_err(|e: String| anyhow!(e))?;
    let params = CaptureParams {
        scans: args.scans,
        acquire: match args.acquire {
            AcquireArg::Md => Acquire::Md,
            AcquireArg::Gd => Acquire::Gd,
        },
        timeout_ms: args.timeout_ms,
    };
    params.validate()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    let bar = ProgressBar::new(args.scans as u64).with_message(url.to_string());
    if let Ok(style) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} scans {elapsed}") {
        bar.set_style(style);
    }
    let result = capture(&url, &params, stop, &mut |n| bar.set_position(n as u64));
    bar.finish_and_clear();
    let captured = result?;
    let (text, summary) = if args.all {
        all_scans(&captured)
    } else {
        fused(&captured)?
    };
    let header = header(&url, &params, &captured);
    write_atomic(&args.output, format!("{header}{text}").as_bytes())
        .with_context(|| format!("writing {}", args.output.display()))?;
    outln!("{}: {summary}", args.output.display());
    Ok(())
}

/// The comment lines that say where the scans came from.
fn header(url: &SensorUrl, params: &CaptureParams, c: &Capture) -> String {
    let (id, p) = (&c.identity, &c.parameters);
    format!(
        "# lidarmap capture {url} -n {} ({})\n\
         # VV: {} / {} / serial {} / firmware {} / {}\n\
         # PP: {}: DMIN {} mm, DMAX {} mm, ARES {}, AMIN {}, AMAX {}, AFRT {}, SCAN {} rpm\n",
        params.scans,
        match params.acquire {
            Acquire::Md => "MD",
            Acquire::Gd => "GD",
        },
        id.vendor,
        id.product,
        id.serial,
        id.firmware,
        id.protocol,
        p.model,
        p.dmin_mm,
        p.dmax_mm,
        p.ares,
        p.amin,
        p.amax,
        p.afrt,
        p.scan_rpm
    )
}

/// The per-beam median as CSV, and the summary line.
fn fused(c: &Capture) -> anyhow::Result<(String, String)> {
    let scans: Vec<_> = c.scans.iter().map(|s| s.scan.clone()).collect();
    let (scan, report) = fuse_median(&scans).context("fusing the scans")?;
    let text = format!(
        "# per-beam median of {} scans: {} beams with a return, {} of them at the farthest surface seen in a quarter of the scans (returns varied: people passing), {} dropped (returned in fewer than half), {} unstable (returns varied, no surface seen that often)\n{}",
        report.scans,
        report.valid_beams,
        report.background_beams,
        report.dropped_beams,
        report.unstable_beams,
        to_csv_string(&scan)
    );
    let summary = format!(
        "median of {} scans from {}: {} beams, {} returns ({} at the farthest surface), {} dropped, {} unstable",
        report.scans,
        c.identity.product,
        scan.len(),
        report.valid_beams,
        report.background_beams,
        report.dropped_beams,
        report.unstable_beams
    );
    Ok((text, summary))
}

/// Every scan as CSV with a stamp column, and the summary line.
fn all_scans(c: &Capture) -> (String, String) {
    let stamps = c.stamps_s();
    let stamped: Vec<StampedScan> = stamps
        .iter()
        .zip(&c.scans)
        .map(|(&t, s)| StampedScan {
            scan: s.scan.clone(),
            stamp_s: Some(t),
        })
        .collect();
    let mut buf = Vec::new();
    write_csv_scans(&stamped, &mut buf).expect("writing into a Vec cannot fail");
    let summary = format!(
        "{} scans from {} over {:.3} s, {} beams each",
        c.scans.len(),
        c.identity.product,
        stamps.last().copied().unwrap_or_default(),
        c.scans.first().map_or(0, |s| s.scan.len())
    );
    (String::from_utf8_lossy(&buf).into_owned(), summary)
}
