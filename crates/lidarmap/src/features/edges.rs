//! Edge points (§3.3.3): corners and spikes, plus the ends of every group.
//!
//! For each point pᵢ of a group, φᵢ is the angle between pᵢ→pᵢ₋ₖ and pᵢ→pᵢ₊ₖ; the point is an
//! edge point when |φᵢ| ≤ T_phi (a straight wall gives φ ≈ 180°, a room corner 90°, a spike
//! near 0°). The first and last point of every group are edge points too.
//!
//! Departures from the paper, all against noise and viewpoint artefacts:
//! - k is not 1: the neighbours are the first points at least `support_m` away along the scan,
//!   so 1 cm range noise between beams 1 cm apart does not make every point a "corner";
//! - of a run of consecutive points under T_phi only the sharpest is kept (non-maximum
//!   suppression), so one corner gives one edge point;
//! - a group end is kept only where it is a property of the world: not where the scan's field of
//!   view ends, and not where a nearer object hides the rest of the surface (the shadowed end
//!   moves with the viewpoint and would match nothing).
//!
//! Complexity: O(n · s) for s points within the support distance.

use crate::features::{EdgeKind, EdgePoint, Group};
use crate::geometry::{cross, Point};
use crate::params::check_range;
use crate::scan::View;
use serde::{Deserialize, Serialize};

/// Parameters of [`extract_edge_points`] (§3.3.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeParams {
    /// Largest angle at a point that makes it an edge point, T_phi [deg]. Larger: more, weaker
    /// corners.
    pub t_phi_deg: f64,
    /// Distance to the neighbours that define the angle at a point [m].
    pub support_m: f64,
    /// A group end is shadowed when the next beam returns this much nearer [m].
    pub shadow_margin_m: f64,
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self {
            t_phi_deg: 145.0,
            support_m: 0.15,
            shadow_margin_m: 0.2,
        }
    }
}

impl EdgeParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        check_range("features.edges.t_phi_deg", self.t_phi_deg, 0.0, 180.0)?;
        check_range("features.edges.support_m", self.support_m, 0.0, 10.0)?;
        check_range(
            "features.edges.shadow_margin_m",
            self.shadow_margin_m,
            0.0,
            100.0,
        )
    }
}

/// Edge points of every group (§3.3.3), in the view's frame, in scan order.
pub fn extract_edge_points(view: &View, groups: &[Group], params: &EdgeParams) -> Vec<EdgePoint> {
    let pts = &view.points;
    let t_phi = params.t_phi_deg.to_radians();
    let mut out = Vec::new();
    for g in groups {
        if g.last >= pts.len() {
            continue;
        }
        if is_world_end(view, g.first, -1, params) {
            out.push(edge(pts, g.first, EdgeKind::GroupEnd));
        }
        // The run of consecutive points under T_phi, and its sharpest point so far.
        let mut run_best: Option<(usize, f64)> = None;
        for i in (g.first + 1)..g.last {
            let phi = corner_angle(pts, i, g, params.support_m);
            match (phi, run_best) {
                (Some(phi), Some((_, best))) if phi <= t_phi => {
                    if phi < best {
                        run_best = Some((i, phi));
                    }
                }
                (Some(phi), None) if phi <= t_phi => run_best = Some((i, phi)),
                _ => {
                    if let Some((j, _)) = run_best.take() {
                        out.push(edge(pts, j, EdgeKind::Corner));
                    }
                }
            }
        }
        if let Some((j, _)) = run_best {
            out.push(edge(pts, j, EdgeKind::Corner));
        }
        if g.last != g.first && is_world_end(view, g.last, 1, params) {
            out.push(edge(pts, g.last, EdgeKind::GroupEnd));
        }
    }
    out
}

fn edge(pts: &[Point], index: usize, kind: EdgeKind) -> EdgePoint {
    EdgePoint {
        p: pts[index],
        index,
        kind,
    }
}

/// |φᵢ| [rad] between pᵢ→p_back and pᵢ→p_front, the first points `support` away inside the
/// group; `None` when the group ends first.
fn corner_angle(pts: &[Point], i: usize, g: &Group, support: f64) -> Option<f64> {
    let p = pts[i];
    let back = (g.first..i)
        .rev()
        .find(|&j| (pts[j] - p).norm() >= support)?;
    let front = ((i + 1)..=g.last).find(|&j| (pts[j] - p).norm() >= support)?;
    let (u, v) = (pts[back] - p, pts[front] - p);
    Some(cross(&u, &v).atan2(u.dot(&v)).abs())
}

