//! `lidarmap register A B`: sensor B's pose in sensor A's frame, as a summary or one JSON object.

use crate::common::{
    init_threads, load_params, out, outln, parse_numbers, parse_window, read_options,
};
use anyhow::Context;
use lidarmap::geometry::Pose2;
use lidarmap::io::{read_scan, write_atomic, ReadOptions, ScanSelect};
use lidarmap::map::{NEAR_RADIUS_M, NEAR_TURN_DEG};
use lidarmap::register::{prepare, register, register_near, Region, Registration, Status};
use lidarmap::render::pair_svg;
use lidarmap::scan::{Mount, Scan};
use serde::Serialize;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `lidarmap register`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scan of sensor A, the reference frame: any format `lidarmap inspect` lists (CSV,
    /// CARMEN, ROS bag, MCAP, .db3, …), optionally gzipped. Several scans give their median.
    pub a: PathBuf,
    /// Scan of sensor B, the sensor to locate.
    pub b: PathBuf,
    /// Print exactly one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Configuration file (TOML; see `lidarmap config --defaults`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Which scan of a multi-scan file A is (0-based).
    #[arg(long, value_name = "N", conflicts_with = "window_a")]
    pub index_a: Option<usize>,
    /// Which scan of a multi-scan file B is (0-based).
    #[arg(long, value_name = "N", conflicts_with = "window_b")]
    pub index_b: Option<usize>,
    /// The bag topic of A [default: the bag's only laser scan topic].
    #[arg(long, value_name = "T")]
    pub topic_a: Option<String>,
    /// The bag topic of B [default: the bag's only laser scan topic].
    #[arg(long, value_name = "T")]
    pub topic_b: Option<String>,
    /// Only A's scans stamped START to END seconds after its first (fused), e.g. 0:5.
    #[arg(long, value_name = "START:END", value_parser = parse_window)]
    pub window_a: Option<ScanSelect>,
    /// Only B's scans stamped START to END seconds after its first (fused).
    #[arg(long, value_name = "START:END", value_parser = parse_window)]
    pub window_b: Option<ScanSelect>,
    /// A's mounting height above the floor [m]: its floor hits are dropped (with --pitch-a).
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub height_a: Option<f64>,
    /// A's pitch about its y axis, positive nose down [deg]: its scan is projected to the
    /// horizontal plane (eq. 16).
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub pitch_a: Option<f64>,
    /// B's mounting height above the floor [m].
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub height_b: Option<f64>,
    /// B's pitch about its y axis, positive nose down [deg].
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub pitch_b: Option<f64>,
    /// Worker threads [default: all cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<NonZeroUsize>,
    /// Search only near this rough pose of B in A's frame, X,Y in metres and the heading in
    /// degrees (a tape measure, a previous calibration, or the right one of an ambiguous
    /// answer's alternatives): within the region the judgement is as usual.
    #[arg(long, value_name = "X,Y,DEG", value_parser = parse_pose, allow_hyphen_values = true)]
    pub near: Option<Pose2>,
    /// How far from --near's position B may be [m].
    #[arg(long, value_name = "M", default_value_t = NEAR_RADIUS_M, requires = "near")]
    pub near_radius: f64,
    /// How far from --near's heading B may be turned [deg].
    #[arg(long, value_name = "DEG", default_value_t = NEAR_TURN_DEG, requires = "near")]
    pub near_turn: f64,
    /// Also draw the pair as SVG: both scans in A's frame at B's pose, the points in the other
    /// sensor's free space ringed, the alternatives dashed (for no_match, B at the strongest
    /// rejected candidate).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// Reads both scans, registers B against A and prints the result.
pub fn run(args: Args) -> anyhow::Result<()> {
    init_threads(args.threads)?;
    let params = load_params(args.config.as_deref())?;
    let opts_a = read_options(args.topic_a.clone(), args.index_a, args.window_a);
    let opts_b = read_options(args.topic_b.clone(), args.index_b, args.window_b);
    let mount_a = mount(args.height_a, args.pitch_a, "a")?;
    let mount_b = mount(args.height_b, args.pitch_b, "b")?;
    let a = read(&args.a, &opts_a).context("reading scan A")?;
    let b = read(&args.b, &opts_b).context("reading scan B")?;
    // Timed: prepare + register, not file reading.
    let started = Instant::now();
    let prepared_a = prepare(&a, &mount_a, &params);
    let prepared_b = prepare(&b, &mount_b, &params);
    let region = args.near.map(|around| Region {
        around,
        radius_m: args.near_radius,
        turn_deg: args.near_turn,
    });
    let result = match &region {
        Some(region) => register_near(&prepared_a, &prepared_b, &params, region),
        None => register(&prepared_a, &prepared_b, &params),
    }
    .context("registering B against A")?;
    let time_ms = started.elapsed().as_secs_f64() * 1e3;
    if let Some(path) = &args.svg {
        // The file's name, and which scan of it when one was chosen.
        let name = |p: &Path, index: Option<usize>| {
            let file = p
                .file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into());
            match index {
                Some(i) => format!("{file} #{i}"),
                None => file,
            }
        };
        let names = [name(&args.a, args.index_a), name(&args.b, args.index_b)];
        let svg = pair_svg(
            &prepared_a,
            &prepared_b,
            &result,
            [&names[0], &names[1]],
            &params.consistency,
        );
        write_atomic(path, svg.as_bytes()).context("writing the SVG")?;
    }
    if args.json {
        let json = serde_json::to_string(&JsonResult::new(&result, time_ms))
            .context("writing the result as JSON")?;
        outln!("{json}");
    } else {
        if let Some(g) = &region {
            outln!(
                "searched:  within {} m and {}° of {}",
                g.radius_m,
                g.turn_deg,
                fmt_pose(&g.around)
            );
        }
        out!("{}", summary(&result, time_ms));
        if let Some(path) = &args.svg {
            outln!("picture:   {}", path.display());
        }
    }
    Ok(())
}

