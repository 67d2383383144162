//! Writing a map run's output folder.
//!
//! [`write_outputs`] renders everything in memory first (so a failure — a grid too large at the
//! asked resolution, say — writes nothing), creates the folder if missing, then writes each file
//! atomically (a temporary file, then a rename: a failed run never leaves a half-written file over
//! a good one):
//!
//! | file | content |
//! |---|---|
//! | `poses.json` | [`PosesJson`]: per sensor name, placed, x, y, z [m], yaw, pitch [deg], covariance of (x [m], y [m], yaw [rad]), note; per pair a, b, status, score, overlap, use; the warnings |
//! | `map.png`, `map.svg` | the map from above, a colour per sensor ([`map_png`], [`map_svg`]) |
//! | `map.pcd`, `map.ply` | the merged cloud with a per-point sensor id ([`write_pcd`], [`write_ply`]) |
//! | `map.pgm`, `map.yaml` | a ROS map_server occupancy grid ([`occupancy_grid`]) |
//! | `ros_static_transforms.txt` | a `static_transform_publisher` command per sensor, ROS 1 and ROS 2; each runs until stopped, so start them from a launch file or each in its own shell |
//! | `sensors.urdf` | the same transforms as a URDF snippet |
//! | `report.html` | one self-contained page: map, sensors, pairs, warnings, config |
//! | `config.toml` | the `[register]` and `[map]` parameters the run used |

use super::build::MapResult;
use super::site::SiteParams;
use crate::io::occupancy::{occupancy_grid, write_map_server, OccupancyError};
use crate::io::pcd::write_pcd;
use crate::io::ply::write_ply;
use crate::io::ros::{static_transform_lines, urdf_snippet};
use crate::io::{write_atomic, IoError};
use crate::register::Status;
use crate::render::{map_png, map_svg, report_html, PairRow};
use crate::ParamError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Every file [`write_outputs`] writes, in the order it writes them.
pub const OUTPUT_FILES: [&str; 11] = [
    "config.toml",
    "poses.json",
    "map.png",
    "map.svg",
    "map.pcd",
    "map.ply",
    "map.pgm",
    "map.yaml",
    "ros_static_transforms.txt",
    "sensors.urdf",
    "report.html",
];

/// Why the outputs were not (all) written.
#[derive(Debug, Error)]
pub enum OutputError {
    /// The folder could not be created.
    #[error("{}: {source}", .path.display())]
    Folder {
        /// The folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error(transparent)]
    Io(#[from] IoError),
    /// No occupancy grid at these parameters.
    #[error("map.pgm: {0}")]
    Occupancy(#[from] OccupancyError),
    /// The PNG parameters are out of range.
    #[error("map.png: {0}")]
    Png(ParamError),
}

/// The content of `poses.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PosesJson {
    /// The reference sensor: the world frame is its horizontal frame, on the floor below it.
    pub reference: String,
    /// The world frame's name in the ROS outputs.
    pub world_frame: String,
    /// Units of the numbers.
    pub units: String,
    /// Every sensor, in site order.
    pub sensors: Vec<SensorJson>,
    /// Every pair tried.
    pub pairs: Vec<PairJson>,
    /// The run's warnings.
    pub warnings: Vec<String>,
}

/// One sensor in `poses.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorJson {
    /// Its name.
    pub name: String,
    /// Whether it has a pose; the numbers are `null` when not.
    pub placed: bool,
    /// Position in the world frame [m].
    pub x: Option<f64>,
    /// Position in the world frame [m].
    pub y: Option<f64>,
    /// Height above the floor [m] (0 when unknown).
    pub z: Option<f64>,
    /// Heading in the world frame [deg].
    pub yaw_deg: Option<f64>,
    /// Pitch, positive nose down [deg].
    pub pitch_deg: f64,
    /// Covariance of (x [m], y [m], yaw [rad]) in the world frame.
    pub covariance: Option<[[f64; 3]; 3]>,
    /// Why it is not placed, or a warning about its placement.
    pub note: Option<String>,
}

/// One pair in `poses.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairJson {
    /// The first sensor.
    pub a: String,
    /// The second sensor.
    pub b: String,
    /// The registration's verdict.
    pub status: Status,
    /// Its support [-].
    pub score: f64,
    /// Its overlap [-].
    pub overlap: f64,
    /// "tree", "loop", "dropped: why" or "unused[: why]".
    #[serde(rename = "use")]
    pub use_: String,
    /// Where it was searched, when the site's rough poses bounded the search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub searched_near: Option<RegionJson>,
}