/// True when the group end at point `i` (looking toward `step` = ±1 in beam order) is a property
/// of the world: the neighbouring beam exists and is not a nearer, occluding surface.
fn is_world_end(view: &View, i: usize, step: i64, params: &EdgeParams) -> bool {
    let beam = view.beam_of_point[i] as i64;
    let next = beam + step;
    if next < 0 || next >= view.beam_range_m.len() as i64 {
        return false; // the field of view ends here
    }
    let here = view.beam_range_m[beam as usize];
    let there = view.beam_range_m[next as usize];
    // A tilted beam that met the floor next door: the view ends here, not the surface, which may
    // go on beyond where the beams reach the floor.
    if there.is_nan() && view.free_range_m[next as usize].is_finite() {
        return false;
    }
    // A nearer return next door hides the rest of this surface; no return (open space, a
    // doorway) leaves a real end.
    !(there.is_finite() && there < here - params.shadow_margin_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan::Scan;

    /// A view of an L corner seen from the origin: wall x = 3 for y ∈ [−2, 2], wall y = 2 for
    /// x ∈ [1, 3], beams every 0.5° from −33° to 75° (past 63.4° the beams see nothing).
    fn corner_view() -> View {
        let bearings: Vec<f64> = (0..=216)
            .map(|i| (-33.0 + 0.5 * i as f64).to_radians())
            .collect();
        let ranges = bearings
            .iter()
            .map(|b| {
                let (s, c) = b.sin_cos();
                let to_x3 = if c > 1e-9 { 3.0 / c } else { f64::INFINITY };
                let to_y2 = if s > 1e-9 { 2.0 / s } else { f64::INFINITY };
                let r = to_x3.min(to_y2);
                if r * c >= 1.0 {
                    r
                } else {
                    f64::NAN
                }
            })
            .collect();
        View::level(&Scan::new(bearings, ranges, 0.1, 30.0).unwrap())
    }

    #[test]
    fn a_right_angle_gives_one_corner_near_its_apex() {
        let v = corner_view();
        let g = [Group {
            first: 0,
            last: v.points.len() - 1,
        }];
        let e = extract_edge_points(&v, &g, &EdgeParams::default());
        let corners: Vec<_> = e.iter().filter(|e| e.kind == EdgeKind::Corner).collect();
        assert_eq!(corners.len(), 1, "{e:?}");
        assert!(
            (corners[0].p - Point::new(3.0, 2.0)).norm() < 0.06,
            "{:?}",
            corners[0]
        );
    }

    #[test]
    fn field_of_view_ends_are_not_edges_but_open_ends_are() {
        let v = corner_view();
        let g = [Group {
            first: 0,
            last: v.points.len() - 1,
        }];
        let e = extract_edge_points(&v, &g, &EdgeParams::default());
        // The first point is at the scan's first beam: not a world edge. The last point is
        // followed by beams with no return (the wall y = 2 ends at x = 1): a world edge.
        let ends: Vec<_> = e.iter().filter(|e| e.kind == EdgeKind::GroupEnd).collect();
        assert_eq!(ends.len(), 1, "{e:?}");
        assert!((ends[0].p.x - 1.0).abs() < 0.05);
    }

    #[test]
    fn where_a_tilted_sensor_sees_the_floor_its_view_ends_not_the_wall() {
        // Pitched 30° nose down at 1 m: beams 0–9 hit a wall at 1.5 m slant range, 0.25 m above
        // the floor; beams 10–20 pass below where the wall goes on and meet the floor (slant
        // 2 / cos θ). With the same beams returning nothing, the wall's end would be real.
        let mount = crate::scan::Mount {
            height_m: Some(1.0),
            pitch_rad: 30f64.to_radians(),
        };
        let bearings: Vec<f64> = (0..=20).map(|i| (i as f64).to_radians()).collect();
        let floor = |b: &f64| 2.0 / b.cos();
        let wall = |i: usize| if i < 10 { Some(1.5) } else { None };
        let tilted: Vec<f64> = (0..=20)
            .map(|i| wall(i).unwrap_or_else(|| floor(&bearings[i])))
            .collect();
        let open: Vec<f64> = (0..=20).map(|i| wall(i).unwrap_or(f64::NAN)).collect();
        let params = EdgeParams::default();
        for (ranges, world_end) in [(tilted, false), (open, true)] {
            let scan = Scan::new(bearings.clone(), ranges, 0.1, 30.0).unwrap();
            let view = View::new(&scan, &mount, 0.05);
            assert_eq!(view.points.len(), 10);
            assert_eq!(is_world_end(&view, 9, 1, &params), world_end);
        }
    }

    #[test]
    fn three_points_at_a_right_angle_give_one_edge_point() {
        let scan = Scan::new(
            vec![-0.4, 0.0, 0.4],
            vec![2.0 / 0.4f64.cos(), 2.0, 2.0 / 0.4f64.cos()],
            0.1,
            30.0,
        )
        .unwrap();
        let mut v = View::level(&scan);
        // Put the middle point out so the angle there is 90°: (2, 0) → (2.8, 0).
        v.points = vec![
            Point::new(2.0, 0.8),
            Point::new(2.8, 0.0),
            Point::new(2.0, -0.8),
        ];
        let g = [Group { first: 0, last: 2 }];
        let e = extract_edge_points(
            &v,
            &g,
            &EdgeParams {
                support_m: 0.1,
                ..Default::default()
            },
        );
        let corners: Vec<_> = e.iter().filter(|e| e.kind == EdgeKind::Corner).collect();
        assert_eq!(corners.len(), 1);
        assert_eq!(corners[0].index, 1);
    }

    #[test]
    fn empty_input_gives_nothing() {
        let v = corner_view();
        assert!(extract_edge_points(&v, &[], &EdgeParams::default()).is_empty());
    }
}
