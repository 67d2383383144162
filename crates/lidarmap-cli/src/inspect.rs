//! `lidarmap inspect IN`: what a scan file or recording holds. For a bag (ROS 1, MCAP, `.db3`)
//! each topic with its type and message count, and for each laser scan topic its beams, field
//! of view, angle increment, range limits, rate and time span; for a scan file the same for its
//! scans.

use crate::common::out;
use anyhow::Context;
use lidarmap::io::{
    list_topics, open_rosbag2, read_scans, ReadOptions, Rosbag2, Rosbag2Compression, ScanFormat,
    ScanSelect, StampedScan,
};
use std::path::{Path, PathBuf};

/// Arguments of `lidarmap inspect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scan file or recording (any format `register` reads), or a rosbag2 folder.
    pub input: PathBuf,
}

/// Prints the file's format (a rosbag2 folder's files), then its topics or its scans.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = &args.input;
    let topics = list_topics(path).context("listing the topics")?;
    let mut out = match open_rosbag2(path)? {
        Some(bag) => describe_bag(&bag),
        None => {
            let bytes =
                std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
            let format = ScanFormat::detect(path, &bytes);
            format!(
                "{}: {}\n",
                path.display(),
                format.map_or("unknown format", describe)
            )
        }
    };
    match topics {
        Some(topics) => {
            out += &format!("{}\n", count(topics.len(), "topic"));
            for t in &topics {
                out += &format!(
                    "{}: {}, {}\n",
                    t.topic,
                    t.msg_type,
                    count(t.messages, "message")
                );
                if t.is_laser() {
                    out += &format!("  {}\n", laser_line(path, Some(&t.topic)));
                }
            }
        }
        None => {
            let opts = all(None);
            let scans = read_scans(path, &opts).context("reading the scans")?;
            out += &format!("{}\n  {}\n", count(scans.len(), "scan"), summary(&scans));
        }
    }
    out!("{out}");
    Ok(())
}

/// `"1 scan"`, `"2 scans"`.
fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// A format's name for people.
fn describe(format: ScanFormat) -> &'static str {
    match format {
        ScanFormat::Csv => "lidarmap CSV",
        ScanFormat::Carmen => "CARMEN log",
        ScanFormat::RosBag => "ROS 1 bag (v2.0)",
        ScanFormat::Mcap => "MCAP (ROS 2)",
        ScanFormat::Db3 => "rosbag2 sqlite3 (.db3)",
        ScanFormat::RostopicCsv => "rostopic echo -p CSV",
        ScanFormat::UrgLog => "URG-04LX log",
    }
}

/// A rosbag2 folder: its files in order, their storage and compression.
fn describe_bag(bag: &Rosbag2) -> String {
    let compression = match bag.compression {
        Rosbag2Compression::None => "",
        Rosbag2Compression::File => ", zstd per file",
        Rosbag2Compression::Message => ", zstd per message",
    };
    let storage = bag
        .storage
        .as_deref()
        .map_or(String::new(), |s| format!(" ({s})"));
    let mut out = format!(
        "{}: rosbag2 bag of {}{storage}{compression}\n",
        bag.folder.display(),
        count(bag.files.len(), "file")
    );
    for f in &bag.files {
        out += &format!("  {}\n", f.display());
    }
    out
}

/// Every scan of `topic`.
fn all(topic: Option<&str>) -> ReadOptions {
    ReadOptions {
        topic: topic.map(str::to_string),
        select: Some(ScanSelect::All),
        ..Default::default()
    }
}

/// The summary of a laser topic's scans, or why they do not read.
fn laser_line(path: &Path, topic: Option<&str>) -> String {
    match read_scans(path, &all(topic)) {
        Ok(scans) => summary(&scans),
        Err(e) => format!("unreadable: {e}"),
    }
}

/// Beams, FOV, increment, range limits (of the first scan; beam counts of all) and, with
/// stamps, rate and time span.
fn summary(scans: &[StampedScan]) -> String {
    let Some(first) = scans.first().map(|s| &s.scan) else {
        return "no scans".into();
    };
    let lo = scans.iter().map(|s| s.scan.len()).min().unwrap_or(0);
    let hi = scans.iter().map(|s| s.scan.len()).max().unwrap_or(0);
    let beams = if lo == hi {
        format!("{lo} beams")
    } else {
        format!("{lo}–{hi} beams (they differ between scans)")
    };
    let fov_deg = first.fov_rad().to_degrees();
    let increment = if first.len() > 1 {
        format!("{:.4}°", fov_deg / (first.len() - 1) as f64)
    } else {
        "—".into()
    };
    let mut line = format!(
        "{beams}, FOV {fov_deg:.2}°, increment {increment}, ranges {:.3}–{:.3} m",
        first.min_range_m(),
        first.max_range_m()
    );
    let stamps: Option<Vec<f64>> = scans.iter().map(|s| s.stamp_s).collect();
    if let Some(stamps) = stamps {
        let t0 = stamps.iter().copied().fold(f64::INFINITY, f64::min);
        let t1 = stamps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let span_s = t1 - t0;
        if span_s > 0.0 {
            let rate_hz = (stamps.len() - 1) as f64 / span_s;
            line += &format!(", {rate_hz:.2} Hz");
        }
        line += &format!(", {span_s:.3} s from {t0:.3} s");
    }
    line
}
