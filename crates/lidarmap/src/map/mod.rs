//! The indoor map from many fixed LIDARs: placements of every sensor in one world frame and the
//! merged measurements, as every output format consumes them.
//!
//! The world frame is the reference sensor's horizontal frame, on the floor below it when its
//! height is known: x, y horizontal [m], z up from the floor [m].

pub mod build;
mod consensus;
pub mod cycles;
pub mod outputs;
pub mod pose_graph;
pub mod simulated;
pub mod site;
pub mod tree;
pub mod verify;

pub use build::{
    assemble, build_map, prepare_scans, register_pairs, BuildError, MapParams, MapResult,
    PairRegistration, PairReport, PairUse,
};
pub use outputs::{write_outputs, OutputError, OUTPUT_FILES};
pub use simulated::{
    displaced, mounts, placement_errors, rough_poses, simulate_mounted_scan, simulate_site,
    SimulateOptions, SimulatedSite,
};
pub use site::{
    load_site, pair_region, parse_site, SensorSpec, Site, SiteError, SiteParams, TreePair,
    NEAR_RADIUS_M, NEAR_TURN_DEG,
};

use crate::geometry::{Point, Pose2};
use serde::{Deserialize, Serialize};

/// One sensor's place in the world, or why it has none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The sensor's name from the site file.
    pub name: String,
    /// Its horizontal pose in the world frame; `None` when it could not be placed.
    pub world_from_sensor: Option<Pose2>,
    /// Mounting height above the floor [m], when known.
    pub height_m: Option<f64>,
    /// Pitch about the sensor's y axis, positive nose down [rad].
    pub pitch_rad: f64,
    /// Covariance of (x [m], y [m], yaw [rad]) in the world frame; zeros for the reference.
    pub covariance: [[f64; 3]; 3],
    /// Why the sensor is not placed (or a warning about its placement).
    pub note: Option<String>,
}

/// One sensor's measurements in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorCloud {
    /// Index into the map's placements.
    pub sensor: usize,
    /// Where the sensor is (horizontal) [m].
    pub world_from_sensor: Pose2,
    /// Its optical centre's height above the floor [m] (0 when unknown).
    pub origin_z_m: f64,
    /// Every return, projected to the horizontal plane, in the world frame [m].
    pub hits_world: Vec<Point>,
    /// Each return's true height above the floor [m] (the sensor's height for a level sensor).
    pub hits_z_m: Vec<f64>,
}

/// Everything the outputs draw and write.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedMap {
    /// Every sensor of the site, placed or not, in site-file order.
    pub placements: Vec<Placement>,
    /// The measurements of the placed sensors.
    pub clouds: Vec<SensorCloud>,
}
