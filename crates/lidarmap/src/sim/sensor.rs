//! LIDAR sensor models and scan simulation.
//!
//! [`simulate_scan`] casts one ray per beam from a `world_from_sensor` pose. Beam i has bearing
//! θᵢ = −fov/2 + i·fov/(N − 1) in the sensor frame (x forward, y left, counter-clockwise), the
//! convention of [`Scan`]. Per beam, in this order:
//! 1. draw u ~ U[0, 1) and n ~ N(0, 1) (always both, so one beam's outcome never shifts the random
//!    stream of the next);
//! 2. cast into the world plus the transient circles (people); no hit within max range → `NaN`;
//! 3. range = true distance + σ(d)·n, σ = `sigma_near_m` below `near_far_boundary_m`, else
//!    `sigma_far_m`;
//! 4. u < `dropout_probability` → `NaN`; ranges outside [min, max] become `NaN` in [`Scan::new`].
//!
//! [`SensorModel::utm30lx`] is the project's model of the Hokuyo UTM-30LX-EW: the geometry (270°,
//! 1081 beams, 0.1–30 m) is the data sheet's; the noise (1σ = 10 mm under 10 m, 17 mm beyond) and
//! the 0.2 % dropout are the project's working figures for matte indoor surfaces. Real sensors
//! also show mixed pixels at depth edges and range bias on dark or shiny surfaces; neither is
//! modelled.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::geometry::{unit, Point, Pose2, Vector};
use crate::params::{check_closed, check_range};
use crate::scan::{Mount, Scan, View};
use crate::ParamError;

use super::world::{Circle, World};

/// Largest gap between a scanned point and what another sensor's ray meets for the point to count
/// as seen by that sensor, in [`scan_overlap`] [m].
const OVERLAP_TOLERANCE_M: f64 = 0.05;

/// A planar scanning range finder: field of view, beam count, range limits and noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorModel {
    /// Angle from the first beam to the last, centred on the sensor's x axis [rad].
    pub fov_rad: f64,
    /// Number of beams, evenly spaced over the field of view.
    pub beams: usize,
    /// Shortest range reported [m].
    pub min_range_m: f64,
    /// Longest range reported [m]; farther surfaces give no return.
    pub max_range_m: f64,
    /// Range noise standard deviation below `near_far_boundary_m` [m].
    pub sigma_near_m: f64,
    /// Range noise standard deviation from `near_far_boundary_m` on [m].
    pub sigma_far_m: f64,
    /// Distance where the noise changes from near to far [m].
    pub near_far_boundary_m: f64,
    /// Chance that a beam gives no return regardless of the scene, in [0, 1].
    pub dropout_probability: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self::utm30lx()
    }
}

impl SensorModel {
    /// Hokuyo UTM-30LX-EW: 270° (±135°), 1081 beams (0.25°), 0.1–30 m, σ 10 mm under 10 m and
    /// 17 mm beyond, 0.2 % dropout.
    pub fn utm30lx() -> Self {
        Self {
            fov_rad: 270f64.to_radians(),
            beams: 1081,
            min_range_m: 0.1,
            max_range_m: 30.0,
            sigma_near_m: 0.010,
            sigma_far_m: 0.017,
            near_far_boundary_m: 10.0,
            dropout_probability: 0.002,
        }
    }

    /// SICK LMS 2xx: 180° (±90°), 181 beams (1°), 0.1–50 m, σ 10 mm, no dropout.
    pub fn sick_lms() -> Self {
        Self {
            fov_rad: 180f64.to_radians(),
            beams: 181,
            min_range_m: 0.1,
            max_range_m: 50.0,
            sigma_near_m: 0.010,
            sigma_far_m: 0.010,
            near_far_boundary_m: 50.0,
            dropout_probability: 0.0,
        }
    }

    /// The same sensor with no range noise and no dropouts: exact ranges.
    pub fn noiseless(&self) -> Self {
        Self {
            sigma_near_m: 0.0,
            sigma_far_m: 0.0,
            dropout_probability: 0.0,
            ..self.clone()
        }
    }

    /// Angle between neighbouring beams [rad] (0 for a single beam).
    pub fn increment_rad(&self) -> f64 {
        if self.beams > 1 {
            self.fov_rad / (self.beams - 1) as f64
        } else {
            0.0
        }
    }

