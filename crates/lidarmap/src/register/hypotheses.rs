//! Pose hypotheses from line pairs and edge-point pairs (§3.4.1, §3.4.2), by voting.
//!
//! Input: two prepared scans, A (target) and B (source). Output: hypotheses `a_from_b` with the
//! evidence behind each, strongest first.
//!
//! The paper scores every hypothesis of two families one by one:
//! (a) a line pair (ls_A, ls_B): rotate so the directions agree (both orientations), make the
//!     midpoints coincide, then slide by D along ls_A over the range where the two still share
//!     length (eq. 4–5);
//! (b) an edge-point pair (ep_A, ep_B): translate ep_B onto ep_A, then rotate about ep_A by
//!     α ∈ [0, 2π) (eq. 6–7).
//! For a fixed rotation θ both families live in the plane of translations t: family (a) is a
//! line segment of translations (one per D), family (b) is one point t = ep_A − R(θ)·ep_B. So
//! instead of scoring each separately we let every hypothesis of both families vote in a grid
//! over t, and the cells where many agree are the hypotheses worth scoring. Steps:
//! 1. Rotations: every segment pair proposes θ = ∠ls_A − ∠ls_B and θ + π, weighted by the shorter
//!    length; the peaks of that histogram are the rotations worth trying. When segments are too
//!    few to fix a rotation, α is swept over [0, 2π) as in the paper.
//! 2. Per rotation: family (a) votes along its slide, weighted by the shared length (the first
//!    term of eq. 9); family (b) votes at its point.
//! 3. The grid is smoothed over 3×3 cells; its local maxima, refined to the weighted centroid,
//!    are the hypotheses.
//!
//! A third family, not in the paper, votes the same way at the strongest few rotations the
//! shortlist picks ([`point_pair_hypotheses`]): pairs of surface points with agreeing normals,
//! for scans whose common surfaces are too short or too differently split for segments to pair.
//!
//! Complexity per rotation: O(|LS_A|·|LS_B|·L/c + |EP_A|·|EP_B|) for slides of length L on cells
//! of size c, plus O(cells) to clear and scan the grid; rotations run in parallel.

use crate::geometry::{angle_diff, line_angle_diff, wrap_angle, Point, Pose2, Rotation, Vector};
use crate::params::{check_closed, check_range};
use crate::register::prepared::PreparedScan;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Parameters of [`generate_hypotheses`] (§3.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HypothesisParams {
    /// Bin width of the rotation histogram [deg].
    pub rotation_bin_deg: f64,
    /// Most rotations tried [-].
    pub max_rotations: usize,
    /// A rotation peak is tried when it has at least this share of the strongest one's votes [-].
    pub min_rotation_share: f64,
    /// Below this much matched segment length the rotation is also swept over [0, 2π) [m].
    pub sweep_below_support_m: f64,
    /// Step of that sweep, the paper's α (§3.4.2) [deg].
    pub alpha_step_deg: f64,
    /// Rotations tried either side of each histogram peak, a bin apart [-].
    pub rotation_neighbours: usize,
    /// Largest direction difference of a segment pair that votes under a rotation [deg].
    pub pair_angle_tol_deg: f64,
    /// Least shared length of a sliding line pair, T_overlap (eq. 9) [m].
    pub t_overlap_m: f64,
    /// Cell size of the translation grid [m]. Smaller: sharper but sparser peaks.
    pub translation_cell_m: f64,
    /// Hypotheses kept per rotation [-].
    pub peaks_per_rotation: usize,
    /// Fewest votes for a hypothesis [-].
    pub min_votes: f64,
}

impl Default for HypothesisParams {
    fn default() -> Self {
        Self {
            rotation_bin_deg: 1.0,
            max_rotations: 12,
            min_rotation_share: 0.1,
            sweep_below_support_m: 2.0,
            alpha_step_deg: 2.0,
            rotation_neighbours: 1,
            pair_angle_tol_deg: 2.0,
            t_overlap_m: 0.3,
            translation_cell_m: 0.2,
            peaks_per_rotation: 48,
            min_votes: 1.5,
        }
    }
}

impl HypothesisParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        check_range(
            "hypotheses.rotation_bin_deg",
            self.rotation_bin_deg,
            0.05,
            30.0,
        )?;
        check_range(
            "hypotheses.max_rotations",
            self.max_rotations as f64,
            0.5,
            3600.0,
        )?;
        check_range(
            "hypotheses.min_rotation_share",
            self.min_rotation_share,
            -1e-12,
            1.0,
        )?;
        check_range(
            "hypotheses.sweep_below_support_m",
            self.sweep_below_support_m,
            -1e-12,
            1e6,
        )?;
        check_range("hypotheses.alpha_step_deg", self.alpha_step_deg, 0.05, 90.0)?;
        check_closed(
            "hypotheses.rotation_neighbours",
            self.rotation_neighbours as f64,
            0.0,
            30.0,
        )?;
        check_range(
            "hypotheses.pair_angle_tol_deg",
            self.pair_angle_tol_deg,
            0.0,
            45.0,
        )?;
        check_range("hypotheses.t_overlap_m", self.t_overlap_m, -1e-12, 100.0)?;
        check_range(
            "hypotheses.translation_cell_m",
            self.translation_cell_m,
            0.01,
            5.0,
        )?;
        check_range(
            "hypotheses.peaks_per_rotation",
            self.peaks_per_rotation as f64,
            0.5,
            1e4,
        )?;
        check_range("hypotheses.min_votes", self.min_votes, -1e-12, 1e9)
    }
}