/// A searched region in `poses.json`: B's rough pose in A's frame and how far off it may be.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionJson {
    /// [m]
    pub x: f64,
    /// [m]
    pub y: f64,
    /// [deg]
    pub theta_deg: f64,
    /// [m]
    pub radius_m: f64,
    /// [deg]
    pub turn_deg: f64,
}

impl PosesJson {
    /// The JSON view of a map result.
    pub fn new(result: &MapResult, world_frame: &str) -> PosesJson {
        let sensors = result
            .map
            .placements
            .iter()
            .map(|p| {
                let pose = p.world_from_sensor;
                SensorJson {
                    name: p.name.clone(),
                    placed: pose.is_some(),
                    x: pose.map(|q| q.x),
                    y: pose.map(|q| q.y),
                    z: pose.map(|_| p.height_m.unwrap_or(0.0)),
                    yaw_deg: pose.map(|q| q.theta.to_degrees()),
                    pitch_deg: p.pitch_rad.to_degrees(),
                    covariance: pose.map(|_| p.covariance),
                    note: p.note.clone(),
                }
            })
            .collect();
        let pairs = result
            .pairs
            .iter()
            .map(|r| PairJson {
                a: r.a.clone(),
                b: r.b.clone(),
                status: r.status,
                score: r.score,
                overlap: r.overlap,
                use_: r.use_.to_string(),
                searched_near: r.near.map(|g| RegionJson {
                    x: g.around.x,
                    y: g.around.y,
                    theta_deg: g.around.theta.to_degrees(),
                    radius_m: g.radius_m,
                    turn_deg: g.turn_deg,
                }),
            })
            .collect();
        PosesJson {
            reference: result.map.placements[result.reference].name.clone(),
            world_frame: world_frame.to_string(),
            units:
                "x, y, z [m]; yaw_deg, pitch_deg [deg], pitch positive nose down; covariance of \
                    (x [m], y [m], yaw [rad])"
                    .into(),
            sensors,
            pairs,
            warnings: result.warnings.clone(),
        }
    }
}

/// Writes every file of [`OUTPUT_FILES`] into `dir` (see the module docs).
pub fn write_outputs(
    dir: &Path,
    result: &MapResult,
    params: &SiteParams,
) -> Result<(), OutputError> {
    let map = &result.map;
    let frame = params.map.world_frame.as_str();
    // 1. Render in memory: a failure here writes nothing.
    let config = params.to_toml();
    let poses = serde_json::to_string_pretty(&PosesJson::new(result, frame))
        .expect("poses serialise to JSON: strings and numbers only")
        + "\n";
    let png = map_png(map, &params.map.png).map_err(OutputError::Png)?;
    let placed = map
        .placements
        .iter()
        .filter(|p| p.world_from_sensor.is_some())
        .count();
    let title = format!(
        "lidarmap: {placed} of {} sensors placed",
        map.placements.len()
    );
    let svg = map_svg(map, &title);
    let grid = occupancy_grid(map, &params.map.occupancy)?;
    let ros = static_transform_lines(map, frame);
    let urdf = urdf_snippet(map, frame);
    let rows: Vec<PairRow> = result
        .pairs
        .iter()
        .map(|r| PairRow {
            a: r.a.clone(),
            b: r.b.clone(),
            status: match r.near {
                Some(g) => format!(
                    "{} (searched within {:.1} m, {:.0}° of the rough poses)",
                    r.status, g.radius_m, g.turn_deg
                ),
                None => r.status.to_string(),
            },
            score: r.score,
            overlap: r.overlap,
            used: r.use_.to_string(),
        })
        .collect();
    let html = report_html(map, &rows, &result.warnings, &config);
    // 2. Write, each file atomically.
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Folder {
        path: dir.to_path_buf(),
        source,
    })?;
    let file = |name: &str| dir.join(name);
    write_atomic(&file("config.toml"), config.as_bytes())?;
    write_atomic(&file("poses.json"), poses.as_bytes())?;
    write_atomic(&file("map.png"), &png)?;
    write_atomic(&file("map.svg"), svg.as_bytes())?;
    write_pcd(&file("map.pcd"), map)?;
    write_ply(&file("map.ply"), map)?;
    write_map_server(&file("map.pgm"), &file("map.yaml"), &grid)?;
    write_atomic(&file("ros_static_transforms.txt"), ros.as_bytes())?;
    write_atomic(&file("sensors.urdf"), urdf.as_bytes())?;
    write_atomic(&file("report.html"), html.as_bytes())?;
    Ok(())
}