    /// The bearing of every beam in the sensor frame [rad], increasing.
    pub fn bearings_rad(&self) -> Vec<f64> {
        let step = self.increment_rad();
        (0..self.beams)
            .map(|i| -self.fov_rad / 2.0 + i as f64 * step)
            .collect()
    }

    /// Fails unless the field of view is in (0, 2π), there is a beam, 0 ≤ min < max range, the
    /// noise is non-negative and the dropout a probability.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range(
            "sensor.fov_rad",
            self.fov_rad,
            0.0,
            std::f64::consts::TAU - 1e-9,
        )?;
        check_range("sensor.beams", self.beams as f64, 0.0, 1e7)?;
        check_range("sensor.max_range_m", self.max_range_m, 0.0, 1e6)?;
        check_closed(
            "sensor.min_range_m",
            self.min_range_m,
            0.0,
            self.max_range_m,
        )?;
        if self.min_range_m >= self.max_range_m {
            return Err(ParamError {
                name: "sensor.min_range_m",
                value: self.min_range_m.to_string(),
                reason: "must be below max_range_m",
            });
        }
        check_closed("sensor.sigma_near_m", self.sigma_near_m, 0.0, 1e3)?;
        check_closed("sensor.sigma_far_m", self.sigma_far_m, 0.0, 1e3)?;
        check_closed(
            "sensor.near_far_boundary_m",
            self.near_far_boundary_m,
            0.0,
            1e6,
        )?;
        check_closed(
            "sensor.dropout_probability",
            self.dropout_probability,
            0.0,
            1.0,
        )
    }

    /// The noise standard deviation at true distance `d` [m].
    pub fn sigma_at(&self, d: f64) -> f64 {
        if d < self.near_far_boundary_m {
            self.sigma_near_m
        } else {
            self.sigma_far_m
        }
    }
}

