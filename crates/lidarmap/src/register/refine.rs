//! Local refinement: robust symmetric point-to-line ICP on both scans' raw points.
//!
//! Not in the paper, whose pose is quantised by its features. Starting from a hypothesis, it
//! minimises, over the pose (t, θ) of B in A's frame,
//!
//!   Σ_{q∈B} ρ(n_pᵀ(R q + t − p)) + Σ_{p∈A} ρ(m_qᵀ(Rᵀ(p − t) − q)),
//!
//! where each point's partner is its nearest neighbour in the other scan (within a gate that
//! shrinks over the iterations, and on the face of the partner's surface that the partner's
//! sensor saw: `same_face`), n and m are the partners' surface normals (points without a
//! surface are skipped) and ρ is the Cauchy loss with scale c, weight w(r) = 1/(1 + (r/c)²).
//! Using both directions makes the answer symmetric: refining B onto A and A onto B give inverse
//! poses. Gauss–Newton steps with a little Levenberg damping, so a degenerate direction (a bare
//! corridor) does not explode but shows up in the covariance.
//!
//! The covariance is σ̂²·H⁻¹ at the solution, with H = Σ w JᵀJ over the final correspondences
//! and σ̂² = Σ w r² / (Σ w − 3) — it assumes independent point noise, so treat it as a lower bound
//! where errors correlate (mis-calibrated range, warped walls).
//!
//! Complexity: O(k·n log n) for k iterations over n (subsampled) points.

use crate::geometry::{perp, Point, Pose2, Vector};
use crate::params::check_range;
use crate::register::prepared::PreparedScan;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Parameters of [`refine`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineParams {
    /// Most Gauss–Newton iterations [-].
    pub max_iterations: usize,
    /// Correspondence gate at the first iteration [m]: the largest start error it can fix.
    pub initial_gate_m: f64,
    /// Correspondence gate it shrinks to [m].
    pub final_gate_m: f64,
    /// Scale c of the Cauchy loss [m]. Smaller: more robust, slower to converge.
    pub robust_scale_m: f64,
    /// Points used per scan (evenly subsampled) [-].
    pub max_points: usize,
    /// Stop when a step moves less than this [m] …
    pub converged_m: f64,
    /// … and turns less than this [deg].
    pub converged_deg: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            initial_gate_m: 0.6,
            final_gate_m: 0.12,
            robust_scale_m: 0.04,
            max_points: 700,
            converged_m: 1e-5,
            converged_deg: 1e-4,
        }
    }
}

impl RefineParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        check_range(
            "refine.max_iterations",
            self.max_iterations as f64,
            -1e-12,
            1e5,
        )?;
        check_range("refine.initial_gate_m", self.initial_gate_m, 0.0, 100.0)?;
        check_range("refine.final_gate_m", self.final_gate_m, 0.0, 100.0)?;
        check_range("refine.robust_scale_m", self.robust_scale_m, 0.0, 10.0)?;
        check_range("refine.max_points", self.max_points as f64, 2.5, 1e7)?;
        check_range("refine.converged_m", self.converged_m, 0.0, 1.0)?;
        check_range("refine.converged_deg", self.converged_deg, 0.0, 10.0)
    }
}

/// What [`refine`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// The refined pose of B in A's frame.
    pub a_from_b: Pose2,
    /// Covariance of (x [m], y [m], θ [rad]).
    pub covariance: Matrix3<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Correspondences in the last iteration, both directions.
    pub correspondences: usize,
    /// Weighted RMS of the last residuals [m].
    pub rms_m: f64,
}

/// Refines `a_from_b` by robust symmetric point-to-line ICP.
pub fn refine(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    params: &RefineParams,
) -> Refinement {
    let mut pose = *a_from_b;
    let mut last = Normal::default();
    let mut iterations = 0;
    let shrink = if params.max_iterations > 1 {
        (params.final_gate_m / params.initial_gate_m)
            .powf(1.0 / (0.5 * params.max_iterations as f64).max(1.0))
    } else {
        1.0
    };
    let mut gate = params.initial_gate_m;
    let mut previous: Option<Vector3<f64>> = None;
    for _ in 0..params.max_iterations {
        iterations += 1;
        last = accumulate(a, b, &pose, gate, params);
        if last.count < 3 {
            break;
        }
        let damped = last.h + Matrix3::identity() * (1e-9 * last.h.trace()).max(1e-12);
        let Some(delta) = damped.lu().solve(&(-last.g)) else {
            break;
        };
        pose = Pose2::new(pose.x + delta.x, pose.y + delta.y, pose.theta + delta.z);
        let moved = delta.x.hypot(delta.y) < params.converged_m
            && delta.z.abs() < params.converged_deg.to_radians();
        let at_final_gate = gate <= params.final_gate_m * 1.0001;
        gate = (gate * shrink).max(params.final_gate_m);
        if moved && at_final_gate {
            break;
        }
        // Two correspondence sets, each pulling the pose toward the other: the steps flip back
        // and forth and never shrink. The answer is between them.
        if at_final_gate && previous.is_some_and(|p: Vector3<f64>| reverses(&delta, &p)) {
            pose = Pose2::new(
                pose.x - 0.5 * delta.x,
                pose.y - 0.5 * delta.y,
                pose.theta - 0.5 * delta.z,
            );
            break;
        }
        previous = at_final_gate.then_some(delta);
    }
    let dof = (last.weight - 3.0).max(1.0);
    let sigma2 = last.weighted_sq / dof;
    let covariance = last
        .h
        .try_inverse()
        .map(|inv| inv * sigma2)
        .unwrap_or_else(|| Matrix3::from_diagonal_element(f64::INFINITY));
    Refinement {
        a_from_b: pose,
        covariance,
        iterations,
        correspondences: last.count,
        rms_m: if last.weight > 0.0 {
            (last.weighted_sq / last.weight).sqrt()
        } else {
            f64::NAN
        },
    }
}

