//! Beams → points in the horizontal plane (eq. 1 and eq. 16), and floor-hit removal (§4.1).
//!
//! A level sensor gives pᵢ = (dᵢ cos θᵢ, dᵢ sin θᵢ) (eq. 1). A sensor pitched by φ about its y axis
//! gives, projected to the horizontal plane through it, pᵢ = (dᵢ cos θᵢ cos φ, dᵢ sin θᵢ) (eq. 16),
//! and the hit lies at height zᵢ = h − dᵢ cos θᵢ sin φ above the floor. **Sign:** positive pitch
//! tilts the sensor's x axis down toward the floor (nose down), so forward beams of a sensor at
//! height h with φ > 0 reach the floor at range h / sin φ. Hits with zᵢ below the floor margin are
//! floor, not walls, and are dropped when the height is known.

use crate::geometry::Point;
use crate::scan::Scan;
use serde::{Deserialize, Serialize};

/// How a sensor is mounted: height above the floor and pitch about its y axis.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Mount {
    /// Height of the optical centre above the floor [m]; `None` when unknown (no floor removal).
    pub height_m: Option<f64>,
    /// Tilt about the sensor's y axis, positive nose down [rad].
    pub pitch_rad: f64,
}

impl Mount {
    /// A level sensor at unknown height.
    pub const LEVEL: Mount = Mount {
        height_m: None,
        pitch_rad: 0.0,
    };
    /// Largest mounting height accepted [m].
    pub const MAX_HEIGHT_M: f64 = 100.0;
    /// Largest |pitch| accepted [deg]: steeper sensors see the floor, not the walls.
    pub const MAX_PITCH_DEG: f64 = 60.0;

    /// A mounting height [m], or why it is not one.
    pub fn check_height(height_m: f64) -> Result<f64, String> {
        if height_m > 0.0 && height_m <= Self::MAX_HEIGHT_M {
            Ok(height_m)
        } else {
            Err(format!(
                "{height_m} m is not in (0, {}] m",
                Self::MAX_HEIGHT_M
            ))
        }
    }

    /// A pitch [deg] as radians, or why it is not one.
    pub fn check_pitch_deg(pitch_deg: f64) -> Result<f64, String> {
        if (-Self::MAX_PITCH_DEG..=Self::MAX_PITCH_DEG).contains(&pitch_deg) {
            Ok(pitch_deg.to_radians())
        } else {
            Err(format!(
                "{pitch_deg}° is not in [−{0}, {0}]°",
                Self::MAX_PITCH_DEG
            ))
        }
    }
}

/// A scan as registration sees it: valid points in the horizontal plane, in scan order, plus the
/// projected bearing and horizontal range of every beam for free-space reasoning.
#[derive(Debug, Clone)]
pub struct View {
    /// Valid points in the sensor's horizontal frame [m], in scan order.
    pub points: Vec<Point>,
    /// For each point, the index of the beam it came from.
    pub beam_of_point: Vec<u32>,
    /// Every beam's bearing projected to the horizontal plane [rad], increasing.
    pub beam_bearing_rad: Vec<f64>,
    /// Every beam's horizontal range to the surface it hit [m]; `NaN` for no return or a
    /// dropped floor hit.
    pub beam_range_m: Vec<f64>,
    /// How far each beam is known to have travelled through free space, horizontally [m]: its
    /// range for a return, and for a floor hit the horizontal distance to where it met the floor
    /// (no wall stood before it: walls are vertical); `NaN` for no return.
    pub free_range_m: Vec<f64>,
    /// Longest horizontal range a beam can report [m].
    pub max_range_m: f64,
    /// Median spacing of adjacent bearings [rad].
    pub bearing_step_rad: f64,
    /// Returns dropped as floor hits.
    pub floor_hits: usize,
    /// The sensor's pitch, φ of eq. 16 [rad]: 0 for a level sensor.
    pub pitch_rad: f64,
}