/// A candidate pose of B in A's frame and the votes it gathered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hypothesis {
    /// B's pose in A's frame.
    pub a_from_b: Pose2,
    /// Votes from line pairs and edge-point pairs [-].
    pub votes: f64,
}

/// Hypotheses for B in A's frame, most votes first.
pub fn generate_hypotheses(
    a: &PreparedScan,
    b: &PreparedScan,
    params: &HypothesisParams,
) -> Vec<Hypothesis> {
    let rotations = candidate_rotations(a, b, params);
    let extent = Extent::of(a, b);
    let mut all: Vec<Hypothesis> = rotations
        .par_iter()
        .map_init(
            || VoteGrid::new(&extent, params.translation_cell_m),
            |grid, &theta| vote_translations(a, b, theta, grid, params),
        )
        .flatten_iter()
        .collect();
    all.sort_by(|x, y| y.votes.total_cmp(&x.votes));
    all
}

/// Step 1: the rotation histogram's peaks, plus the α sweep when segments say little.
fn candidate_rotations(a: &PreparedScan, b: &PreparedScan, params: &HypothesisParams) -> Vec<f64> {
    let bin = params.rotation_bin_deg.to_radians();
    let bins = (TAU / bin).round() as usize;
    let mut weight = vec![0.0; bins];
    let mut offset = vec![0.0; bins]; // Σ w·(θ − bin centre), for the peak's centroid
    for sa in &a.features.segments {
        for sb in &b.features.segments {
            let w = sa.length().min(sb.length());
            let theta = angle_diff(sa.heading(), sb.heading());
            for t in [theta, theta + PI] {
                let x = wrap_angle(t).rem_euclid(TAU) / bin;
                let k = (x.round() as usize) % bins;
                weight[k] += w;
                offset[k] += w * (x - x.round()) * bin;
            }
        }
    }
    let smooth = |k: usize| weight[(k + bins - 1) % bins] + weight[k] + weight[(k + 1) % bins];
    let best = (0..bins).map(smooth).fold(0.0, f64::max);
    let mut peaks: Vec<(f64, f64)> = (0..bins)
        .filter(|&k| {
            let s = smooth(k);
            s > 0.0
                && s >= params.min_rotation_share * best
                && s >= smooth((k + bins - 1) % bins)
                && s > smooth((k + 1) % bins)
        })
        .map(|k| {
            let ks = [(k + bins - 1) % bins, k, (k + 1) % bins];
            let w: f64 = ks.iter().map(|&j| weight[j]).sum();
            let off: f64 = ks
                .iter()
                .zip([-bin, 0.0, bin])
                .map(|(&j, shift)| offset[j] + shift * weight[j])
                .sum();
            (smooth(k), wrap_angle(k as f64 * bin + off / w))
        })
        .collect();
    peaks.sort_by(|x, y| y.0.total_cmp(&x.0));
    peaks.truncate(params.max_rotations);
    // Each peak and its neighbours a bin either side: segment directions on real, imperfect
    // walls scatter by a degree or two, and a degree is 17 cm at 10 m.
    let mut rotations: Vec<f64> = peaks
        .iter()
        .flat_map(|p| {
            let k = params.rotation_neighbours as i64;
            (-k..=k).map(move |i| wrap_angle(p.1 + i as f64 * bin))
        })
        .collect();
    // Segments too few or too short to fix the rotation: sweep α as the paper does (§3.4.2).
    if best < params.sweep_below_support_m {
        let step = params.alpha_step_deg.to_radians();
        let n = (TAU / step).round() as usize;
        rotations.extend((0..n).map(|k| wrap_angle(k as f64 * step)));
    }
    rotations
}