/// The information Σ w JᵀJ of the refinement's residuals at `a_from_b` with a correspondence
/// gate of `gate_m` (one iteration's, on at most `params.max_points` points per scan): how well
/// the scans pin each direction of the pose there.
pub(crate) fn information(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    gate_m: f64,
    params: &RefineParams,
) -> Matrix3<f64> {
    accumulate(a, b, a_from_b, gate_m, params).h
}

/// True when the step `delta` (x, y, θ) undoes `previous`: their sum is a tenth of either, with
/// a heading counted at a lever of 1 m.
fn reverses(delta: &Vector3<f64>, previous: &Vector3<f64>) -> bool {
    let size = delta.norm().min(previous.norm());
    size > 0.0 && (delta + previous).norm() <= 0.1 * size
}

/// The normal equations of one iteration.
#[derive(Debug, Clone, Copy)]
struct Normal {
    h: Matrix3<f64>,
    g: Vector3<f64>,
    weighted_sq: f64,
    weight: f64,
    count: usize,
}

impl Default for Normal {
    fn default() -> Self {
        Normal {
            h: Matrix3::zeros(),
            g: Vector3::zeros(),
            weighted_sq: 0.0,
            weight: 0.0,
            count: 0,
        }
    }
}

impl Normal {
    #[inline]
    fn add(&mut self, j: Vector3<f64>, r: f64, c: f64) {
        let w = 1.0 / (1.0 + (r / c).powi(2));
        self.h += j * j.transpose() * w;
        self.g += j * (w * r);
        self.weighted_sq += w * r * r;
        self.weight += w;
        self.count += 1;
    }
}

/// Residuals and Jacobians of both directions at `a_from_b`, with (tx, ty, θ) as parameters.
fn accumulate(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    gate: f64,
    params: &RefineParams,
) -> Normal {
    let rot = a_from_b.rotation();
    let t = a_from_b.translation();
    // The loss widens with the gate, so far-off correspondences still pull in early iterations.
    let c = params.robust_scale_m.max(gate / 6.0);
    let mut ne = Normal::default();
    // B → A: r = nᵀ(R q + t − p); ∂r/∂t = n, ∂r/∂θ = nᵀ·perp(R q).
    let stride_b = b.view.points.len().div_ceil(params.max_points).max(1);
    for (j, q) in b.view.points.iter().enumerate().step_by(stride_b) {
        let rq = rot.apply(&q.coords);
        let qa = Point::from(rq + t);
        let Some((i, d2)) = a.nearest(&qa) else {
            continue;
        };
        let Some(n) = a.normals[i].filter(|_| d2 <= (gate + a.spacing_m[i]).powi(2)) else {
            continue;
        };
        let q_normal = b.normals[j].map(|m| rot.apply(&m));
        if !same_face(&n, &a.view.points[i].coords, q_normal, &rq) {
            continue;
        }
        let r = n.dot(&(qa - a.view.points[i]));
        if r.abs() > gate {
            continue;
        }
        ne.add(Vector3::new(n.x, n.y, n.dot(&perp(&rq))), r, c);
    }
    // A → B: with n' = R m and partner q, r = n'ᵀ(p − t − R q);
    // ∂r/∂t = −n', ∂r/∂θ = perp(n')ᵀ(p − t) (n'ᵀR q = mᵀq does not depend on θ).
    let stride_a = a.view.points.len().div_ceil(params.max_points).max(1);
    for (i, p) in a.view.points.iter().enumerate().step_by(stride_a) {
        let pb = Point::from(rot.apply_inverse(&(p.coords - t)));
        let Some((k, d2)) = b.nearest(&pb) else {
            continue;
        };
        let Some(m) = b.normals[k].filter(|_| d2 <= (gate + b.spacing_m[k]).powi(2)) else {
            continue;
        };
        let n: Vector = rot.apply(&m);
        let rq = rot.apply(&b.view.points[k].coords);
        if !same_face(&n, &rq, a.normals[i], &p.coords) {
            continue;
        }
        let r = n.dot(&(p.coords - t - rq));
        if r.abs() > gate {
            continue;
        }
        ne.add(
            Vector3::new(-n.x, -n.y, perp(&n).dot(&(p.coords - t))),
            r,
            c,
        );
    }
    ne
}