/// One scan of `world` from a sensor at `world_from_sensor`, with `people` as extra round
/// obstacles.
///
/// # Panics
/// If `model` fails [`SensorModel::validate`].
pub fn simulate_scan(
    world: &World,
    world_from_sensor: &Pose2,
    model: &SensorModel,
    people: &[Circle],
    rng: &mut impl Rng,
) -> Scan {
    if let Err(e) = model.validate() {
        panic!("simulate_scan: invalid sensor model: {e}");
    }
    let origin = Point::new(world_from_sensor.x, world_from_sensor.y);
    let ranges = model
        .bearings_rad()
        .iter()
        .map(|&bearing| {
            // 1. Both draws, every beam.
            let u: f64 = rng.random();
            let n: f64 = rng.sample(StandardNormal);
            // 2.–4. Cast, add noise, drop out.
            let direction = unit(world_from_sensor.theta + bearing);
            match world.cast_with(&origin, &direction, model.max_range_m, people) {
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

/// The fraction of scan A's returns that sensor B also sees: points within B's field of view and
/// range whose ray from B reaches them unobstructed (within 5 cm), on the face A saw (walls are
/// lines, opaque from both sides: B behind the wall sees its other face, not what A saw).
/// 0 when A has no returns. People are not considered.
pub fn scan_overlap(
    world: &World,
    world_from_a: &Pose2,
    scan_a: &Scan,
    world_from_b: &Pose2,
    model_b: &SensorModel,
) -> f64 {
    let a_points = scan_a
        .bearings_rad()
        .iter()
        .zip(scan_a.ranges_m())
        .filter(|(_, range)| range.is_finite())
        .map(|(bearing, range)| Point::from(unit(*bearing) * *range));
    let b = Sight::new(world_from_b, &Mount::LEVEL, model_b, 0.0);
    overlap_of(world, world_from_a, a_points, &b)
}

/// [`scan_overlap`] for mounted sensors: the fraction of A's view (its wall points in the
/// horizontal plane, floor hits dropped, as [`View`] gives them) that B, mounted as `mount_b`,
/// also keeps: within its projected field of view and range, unobstructed, on the same face, and
/// met by B's tilted beam above `floor_margin_m` (a pitched sensor's beams reach the floor, and
/// what lies beyond is out of its sight).
pub fn mounted_scan_overlap(
    world: &World,
    world_from_a: &Pose2,
    view_a: &View,
    world_from_b: &Pose2,
    mount_b: &Mount,
    model_b: &SensorModel,
    floor_margin_m: f64,
) -> f64 {
    let b = Sight::new(world_from_b, mount_b, model_b, floor_margin_m);
    overlap_of(world, world_from_a, view_a.points.iter().copied(), &b)
}

/// What sensor B can see, for the overlap.
struct Sight<'a> {
    world_from_b: &'a Pose2,
    b_from_world: Pose2,
    mount: &'a Mount,
    model: &'a SensorModel,
    floor_margin_m: f64,
    /// Largest |bearing| of B's beams projected to the horizontal plane [rad].
    half_fov: f64,
}

impl<'a> Sight<'a> {
    fn new(
        world_from_b: &'a Pose2,
        mount: &'a Mount,
        model: &'a SensorModel,
        floor_margin_m: f64,
    ) -> Sight<'a> {
        let half = model.fov_rad / 2.0;
        let half_fov = if mount.pitch_rad == 0.0 {
            half
        } else {
            half.sin().atan2(half.cos() * mount.pitch_rad.cos())
        };
        Sight {
            world_from_b,
            b_from_world: world_from_b.inverse(),
            mount,
            model,
            floor_margin_m,
            half_fov,
        }
    }

    /// True when B's beam toward `p_b` (B's horizontal frame, `d` from B) could return it: in
    /// the field of view, in range, and above the floor margin where the beam gets there.
    fn in_reach(&self, p_b: &Point, d: f64) -> bool {
        let beta = p_b.y.atan2(p_b.x);
        if beta.abs() > self.half_fov {
            return false;
        }
        if self.mount.pitch_rad == 0.0 && self.mount.height_m.is_none() {
            return d >= self.model.min_range_m && d <= self.model.max_range_m;
        }
        // The beam θ whose horizontal bearing is β: tan β = tan θ / cos φ.
        let (sin_phi, cos_phi) = self.mount.pitch_rad.sin_cos();
        let theta = (beta.sin() * cos_phi).atan2(beta.cos());
        let (s, c) = theta.sin_cos();
        let horizontal = (c * c * cos_phi * cos_phi + s * s).sqrt();
        let slant = d / horizontal;
        if slant < self.model.min_range_m || slant > self.model.max_range_m {
            return false;
        }
        match self.mount.height_m {
            Some(h) => h - slant * c * sin_phi >= self.floor_margin_m,
            None => true,
        }
    }
}

/// The share of `a_points` (A's horizontal frame) that B sees.
fn overlap_of(
    world: &World,
    world_from_a: &Pose2,
    a_points: impl Iterator<Item = Point>,
    b: &Sight,
) -> f64 {
    let origin_b = Point::new(b.world_from_b.x, b.world_from_b.y);
    let (mut valid, mut seen) = (0usize, 0usize);
    for p_a in a_points {
        valid += 1;
        let p_world = world_from_a.transform_point(&p_a);
        let p_b = b.b_from_world.transform_point(&p_world);
        let d = p_b.coords.norm();
        if !b.in_reach(&p_b, d) {
            continue;
        }
        let direction = (p_world - origin_b) / d;
        let hit = world.cast(&origin_b, &direction, b.model.max_range_m);
        if hit.is_some_and(|t| t >= d - OVERLAP_TOLERANCE_M)
            && same_side(world, &world_from_a.translation(), &p_world, &origin_b)
        {
            seen += 1;
        }
    }
    if valid == 0 {
        0.0
    } else {
        seen as f64 / valid as f64
    }
}

/// True when B sees the face of the surface at `p` that A saw: the point a little in front of
/// `p` toward A is in B's line of sight.
fn same_side(world: &World, a: &Vector, p: &Point, b: &Point) -> bool {
    let toward_a = a - p.coords;
    let len = toward_a.norm();
    if len <= FACE_OFFSET_M {
        return true;
    }
    let front = p + toward_a * (FACE_OFFSET_M / len);
    let to_front = front - b;
    let d = to_front.norm();
    if d <= 1e-9 {
        return true;
    }
    world
        .cast(b, &(to_front / d), d)
        .is_none_or(|t| t >= d - 1e-6)
}

/// How far in front of a surface [`same_side`] looks [m]: more than the range noise, less than
/// the gap to the nearest other surface.
const FACE_OFFSET_M: f64 = 0.1;