impl View {
    /// Projects `scan` for a sensor mounted as `mount` (eq. 16); hits lower than
    /// `floor_margin_m` above the floor are dropped when the height is known.
    pub fn new(scan: &Scan, mount: &Mount, floor_margin_m: f64) -> View {
        let (sin_phi, cos_phi) = mount.pitch_rad.sin_cos();
        let n = scan.len();
        let mut points = Vec::with_capacity(n);
        let mut beam_of_point = Vec::with_capacity(n);
        let mut beam_bearing_rad = Vec::with_capacity(n);
        let mut beam_range_m = Vec::with_capacity(n);
        let mut free_range_m = Vec::with_capacity(n);
        let mut floor_hits = 0;
        for (i, (&theta, &d)) in scan.bearings_rad().iter().zip(scan.ranges_m()).enumerate() {
            let (s, c) = theta.sin_cos();
            beam_bearing_rad.push(s.atan2(c * cos_phi));
            if !d.is_finite() {
                beam_range_m.push(f64::NAN);
                free_range_m.push(f64::NAN);
                continue;
            }
            // Equation (16); with φ = 0 it is equation (1).
            let p = Point::new(d * c * cos_phi, d * s);
            let range = p.coords.norm();
            free_range_m.push(range);
            if let Some(h) = mount.height_m {
                let z = h - d * c * sin_phi;
                if z < floor_margin_m {
                    floor_hits += 1;
                    beam_range_m.push(f64::NAN);
                    continue;
                }
            }
            beam_range_m.push(range);
            points.push(p);
            beam_of_point.push(i as u32);
        }
        let mut steps: Vec<f64> = beam_bearing_rad.windows(2).map(|w| w[1] - w[0]).collect();
        let bearing_step_rad = if steps.is_empty() {
            0.0
        } else {
            let mid = steps.len() / 2;
            *steps.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        View {
            points,
            beam_of_point,
            beam_bearing_rad,
            beam_range_m,
            free_range_m,
            max_range_m: scan.max_range_m(),
            bearing_step_rad,
            floor_hits,
            pitch_rad: mount.pitch_rad,
        }
    }

    /// A level view of a scan (eq. 1), nothing dropped.
    pub fn level(scan: &Scan) -> View {
        View::new(scan, &Mount::LEVEL, 0.0)
    }

    /// Number of valid points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no beam returned.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The first and last beam bearing [rad].
    pub fn bearing_limits(&self) -> (f64, f64) {
        (
            self.beam_bearing_rad[0],
            self.beam_bearing_rad[self.beam_bearing_rad.len() - 1],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn a_beam_without_return_bounds_no_free_space() {
        let scan = Scan::new(vec![0.0, 0.1], vec![f64::NAN, 2.0], 0.1, 30.0).unwrap();
        let v = View::level(&scan);
        assert!(v.beam_range_m[0].is_nan() && v.free_range_m[0].is_nan());
        assert_eq!(v.free_range_m[1], v.beam_range_m[1]);
    }

    #[test]
    fn level_points_follow_eq1() {
        let scan = Scan::new(vec![0.0, FRAC_PI_2], vec![2.0, 3.0], 0.1, 30.0).unwrap();
        let v = View::level(&scan);
        assert!((v.points[0] - Point::new(2.0, 0.0)).norm() < 1e-12);
        assert!((v.points[1] - Point::new(0.0, 3.0)).norm() < 1e-12);
        assert_eq!(v.beam_of_point, vec![0, 1]);
    }

    #[test]
    fn pitched_points_follow_eq16_and_floor_hits_drop() {
        // Pitched 30° nose down at 1 m: the forward beam hits the floor at d = 1 / sin 30° = 2 m.
        let phi = 30f64.to_radians();
        let mount = Mount {
            height_m: Some(1.0),
            pitch_rad: phi,
        };
        let scan = Scan::new(vec![0.0, FRAC_PI_2], vec![2.0, 3.0], 0.1, 30.0).unwrap();
        let v = View::new(&scan, &mount, 0.05);
        assert_eq!(v.floor_hits, 1);
        assert_eq!(v.points.len(), 1);
        // The floor hit is no surface, but its beam crossed free space for 2·cos 30° = 1.73 m.
        assert!(v.beam_range_m[0].is_nan());
        assert!((v.free_range_m[0] - 2.0 * phi.cos()).abs() < 1e-12);
        assert_eq!(v.free_range_m[1], 3.0);
        // The sideways beam is unaffected by pitch: (0, 3).
        assert!((v.points[0] - Point::new(0.0, 3.0)).norm() < 1e-12);
        // A shorter forward hit (a wall at 1.5 m slant range) projects to 1.5·cos 30°.
        let scan = Scan::new(vec![0.0], vec![1.5], 0.1, 30.0).unwrap();
        let v = View::new(&scan, &mount, 0.05);
        assert!((v.points[0].x - 1.5 * phi.cos()).abs() < 1e-12);
    }
}
