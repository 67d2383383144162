//! Simulated sites: a bundled world's sensors as a [`Site`] with one scan each and the true
//! poses, for the demo, the tests and the benchmarks.
//!
//! **Tilted sensors.** The simulator's worlds are plans: walls are vertical and as tall as
//! needed (no ceiling), the floor is the plane z = 0. A sensor at height h pitched by φ (positive
//! nose down, as [`Mount`]) sends beam θ along u = (cos θ·cos φ, sin θ, −cos θ·sin φ) in its
//! level frame. [`simulate_mounted_scan`] casts the level ray along u's horizontal bearing
//! β = atan2(sin θ, cos θ·cos φ) to the wall at horizontal range r_h; the slant range is
//! d = r_h / s with s = √(cos²θ·cos²φ + sin²θ), the horizontal share of u (d = r_h / cos φ straight
//! ahead); when d·cos θ·sin φ would exceed h the beam meets the floor first, at
//! d = h / (cos θ·sin φ). Noise and dropouts follow [`simulate_scan`](crate::sim::simulate_scan):
//! per beam one uniform and one normal draw, σ by range, noise added to d.
//!
//! With [`SimulateOptions::tilted`] every sensor gets a height in 0.5–2.5 m and a pitch in 5–20°,
//! drawn from the seed; otherwise sensors are level at unknown height. People (round obstacles,
//! one crowd for the instant all sensors scan) keep 0.3 m from every sensor.

use super::site::{SensorSpec, Site, SiteParams};
use super::MergedMap;
use crate::geometry::{unit, Point, Pose2};
use crate::scan::{Mount, Scan};
use crate::sim::{Circle, People, Scenario, SensorModel, Trace, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::path::PathBuf;

/// Mounting heights of tilted sensors [m].
pub const TILTED_HEIGHT_M: (f64, f64) = (0.5, 2.5);
/// Pitches of tilted sensors, nose down [deg].
pub const TILTED_PITCH_DEG: (f64, f64) = (5.0, 20.0);
/// Radius of a simulated person [m].
const PERSON_RADIUS_M: f64 = 0.2;
/// Gap kept between a person's edge and every sensor [m].
const PERSON_KEEP_AWAY_M: f64 = 0.3;

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateOptions {
    /// People walking about.
    pub people: usize,
    /// Tilted sensors at known heights (see the module docs).
    pub tilted: bool,
    /// Seed of mountings, people, noise and dropouts.
    pub seed: u64,
    /// The sensor every position carries.
    pub model: SensorModel,
}

impl Default for SimulateOptions {
    fn default() -> Self {
        Self {
            people: 0,
            tilted: false,
            seed: 1,
            model: SensorModel::utm30lx(),
        }
    }
}

/// A site with its scans and the truth.
#[derive(Debug, Clone)]
pub struct SimulatedSite {
    /// The sensors (scan paths `scans/{name}.csv`, relative), reference = the first, no pairs.
    pub site: Site,
    /// One scan per sensor.
    pub scans: Vec<Scan>,
    /// Each sensor's true pose in the scenario's world frame.
    pub world_from_sensor: Vec<Pose2>,
}

/// `pose` moved `error_m` in a random direction and turned `error_deg` either way: a rough pose,
/// as a tape measure or a floor plan gives it.
pub fn displaced(pose: &Pose2, (error_m, error_deg): (f64, f64), rng: &mut impl Rng) -> Pose2 {
    let direction = rng.random_range(0.0..std::f64::consts::TAU);
    let turn = if rng.random_bool(0.5) {
        error_deg
    } else {
        -error_deg
    };
    Pose2::new(
        pose.x + error_m * direction.cos(),
        pose.y + error_m * direction.sin(),
        pose.theta + turn.to_radians(),
    )
}

/// Rough poses for every sensor of a simulated site, each [`displaced`] by `error` (seeded),
/// searched within the site file's default radius and turn.
pub fn rough_poses(
    sim: &SimulatedSite,
    error: (f64, f64),
    seed: u64,
) -> Vec<crate::register::Region> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    sim.world_from_sensor
        .iter()
        .map(|truth| crate::register::Region {
            around: displaced(truth, error, &mut rng),
            radius_m: super::site::NEAR_RADIUS_M,
            turn_deg: super::site::NEAR_TURN_DEG,
        })
        .collect()
}

/// One scan per sensor of `scenario` (see the module docs).
pub fn simulate_site(scenario: &Scenario, options: &SimulateOptions) -> SimulatedSite {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mounts = mounts(scenario.sensors.len(), options.tilted, &mut rng);
    let origins = scenario.sensors.iter().map(|(_, p)| Point::new(p.x, p.y));
    let people = People::new(options.people, PERSON_RADIUS_M)
        .keeping_away_from(origins, PERSON_KEEP_AWAY_M)
        .sample(&scenario.world, &mut rng);
    let scans = scenario
        .sensors
        .iter()
        .zip(&mounts)
        .map(|((_, pose), mount)| {
            simulate_mounted_scan(
                &scenario.world,
                pose,
                mount,
                &options.model,
                &people,
                &mut rng,
            )
        })
        .collect();
    let sensors = scenario
        .sensors
        .iter()
        .zip(&mounts)
        .map(|((name, _), mount)| SensorSpec {
            height_m: mount.height_m,
            pitch_rad: mount.pitch_rad,
            ..SensorSpec::level(name.clone(), PathBuf::from(format!("scans/{name}.csv")))
        })
        .collect();
    SimulatedSite {
        site: Site {
            sensors,
            reference: 0,
            pairs: Vec::new(),
            params: SiteParams::default(),
        },
        scans,
        world_from_sensor: scenario.sensors.iter().map(|(_, p)| *p).collect(),
    }
}