/// Least cosine between the faces of a correspondence's two surfaces, each turned toward its
/// own sensor [-]: 37°. Noisy normals of one surface differ by a few degrees; a wall's end
/// against the wall across a corner differs by 90°. (From the exact truth, over the simulated
/// pairs of seeds 2–5 at over 20 % overlap, the refinement drifts more than 5 cm away in 35 of
/// 444 without the face test, in 21 at a cosine of 0.5, 16 at 0.7, 15 at 0.8, 16 at 0.87.)
const MIN_FACE_COS: f64 = 0.8;

/// True when a point of one scan (the source) may lie on the face of a surface the other (the
/// destination) measured: the face the destination's sensor saw. `n` is the destination
/// surface's normal at the partner, `from_dst` the partner's offset from the destination sensor;
/// `src_normal` is the source point's own normal, if it has one, and `from_src` its offset from
/// the source sensor; all four in the same axes.
///
/// Turned toward their own sensors, the two normals of one face point the same way (within
/// `MIN_FACE_COS`); a source point without a normal only needs its sensor on the destination
/// sensor's side of the surface. The consistency test's agreement asks the same (a wall's two
/// faces are two surfaces), and so must the refinement: otherwise the sensors on either side of a
/// partition pull the faces a wall's thickness together, and a wall's end pulls at the wall
/// across a corner.
#[inline]
fn same_face(n: &Vector, from_dst: &Vector, src_normal: Option<Vector>, from_src: &Vector) -> bool {
    let toward_dst = if n.dot(from_dst) < 0.0 { *n } else { -*n };
    match src_normal {
        Some(m) => {
            let toward_src = if m.dot(from_src) < 0.0 { m } else { -m };
            toward_dst.dot(&toward_src) >= MIN_FACE_COS
        }
        None => toward_dst.dot(from_src) <= 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::test_pairs::simulated_pair;
    use crate::sim::World;

    #[test]
    fn a_face_is_the_side_its_sensor_saw() {
        // A wall along x = 2, seen from the origin (its normal either way round).
        let n = Vector::new(-1.0, 0.0);
        let partner = Vector::new(2.0, 0.5);
        for n in [n, -n] {
            // Another sensor at (1, 3) sees the same face: its point (2, 0.3) lies 2.7 m away
            // along (1, -2.7); normals of that face, either sign, within 37° of each other.
            let from_src = Vector::new(1.0, -2.7);
            let m = Vector::new(1.0, 0.3).normalize();
            assert!(same_face(&n, &partner, Some(m), &from_src));
            assert!(same_face(&n, &partner, Some(-m), &from_src));
            assert!(same_face(&n, &partner, None, &from_src));
            // A sensor at (3, 3), beyond the wall, sees its other face.
            let from_src = Vector::new(-1.0, -2.7);
            assert!(!same_face(&n, &partner, Some(m), &from_src));
            assert!(!same_face(&n, &partner, None, &from_src));
            // A surface across a corner (its normal along y) is another face.
            let across = Vector::new(0.0, 1.0);
            assert!(!same_face(
                &n,
                &partner,
                Some(across),
                &Vector::new(1.0, -2.7)
            ));
        }
    }

    #[test]
    fn the_faces_of_a_partition_seen_from_either_side_do_not_pull_together() {
        // A 10 × 6 m room split at x = 5 by a partition 0.3 m thick, open above y = 4: A in the
        // west half facing east, B in the east half facing west. Each sees its own face of the
        // partition, 4 m long and 0.3 m from the other's; what they share is the north wall and
        // what each sees of the other half through the opening.
        let mut world = World::new();
        world.add_rectangle(Point::new(0.0, 0.0), Point::new(10.0, 6.0));
        world.add_rectangle(Point::new(4.85, 0.0), Point::new(5.15, 4.0));
        let (a, b, truth) = simulated_pair(
            &world,
            &Pose2::new(1.0, 3.0, 0.0),
            &Pose2::new(9.0, 3.0, std::f64::consts::PI),
            5,
        );
        let refined = refine(&a, &b, &truth, &RefineParams::default()).a_from_b;
        let (dt, dr) = refined.distance_to(&truth);
        assert!(dt < 0.02 && dr < 0.2f64.to_radians(), "{dt} m, {dr} rad");
    }

    #[test]
    fn a_step_undoing_the_last_is_a_reversal() {
        let p = Vector3::new(1e-4, -2e-4, 3e-5);
        assert!(reverses(&(-p), &p));
        assert!(reverses(&(-p * 1.05), &p));
        assert!(!reverses(&p, &p));
        assert!(!reverses(&(-p * 0.5), &p));
        assert!(!reverses(&Vector3::new(1e-4, 2e-4, 3e-5), &p));
        assert!(!reverses(&Vector3::zeros(), &Vector3::zeros()));
    }
}
