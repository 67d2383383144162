//! `lidarmap map site.toml -o out/`: every sensor of a site placed in one frame, and the outputs.

use crate::common::{init_threads, out};
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lidarmap::map::{build_map, load_site, write_outputs, MapResult, PairUse, OUTPUT_FILES};
use lidarmap::register::Status;
use std::fmt::Write as _;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `lidarmap map`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The site file (TOML): sensors, scans, mountings, optional tree and parameters.
    pub site: PathBuf,
    #[command(flatten)]
    pub run: RunArgs,
}

/// What `map` and `demo` share: where the outputs go and how the work runs.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Output folder (created if missing; files in it are replaced atomically).
    #[arg(short, long, value_name = "DIR", default_value = "out")]
    pub output: PathBuf,
    /// Worker threads [default: all cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<NonZeroUsize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Reads the site and its scans, builds the map, writes the outputs and prints a summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let run = &args.run;
    init_threads(run.threads)?;
    let site = load_site(&args.site)?;
    let scans = site.read_scans().context("reading the scans")?;
    let started = Instant::now();
    let result = with_progress(run.quiet, |progress| {
        build_map(&site, &scans, &site.params, progress)
    })
    .context("building the map")?;
    let time_s = started.elapsed().as_secs_f64();
    write_outputs(&run.output, &result, &site.params)
        .with_context(|| format!("writing {}", run.output.display()))?;
    out!("{}", summary(&result, time_s, None));
    out!("{}", written(&run.output));
    Ok(())
}

/// Runs `job` with a pairs progress bar on stderr (hidden when stderr is not a terminal or
/// `quiet`).
pub fn with_progress<T>(quiet: bool, job: impl FnOnce(&(dyn Fn(usize, usize) + Sync)) -> T) -> T {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} pairs, {elapsed} ({eta} left)",
        )
        .expect("a valid progress template")
        .progress_chars("=> "),
    );
    bar.set_prefix("registering");
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let out = job(&progress);
    bar.finish_and_clear();
    out
}

/// The summary: one row per sensor (with its error when `truth_errors` gives one), the pairs by
/// use, the warnings.
pub fn summary(
    result: &MapResult,
    time_s: f64,
    truth_errors: Option<&[Option<(f64, f64)>]>,
) -> String {
    let placements = &result.map.placements;
    let placed = placements
        .iter()
        .filter(|p| p.world_from_sensor.is_some())
        .count();
    let w = placements
        .iter()
        .map(|p| p.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(6);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{placed} of {} sensors placed in {time_s:.2} s; world frame: {}",
        placements.len(),
        placements[result.reference].name
    );
    let _ = write!(
        out,
        "{:<w$} {:>9} {:>9} {:>9} {:>8} {:>8}",
        "sensor", "x [m]", "y [m]", "yaw [°]", "σxy [m]", "σθ [°]"
    );
    if truth_errors.is_some() {
        let _ = write!(out, " {:>8} {:>8}", "err [m]", "err [°]");
    }
    out.push('\n');
    for (i, p) in placements.iter().enumerate() {
        let _ = write!(out, "{:<w$}", p.name);
        match p.world_from_sensor {
            Some(q) => {
                let c = &p.covariance;
                let _ = write!(
                    out,
                    " {:>9.3} {:>9.3} {:>9.2} {:>8.3} {:>8.2}",
                    q.x,
                    q.y,
                    q.theta.to_degrees(),
                    (c[0][0] + c[1][1]).max(0.0).sqrt(),
                    c[2][2].max(0.0).sqrt().to_degrees()
                );
                if let Some(Some((dt, dr))) = truth_errors.map(|e| e[i]) {
                    let _ = write!(out, " {dt:>8.3} {:>8.2}", dr.to_degrees());
                }
            }
            None => {
                let _ = write!(out, " {:>9}", "not placed");
            }
        }
        if let Some(note) = &p.note {
            let _ = write!(out, "  {note}");
        }
        out.push('\n');
    }
    let count = |f: &dyn Fn(&PairUse) -> bool| result.pairs.iter().filter(|p| f(&p.use_)).count();
    let matched = result
        .pairs
        .iter()
        .filter(|p| p.status == Status::Matched)
        .count();
    let _ = writeln!(
        out,
        "pairs: {} registered, {matched} matched; {} tree, {} loop, {} dropped (vote, loop or free-space check)",
        result.pairs.len(),
        count(&|u| *u == PairUse::Tree),
        count(&|u| *u == PairUse::Loop),
        count(&|u| matches!(u, PairUse::Dropped(_))),
    );
    let (chi2, dof) = result.chi2;
    if dof > 0 {
        let _ = writeln!(
            out,
            "pose graph: χ² {chi2:.1} over {dof} degrees of freedom"
        );
    }
    for w in &result.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}

/// The line naming what was written.
pub fn written(dir: &Path) -> String {
    format!("wrote {}/{{{}}}\n", dir.display(), OUTPUT_FILES.join(","))
}