/// `count` mountings: level (drawing nothing from `rng`), or tilted, each with a height in
/// [`TILTED_HEIGHT_M`] and a pitch (nose down) in [`TILTED_PITCH_DEG`], uniform.
pub fn mounts(count: usize, tilted: bool, rng: &mut impl Rng) -> Vec<Mount> {
    let (h0, h1) = TILTED_HEIGHT_M;
    let (p0, p1) = TILTED_PITCH_DEG;
    (0..count)
        .map(|_| {
            if tilted {
                Mount {
                    height_m: Some(rng.random_range(h0..=h1)),
                    pitch_rad: rng.random_range(p0..=p1).to_radians(),
                }
            } else {
                Mount::LEVEL
            }
        })
        .collect()
}

/// One scan of `world` from a sensor at `world_from_sensor` (its horizontal pose) mounted as
/// `mount` (see the module docs; a level mount gives what `simulate_scan` gives).
///
/// # Panics
/// If `model` fails [`SensorModel::validate`].
pub fn simulate_mounted_scan(
    world: &World,
    world_from_sensor: &Pose2,
    mount: &Mount,
    model: &SensorModel,
    people: &[Circle],
    rng: &mut impl Rng,
) -> Scan {
    if let Err(e) = model.validate() {
        panic!("simulate_mounted_scan: invalid sensor model: {e}");
    }
    let origin = Point::new(world_from_sensor.x, world_from_sensor.y);
    let (sin_phi, cos_phi) = mount.pitch_rad.sin_cos();
    let ranges = model
        .bearings_rad()
        .iter()
        .map(|&theta| {
            let u: f64 = rng.random();
            let n: f64 = rng.sample(StandardNormal);
            let (s, c) = theta.sin_cos();
            let horizontal = (c * c * cos_phi * cos_phi + s * s).sqrt();
            let bearing = s.atan2(c * cos_phi);
            let direction = unit(world_from_sensor.theta + bearing);
            let drop = c * sin_phi;
            let floor = match mount.height_m {
                Some(h) if drop > 0.0 => Some(h / drop),
                _ => None,
            };
            // Ranges along the beam; the world is traced horizontally.
            let d = match world.trace(&origin, &direction, model.max_range_m * horizontal, people) {
                Trace::Hit(r_h) => {
                    let wall = r_h / horizontal;
                    Some(floor.map_or(wall, |f| wall.min(f)))
                }
                // An unknown cell of a map grid: nothing is seen beyond it, so only a floor
                // before it returns (not one behind it, through space nobody mapped).
                Trace::Blocked(r_h) => floor.filter(|&f| f * horizontal < r_h),
                Trace::Clear => floor.filter(|&f| f <= model.max_range_m),
            };
            match d {
                Some(d) if u >= model.dropout_probability => d + model.sigma_at(d) * n,
                _ => f64::NAN,
            }
        })
        .collect();
    Scan::uniform(
        -model.fov_rad / 2.0,
        model.increment_rad(),
        ranges,
        model.min_range_m,
        model.max_range_m,
    )
    .expect("a validated sensor model gives a valid scan")
}

/// Each sensor's placement error against the truth, (translation [m], heading [rad]); `None`
/// where it is not placed. The map's world frame is sensor `reference`'s frame.
pub fn placement_errors(
    map: &MergedMap,
    reference: usize,
    world_from_sensor: &[Pose2],
) -> Vec<Option<(f64, f64)>> {
    let ref_from_world = world_from_sensor[reference].inverse();
    map.placements
        .iter()
        .zip(world_from_sensor)
        .map(|(p, truth)| {
            p.world_from_sensor
                .map(|estimate| estimate.distance_to(&(ref_from_world * *truth)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Cell, OccupancyGrid};

    #[test]
    fn a_tilted_beam_into_unmapped_space_returns_no_floor_beyond_it() {
        // A 10 m × 1 m strip of 0.25 m cells: mapped free for the first 2 m, unknown after.
        let (cols, rows) = (40, 4);
        let cells = (0..rows)
            .flat_map(|_| (0..cols).map(|c| if c < 8 { Cell::Free } else { Cell::Unknown }))
            .collect();
        let grid = OccupancyGrid::new(cols, rows, 0.25, Pose2::IDENTITY, cells).unwrap();
        let world = World::from_grid(grid);
        let model = SensorModel {
            dropout_probability: 0.0,
            ..SensorModel::utm30lx()
        };
        let at = Pose2::new(0.5, 0.5, 0.0);
        let forward = model.bearings_rad().len() / 2;
        let scan_at = |pitch_deg: f64| {
            let mount = Mount {
                height_m: Some(1.0),
                pitch_rad: pitch_deg.to_radians(),
            };
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            simulate_mounted_scan(&world, &at, &mount, &model, &[], &mut rng).ranges_m()[forward]
        };
        // Pitched 5°, the forward beam would meet the floor 11.4 m out, behind 1.5 m of mapped
        // space and then unmapped space: no return (it was a floor hit at 11.4 m before).
        assert!(scan_at(5.0).is_nan(), "{}", scan_at(5.0));
        // Pitched 45°, it meets the floor 1 m out, inside the mapped free space.
        let d = scan_at(45.0);
        assert!((d - 2f64.sqrt()).abs() < 0.1, "{d}");
    }
}
