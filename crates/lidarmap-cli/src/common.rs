//! Helpers every subcommand shares: the configuration, the thread pool, error messages, what
//! to read of a scan file.

use anyhow::Context;
use lidarmap::io::{ReadOptions, ScanSelect};
use lidarmap::register::RegisterParams;
use std::num::NonZeroUsize;
use std::path::Path;

/// The parameters from `--config FILE`, or the defaults; validated either way.
pub fn load_params(config: Option<&Path>) -> anyhow::Result<RegisterParams> {
    let params = match config {
        Some(path) => lidarmap::config::load_config(path).context("loading the configuration")?,
        None => RegisterParams::default(),
    };
    params.validate().context("checking the configuration")?;
    Ok(params)
}

/// Sizes rayon's global pool: `threads`, or all cores.
pub fn init_threads(threads: Option<NonZeroUsize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.get())
            .build_global()
            .context("starting the thread pool")?;
    }
    Ok(())
}

/// An error and its causes on one line, joined by ": ". A cause whose text its parent's message
/// already contains (an `IoError` prints its `io::Error`) is not repeated.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if msg.contains(&text) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&text);
    }
    msg.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A `--window START:END` argument: the scans stamped from START to END seconds after the
/// file's first stamp, ends included.
pub fn parse_window(s: &str) -> Result<ScanSelect, String> {
    let (start, end) = s
        .split_once(':')
        .ok_or_else(|| format!("\"{s}\" is not START:END in seconds, e.g. 0:5"))?;
    let number = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("\"{t}\" in \"{s}\" is not a number of seconds"))
    };
    let (start_s, end_s) = (number(start)?, number(end)?);
    if start_s > end_s {
        return Err(format!("the window \"{s}\" ends before it starts"));
    }
    Ok(ScanSelect::Window { start_s, end_s })
}

/// What to read of a scan file: its topic (for bags) and which scans, `--window` winning over
/// `--index` (clap keeps the two apart).
pub fn read_options(
    topic: Option<String>,
    index: Option<usize>,
    window: Option<ScanSelect>,
) -> ReadOptions {
    ReadOptions {
        topic,
        index,
        select: window,
        ..Default::default()
    }
}

/// Exactly `N` finite comma-separated numbers, or `None`.
pub fn parse_numbers<const N: usize>(s: &str) -> Option<[f64; N]> {
    let numbers: Option<Vec<f64>> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    numbers?.try_into().ok()
}

/// A pose error `ERR_M,ERR_DEG` (`bench --near-error`, `demo --rough`): two finite numbers,
/// neither negative.
pub fn parse_pose_error(s: &str) -> Result<(f64, f64), String> {
    match parse_numbers::<2>(s) {
        Some([m, deg]) if m >= 0.0 && deg >= 0.0 => Ok((m, deg)),
        _ => Err(format!(
            "\"{s}\" is not ERR_M,ERR_DEG (metres, degrees, neither negative), e.g. 0.5,10"
        )),
    }
}

/// A write to stdout that failed: the reader went away (`lidarmap … | head`) or stdout is
/// unusable. `main` ends the command quietly when the reader went away, as `cat` would, rather
/// than with the panic of `print!`.
#[derive(Debug)]
pub struct StdoutFailed(pub std::io::Error);

impl std::fmt::Display for StdoutFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing to stdout: {}", self.0)
    }
}

impl std::error::Error for StdoutFailed {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.0)
    }
}

impl StdoutFailed {
    /// True when `e` is a write to stdout whose reader went away.
    pub fn reader_gone(e: &anyhow::Error) -> bool {
        e.downcast_ref::<StdoutFailed>()
            .is_some_and(|s| s.0.kind() == std::io::ErrorKind::BrokenPipe)
    }
}

/// `print!` that returns [`StdoutFailed`] from the calling function (`?`) instead of panicking.
macro_rules! out {
    ($($arg:tt)*) => {
        std::io::Write::write_fmt(&mut std::io::stdout().lock(), format_args!($($arg)*))
            .map_err($crate::common::StdoutFailed)?
    };
}

/// `println!` that returns [`StdoutFailed`] from the calling function (`?`) instead of panicking.
macro_rules! outln {
    () => {
        $crate::common::out!("\n")
    };
    ($($arg:tt)*) => {
        $crate::common::out!("{}\n", format_args!($($arg)*))
    };
}

pub(crate) use {out, outln};