/// A `--near X,Y,DEG` argument: metres, metres, degrees.
fn parse_pose(s: &str) -> Result<Pose2, String> {
    match parse_numbers::<3>(s) {
        Some([x, y, deg]) => Ok(Pose2::new(x, y, deg.to_radians())),
        None => Err(format!(
            "\"{s}\" is not X,Y,DEG (metres, metres, degrees), e.g. 3.2,-1.5,90"
        )),
    }
}

/// The mount `--height-X` and `--pitch-X` give, or why they give none.
fn mount(height_m: Option<f64>, pitch_deg: Option<f64>, which: &str) -> anyhow::Result<Mount> {
    let height_m = height_m
        .map(Mount::check_height)
        .transpose()
        .map_err(|why| anyhow::anyhow!("--height-{which}: {why}"))?;
    let pitch_rad = Mount::check_pitch_deg(pitch_deg.unwrap_or(0.0))
        .map_err(|why| anyhow::anyhow!("--pitch-{which}: {why}"))?;
    Ok(Mount {
        height_m,
        pitch_rad,
    })
}

fn read(path: &Path, opts: &ReadOptions) -> anyhow::Result<Scan> {
    Ok(read_scan(path, opts)?)
}

/// The `--json` object; field order is the output order.
#[derive(Serialize)]
struct JsonResult {
    status: Status,
    pose: Option<JsonPose>,
    score: f64,
    match_score: f64,
    overlap: f64,
    violation_ratio: f64,
    /// Why the result is not `matched` (absent when it is).
    #[serde(skip_serializing_if = "Option::is_none")]
    doubt: Option<&'static str>,
    /// Of (x [m], y [m], θ [rad]): m², m·rad, rad².
    covariance: [[f64; 3]; 3],
    time_ms: f64,
    alternatives: Vec<JsonAlternative>,
    diagnostics: JsonDiagnostics,
}

#[derive(Serialize)]
struct JsonPose {
    x: f64,
    y: f64,
    theta_deg: f64,
}

#[derive(Serialize)]
struct JsonAlternative {
    pose: JsonPose,
    score: f64,
    overlap: f64,
}

#[derive(Serialize)]
struct JsonDiagnostics {
    segments: [usize; 2],
    edge_points: [usize; 2],
    hypotheses: usize,
    refined: usize,
    iterations: usize,
}

impl JsonPose {
    fn new(a_from_b: &Pose2) -> JsonPose {
        JsonPose {
            x: a_from_b.x,
            y: a_from_b.y,
            theta_deg: a_from_b.theta.to_degrees(),
        }
    }
}

impl JsonResult {
    fn new(r: &Registration, time_ms: f64) -> JsonResult {
        let d = &r.diagnostics;
        JsonResult {
            status: r.status,
            pose: r.a_from_b.as_ref().map(JsonPose::new),
            score: r.score,
            match_score: r.match_score,
            overlap: r.overlap,
            violation_ratio: r.violation_ratio,
            doubt: r.doubt.map(|d| d.explain()),
            covariance: r.covariance,
            time_ms,
            alternatives: r
                .alternatives
                .iter()
                .map(|alt| JsonAlternative {
                    pose: JsonPose::new(&alt.a_from_b),
                    score: alt.score,
                    overlap: alt.overlap,
                })
                .collect(),
            diagnostics: JsonDiagnostics {
                segments: [d.segments.0, d.segments.1],
                edge_points: [d.edge_points.0, d.edge_points.1],
                hypotheses: d.hypotheses,
                refined: d.refined,
                iterations: d.iterations,
            },
        }
    }
}

/// The human summary, one fact a line.
fn summary(r: &Registration, time_ms: f64) -> String {
    let d = &r.diagnostics;
    let mut s = format!("status:    {}\n", r.status);
    if let Some(doubt) = r.doubt {
        s += &format!("why:       {}\n", doubt.explain());
    }
    match &r.a_from_b {
        Some(p) => {
            s += &format!("pose:      {} (B in A's frame)\n", fmt_pose(p));
            let c = &r.covariance;
            s += &format!(
                "1σ:        x {:.3} m, y {:.3} m, θ {:.2}°\n",
                c[0][0].max(0.0).sqrt(),
                c[1][1].max(0.0).sqrt(),
                c[2][2].max(0.0).sqrt().to_degrees()
            );
            s += &format!(
                "score:     {:.3} support, MATCH {:.3}, overlap {:.3}, violations {:.3}\n",
                r.score, r.match_score, r.overlap, r.violation_ratio
            );
        }
        None => s += "pose:      none\n",
    }
    s += &format!(
        "features:  A {} segments, {} edge points; B {} segments, {} edge points\n",
        d.segments.0, d.edge_points.0, d.segments.1, d.edge_points.1
    );
    s += &format!(
        "search:    {} hypotheses, {} refined, {} iterations\n",
        d.hypotheses, d.refined, d.iterations
    );
    s += &format!("time:      {time_ms:.1} ms\n");
    if !r.alternatives.is_empty() {
        s += "alternatives:\n";
        for (i, alt) in r.alternatives.iter().enumerate() {
            s += &format!(
                "  {}. {}, support {:.3}, overlap {:.3}\n",
                i + 1,
                fmt_pose(&alt.a_from_b),
                alt.score,
                alt.overlap
            );
        }
    }
    s
}

fn fmt_pose(p: &Pose2) -> String {
    format!(
        "x {:.3} m, y {:.3} m, θ {:.2}°",
        p.x,
        p.y,
        p.theta.to_degrees()
    )
}
