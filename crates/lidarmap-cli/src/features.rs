//! `lidarmap features SCAN -o out.svg`: one scan's groups, segments and edge points as SVG.

use crate::common::{load_params, outln, parse_window, read_options};
use anyhow::Context;
use lidarmap::features::extract_features;
use lidarmap::io::{read_scan, write_atomic, ScanSelect};
use lidarmap::render::features_svg;
use lidarmap::scan::View;
use std::path::PathBuf;

/// Arguments of `lidarmap features`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scan: any format `lidarmap inspect` lists (CSV, CARMEN, ROS bag, MCAP, .db3, …),
    /// optionally gzipped. A file of several scans gives their per-beam median.
    pub scan: PathBuf,
    /// Where to write the SVG.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Which scan of a multi-scan file (0-based).
    #[arg(long, value_name = "N", conflicts_with = "window")]
    pub index: Option<usize>,
    /// The bag topic to read [default: the bag's only laser scan topic].
    #[arg(long, value_name = "T")]
    pub topic: Option<String>,
    /// Only the scans stamped START to END seconds after the first (fused), e.g. 0:5.
    #[arg(long, value_name = "START:END", value_parser = parse_window)]
    pub window: Option<ScanSelect>,
    /// Configuration file (TOML; its `[features.*]` tables are used).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Extracts the features of a level scan, writes the SVG and prints one summary line.
pub fn run(args: Args) -> anyhow::Result<()> {
    let params = load_params(args.config.as_deref())?;
    let opts = read_options(args.topic.clone(), args.index, args.window);
    let scan = read_scan(&args.scan, &opts).context("reading the scan")?;
    let view = View::level(&scan);
    let features = extract_features(&view, &params.features);
    let mut title = args.scan.display().to_string();
    if let Some(topic) = &args.topic {
        title += &format!(" {topic}");
    }
    if let Some(i) = args.index {
        title += &format!(" [scan {i}]");
    }
    let svg = features_svg(&view, &features, &title);
    write_atomic(&args.output, svg.as_bytes()).context("writing the SVG")?;
    outln!(
        "{} groups, {} segments, {} edge points → {}",
        features.groups.len(),
        features.segments.len(),
        features.edge_points.len(),
        args.output.display()
    );
    Ok(())
}
