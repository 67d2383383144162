//! Simulator: indoor worlds, ray casting, LIDAR sensor models and sensor placement.
//!
//! The simulator is part of the product: tests, benchmarks and the demo build scans of known
//! worlds at known poses and check that registration recovers them.
//!
//! - [`World`] (world frame, metres): wall segments, round obstacles ([`Circle`]) and optionally an
//!   [`OccupancyGrid`] loaded from a ROS map_server map ([`World::from_map_server`]).
//!   [`World::cast_with`] returns the distance to the first hit along a ray; an unknown grid cell
//!   ends the ray with no return.
//! - [`SensorModel`] and [`simulate_scan`]: a [`Scan`](crate::scan::Scan) of a world from a
//!   `world_from_sensor` pose, with Gaussian range noise and dropouts, and transient people.
//! - [`place_wall_sensor`]: a random wall-mounted pose looking into the room; [`People`] and
//!   [`random_people`]: random round obstacles in free space.
//! - [`Scenario`] and [`WorldKind`]: the bundled vector worlds (room, L-corridor, periodic
//!   corridor, office, floor) with their wall-mounted sensors.
//!
//! Everything random takes an `&mut impl rand::Rng`; seed it (`ChaCha8Rng::seed_from_u64`) and the
//! output is reproducible.

mod grid;
mod map_server;
mod pgm;
mod placement;
mod raycast;
mod sensor;
mod world;
mod worlds;

pub use grid::{Cell, OccupancyGrid};
pub use map_server::{MapMetadata, MapMode};
pub use pgm::{parse_pgm, Pgm, PgmError};
pub use placement::{place_wall_sensor, random_people, People, PlacementParams};
pub use sensor::{mounted_scan_overlap, scan_overlap, simulate_scan, SensorModel};
pub(crate) use world::Trace;
pub use world::{Circle, Wall, World};
pub use worlds::{Scenario, WorldKind};

use std::path::PathBuf;
use thiserror::Error;

/// Why a map could not be loaded or a name not understood.
#[derive(Debug, Error)]
pub enum SimError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A PGM image is malformed.
    #[error("{path}: {source}")]
    Pgm {
        /// The image file.
        path: PathBuf,
        /// What is wrong with it.
        source: PgmError,
    },
    /// A line of a map_server YAML file is malformed.
    #[error("{path}:{line}: {reason}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A required key is absent from a map_server YAML file.
    #[error("{path}: missing key `{key}`")]
    MissingKey {
        /// The YAML file.
        path: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// The map's values make no sense (zero resolution, thresholds out of order, …).
    #[error("{path}: {reason}")]
    BadMap {
        /// The YAML file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A world name that is not one of [`WorldKind::all`].
    #[error("unknown world `{name}` (expected one of: {expected})")]
    UnknownWorld {
        /// The name given.
        name: String,
        /// The accepted names, comma separated.
        expected: String,
    },
}