/// The translations worth voting on: every t = p_A − R·p_B for some rotation.
struct Extent {
    radius: f64,
    centre: Vector,
}

impl Extent {
    fn of(a: &PreparedScan, b: &PreparedScan) -> Extent {
        let reach = |s: &PreparedScan| {
            s.view
                .points
                .iter()
                .map(|p| p.coords.norm())
                .fold(0.0, f64::max)
        };
        let (lo, hi) = bbox(&a.view.points);
        Extent {
            radius: 0.5 * (hi - lo).norm() + reach(b),
            centre: 0.5 * (lo.coords + hi.coords),
        }
    }
}

fn bbox(points: &[Point]) -> (Point, Point) {
    let mut lo = Point::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in points {
        lo = Point::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Point::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    if points.is_empty() {
        (Point::origin(), Point::origin())
    } else {
        (lo, hi)
    }
}

/// A square vote grid over translations, reused across rotations: only the cells voted for are
/// visited (a grid over a building has ~10⁵ cells, a rotation votes in a few thousand).
struct VoteGrid {
    origin: Vector,
    cell: f64,
    side: usize,
    votes: Vec<f32>,
    /// The 3×3 box sums, valid at the touched cells once [`VoteGrid::smooth`] ran.
    smoothed: Vec<f32>,
    /// The cells with a vote, each once.
    touched: Vec<u32>,
}

impl VoteGrid {
    fn new(extent: &Extent, cell: f64) -> VoteGrid {
        let side = ((2.0 * extent.radius / cell).ceil() as usize + 3).clamp(3, 2048);
        let half = 0.5 * side as f64 * cell;
        VoteGrid {
            origin: extent.centre - Vector::new(half, half),
            cell,
            side,
            votes: vec![0.0; side * side],
            smoothed: vec![0.0; side * side],
            touched: Vec::new(),
        }
    }

    #[inline]
    fn index(&self, t: &Vector) -> Option<usize> {
        // Truncation is the floor for the non-negative values kept (and, unlike `floor`, needs
        // no library call on the baseline x86-64 target).
        let x = (t.x - self.origin.x) / self.cell;
        let y = (t.y - self.origin.y) / self.cell;
        let side = self.side as f64;
        (x >= 0.0 && y >= 0.0 && x < side && y < side).then(|| y as usize * self.side + x as usize)
    }

    /// Adds a (positive) vote to cell `i`.
    #[inline]
    fn vote(&mut self, i: usize, w: f32) {
        if w <= 0.0 {
            return;
        }
        if self.votes[i] <= 0.0 {
            self.touched.push(i as u32);
        }
        self.votes[i] += w;
    }

    /// Empties the grid for the next rotation.
    fn clear(&mut self) {
        for &i in &self.touched {
            self.votes[i as usize] = 0.0;
            self.smoothed[i as usize] = 0.0;
        }
        self.touched.clear();
    }

    fn centre_of(&self, i: usize) -> Vector {
        let (x, y) = ((i % self.side) as f64, (i / self.side) as f64);
        self.origin + Vector::new((x + 0.5) * self.cell, (y + 0.5) * self.cell)
    }

    /// The cells of the 3×3 block around `i`, clipped to the grid.
    #[inline]
    fn block(&self, i: usize) -> impl Iterator<Item = usize> {
        let side = self.side;
        let (x, y) = (i % side, i / side);
        let xs = x.saturating_sub(1)..=(x + 1).min(side - 1);
        (y.saturating_sub(1)..=(y + 1).min(side - 1))
            .flat_map(move |yy| xs.clone().map(move |xx| yy * side + xx))
    }

    /// Fills the box sums at the touched cells.
    fn smooth(&mut self) {
        for k in 0..self.touched.len() {
            let i = self.touched[k] as usize;
            let s = self.block(i).map(|j| self.votes[j]).sum();
            self.smoothed[i] = s;
        }
    }
}

/// Steps 2–3 for one rotation.
fn vote_translations(
    a: &PreparedScan,
    b: &PreparedScan,
    theta: f64,
    grid: &mut VoteGrid,
    params: &HypothesisParams,
) -> Vec<Hypothesis> {
    grid.clear();
    let rot = Rotation::new(theta);
    let tol = params.pair_angle_tol_deg.to_radians();
    // Family (a): line pairs slid along ls_A (eq. 4–5).
    for sa in &a.features.segments {
        let (ua, la, ma) = (sa.direction(), sa.length(), sa.midpoint());
        for sb in &b.features.segments {
            if line_angle_diff(sa.heading(), sb.heading() + theta) > tol {
                continue;
            }
            let lb = sb.length();
            let t0 = ma.coords - rot.apply(&sb.midpoint().coords);
            let d_max = 0.5 * (la + lb) - params.t_overlap_m;
            if d_max < 0.0 {
                continue;
            }
            let step = 0.5 * grid.cell;
            let n = (2.0 * d_max / step).ceil() as usize;
            let mut last = usize::MAX;
            for k in 0..=n {
                let d = -d_max + k as f64 * (2.0 * d_max / n.max(1) as f64);
                let Some(i) = grid.index(&(t0 + ua * d)) else {
                    continue;
                };
                if i == last {
                    continue;
                }
                last = i;
                let shared = (0.5 * la).min(d + 0.5 * lb) - (-0.5 * la).max(d - 0.5 * lb);
                grid.vote(i, (shared / la.min(lb)).clamp(0.0, 1.0) as f32);
            }
        }
    }
    // Family (b): edge-point pairs (eq. 6–7) at this α.
    for ea in &a.features.edge_points {
        for eb in &b.features.edge_points {
            if let Some(i) = grid.index(&(ea.p.coords - rot.apply(&eb.p.coords))) {
                grid.vote(i, 1.0);
            }
        }
    }
    grid.smooth();
    peaks(grid, theta, params.peaks_per_rotation, params.min_votes)
}

/// Local maxima of the 3×3-smoothed grid, the strongest `count` with at least `min_votes`,
/// strongest first, at their weighted centroids.
fn peaks(grid: &VoteGrid, theta: f64, count: usize, min_votes: f64) -> Vec<Hypothesis> {
    let (v, smoothed) = (&grid.votes, &grid.smoothed);
    let min_votes = min_votes as f32;
    let mut found: Vec<(f32, usize)> = Vec::new();
    for &i in &grid.touched {
        let i = i as usize;
        let s = smoothed[i];
        if s < min_votes {
            continue;
        }
        // Peaks sit on cells that were voted for; an empty cell between two voted ones may have
        // the larger box sum but is no hypothesis.
        let is_max = grid.block(i).all(|j| {
            j == i || v[j] <= 0.0 || {
                let sj = smoothed[j];
                !(sj > s || (sj == s && j < i))
            }
        });
        if is_max {
            found.push((s, i));
        }
    }
    found.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
    found.truncate(count);
    found
        .into_iter()
        .map(|(s, i)| {
            let (mut sum, mut w) = (Vector::zeros(), 0.0);
            for j in grid.block(i) {
                sum += grid.centre_of(j) * v[j] as f64;
                w += v[j] as f64;
            }
            let t = if w > 0.0 { sum / w } else { grid.centre_of(i) };
            Hypothesis {
                a_from_b: Pose2::from_parts(t, theta),
                votes: s as f64,
            }
        })
        .collect()
}

/// Points per scan that vote in the point-pair family (evenly subsampled among those with a
/// normal) [-].
const POINT_VOTE_SAMPLES: usize = 200;
/// Largest direction difference of two points' normals that vote together [deg].
const POINT_VOTE_NORMAL_TOL_DEG: f64 = 15.0;
/// Fewest votes (metres of surface, box-summed) of a point-pair hypothesis [m].
const POINT_VOTE_MIN: f64 = 0.5;
/// Most surface one voting point stands for [m].
const MAX_POINT_WEIGHT_M: f64 = 0.25;

/// The point-pair family: at each rotation in `thetas`, every pair of points (one per scan, both
/// on a surface, their normals facing their sensors and agreeing within
/// [`POINT_VOTE_NORMAL_TOL_DEG`] under the rotation) votes for the translation that puts one on
/// the other, weighted by the surface the more finely spaced point stands for; the
/// `per_rotation` strongest peaks of each rotation.
///
/// Where two scans share clutter (shelves, desks, door frames) rather than walls long enough for
/// a segment in both, line pairs and edge points say nothing about the translation (a corner's
/// edge point depends on the view), but the points on those surfaces still coincide.
///
/// Complexity per rotation: O(n·m·w) point pairs for n, m samples and w the share of B's normals
/// within the tolerance's bins, plus the grid's peaks.
pub(crate) fn point_pair_hypotheses(
    a: &PreparedScan,
    b: &PreparedScan,
    thetas: &[f64],
    per_rotation: usize,
    params: &HypothesisParams,
) -> Vec<Hypothesis> {
    if per_rotation == 0 || thetas.is_empty() {
        return Vec::new();
    }
    let (sa, sb) = (NormalSamples::of(a), NormalSamples::of(b));
    let extent = Extent::of(a, b);
    let cos_tol = POINT_VOTE_NORMAL_TOL_DEG.to_radians().cos();
    thetas
        .par_iter()
        .map_init(
            || {
                let moved: Vec<(Vector, Vector, f32)> = Vec::with_capacity(sb.points.len());
                (VoteGrid::new(&extent, params.translation_cell_m), moved)
            },
            |(grid, moved), &theta| {
                grid.clear();
                let rot = Rotation::new(theta);
                // B's samples turned into A's orientation: position, normal, weight.
                moved.clear();
                moved.extend(
                    sb.points
                        .iter()
                        .zip(&sb.normal)
                        .zip(&sb.weight)
                        .map(|((p, n), &w)| (rot.apply(&p.coords), rot.apply(n), w)),
                );
                for (((pa, na), &wa), &heading) in sa
                    .points
                    .iter()
                    .zip(&sa.normal)
                    .zip(&sa.weight)
                    .zip(&sa.heading)
                {
                    // B's normals that agree head at na − θ: the bins within the tolerance.
                    let centre = bin_of(heading - theta, sb.bins) as i64;
                    for k in -1..=1 {
                        let bin = (centre + k).rem_euclid(sb.bins as i64) as usize;
                        for (pb, nb, wb) in &moved[sb.starts[bin]..sb.starts[bin + 1]] {
                            if na.dot(nb) < cos_tol {
                                continue;
                            }
                            if let Some(i) = grid.index(&(pa.coords - pb)) {
                                grid.vote(i, wa.min(*wb));
                            }
                        }
                    }
                }
                grid.smooth();
                peaks(grid, theta, per_rotation, POINT_VOTE_MIN)
            },
        )
        .flatten_iter()
        .collect()
}

/// A scan's voting points: evenly subsampled among those with a normal, each with its unit normal
/// (turned to face the sensor: the side of the surface it saw), that normal's heading and the
/// surface it stands for, ordered by the heading in bins of the tolerance's width.
struct NormalSamples {
    points: Vec<Point>,
    normal: Vec<Vector>,
    heading: Vec<f64>,
    weight: Vec<f32>,
    bins: usize,
    /// Bin k holds samples `starts[k]..starts[k + 1]`.
    starts: Vec<usize>,
}

impl NormalSamples {
    fn of(scan: &PreparedScan) -> NormalSamples {
        let with_normal: Vec<(usize, Vector)> = scan
            .normals
            .iter()
            .enumerate()
            .filter_map(|(i, n)| n.map(|n| (i, n)))
            .collect();
        let stride = with_normal.len().div_ceil(POINT_VOTE_SAMPLES).max(1);
        // At least the tolerance wide, so that a bin and its two neighbours cover it.
        let bins = (TAU / POINT_VOTE_NORMAL_TOL_DEG.to_radians()).floor() as usize;
        let mut samples: Vec<(usize, Point, Vector, f64, f32)> = with_normal
            .iter()
            .step_by(stride)
            .map(|&(i, n)| {
                let p = scan.view.points[i];
                let n = if n.dot(&p.coords) > 0.0 { -n } else { n };
                let heading = n.y.atan2(n.x);
                let w = stride as f64 * scan.spacing_m[i].min(MAX_POINT_WEIGHT_M);
                (bin_of(heading, bins), p, n, heading, w as f32)
            })
            .collect();
        samples.sort_by_key(|s| s.0);
        let mut starts = vec![0; bins + 1];
        for s in &samples {
            starts[s.0 + 1] += 1;
        }
        for k in 0..bins {
            starts[k + 1] += starts[k];
        }
        NormalSamples {
            points: samples.iter().map(|s| s.1).collect(),
            normal: samples.iter().map(|s| s.2).collect(),
            heading: samples.iter().map(|s| s.3).collect(),
            weight: samples.iter().map(|s| s.4).collect(),
            bins,
            starts,
        }
    }
}

/// The bin of `heading` [rad] among `bins` equal ones over a turn.
fn bin_of(heading: f64, bins: usize) -> usize {
    ((heading.rem_euclid(TAU) * bins as f64 / TAU) as usize).min(bins - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::test_pairs::simulated_pair;
    use crate::sim::{Circle, World};

    /// Two sensors a few metres apart among pillars 0.3 m across and nothing else: no segment.
    fn pillars() -> (PreparedScan, PreparedScan, Pose2) {
        let mut world = World::new();
        for (x, y) in [
            (2.0, 1.0),
            (3.5, -1.5),
            (5.0, 2.0),
            (6.0, -0.5),
            (4.0, 3.5),
            (7.5, 1.5),
        ] {
            world.add_circle(Circle {
                center: Point::new(x, y),
                radius_m: 0.15,
            });
        }
        let world_from_a = Pose2::new(0.0, 0.0, 0.0);
        let world_from_b = Pose2::new(0.5, -2.5, 25f64.to_radians());
        simulated_pair(&world, &world_from_a, &world_from_b, 5)
    }

    #[test]
    fn point_pairs_find_the_translation_where_no_segment_does() {
        let (a, b, truth) = pillars();
        assert!(a.features.segments.is_empty() && b.features.segments.is_empty());
        let params = HypothesisParams::default();
        let found = point_pair_hypotheses(&a, &b, &[truth.theta], 24, &params);
        // Both sensors see the same sides of the pillars: the strongest peak is the truth, to a
        // grid cell.
        let best = found.first().expect("a peak");
        let (dt, dr) = best.a_from_b.distance_to(&truth);
        assert!(
            dt < params.translation_cell_m && dr == 0.0,
            "{best:?} against {truth:?}"
        );
        // Turned 29° the normals no longer agree where the points meet: nothing there.
        let turned = point_pair_hypotheses(&a, &b, &[truth.theta + 0.5], 24, &params);
        assert!(turned
            .iter()
            .all(|h| (h.a_from_b.translation() - truth.translation()).norm() > 0.5));
        assert!(point_pair_hypotheses(&a, &b, &[truth.theta], 0, &params).is_empty());
    }
}
