//! A scan made ready for matching: its features plus the indices every stage queries.
//!
//! Built once per scan and shared by every pair it takes part in (a site of n sensors prepares n
//! scans, not n² of them):
//! - a beam → point table: the partner of a query point is searched among the points of the few
//!   beams around its bearing (projective association, O(1) per query — a k-d tree was 20× slower
//!   here and finds partners the sensor could not have seen);
//! - per-point unit normals from a local total-least-squares fit along scan order;
//! - a bearing → beam table for the free-space test (§3.5), O(1) per query;
//! - a hash grid over the edge points for CON (eq. 12), O(1) per query.
//!
//! Everything is in the scan's own horizontal sensor frame.

use crate::features::{extract_features, FeatureParams, Features};
use crate::geometry::{Point, Vector};
use crate::scan::View;

/// Smallest radius of the neighbourhood a point's normal is fitted over [m] …
const NORMAL_RADIUS_M: f64 = 0.2;
/// … at least this many point spacings …
const NORMAL_SPACINGS: f64 = 3.5;
/// … and at most this [m].
const NORMAL_MAX_RADIUS_M: f64 = 1.0;
/// Beams searched on each side of a query's bearing for its partner [-].
const PARTNER_WINDOW_BEAMS: usize = 3;
/// Fewest neighbours for a normal [-].
const NORMAL_MIN_POINTS: usize = 4;
/// A neighbourhood is a surface when its RMS distance from the fitted line is at most this [m].
const NORMAL_MAX_RMS_M: f64 = 0.03;

/// A scan with its features and indices.
pub struct PreparedScan {
    /// The scan's points and beams.
    pub view: View,
    /// Segments, edge points, groups.
    pub features: Features,
    /// Unit normal per point, or `None` where the neighbourhood is not a surface.
    pub normals: Vec<Option<Vector>>,
    /// Per point, the smaller gap to its scan-order neighbours [m].
    pub spacing_m: Vec<f64>,
    /// Per point, the end-to-end extent of its group (§3.3.1); 0 for a point in none [m].
    pub group_extent_m: Vec<f64>,
    point_of_beam: Vec<u32>,
    /// Per beam, its point's coordinates, or infinities where it has none: the partner search
    /// reads these contiguously and without a branch per beam.
    beam_xy: Vec<[f64; 2]>,
    pub(crate) polar: PolarIndex,
    range_min: RangeMin,
    pub(crate) edge_grid: PointGrid,
}

impl PreparedScan {
    /// Extracts features and builds the indices.
    pub fn new(view: View, params: &FeatureParams) -> PreparedScan {
        let features = extract_features(&view, params);
        let (normals, spacing_m) = point_normals(&view.points);
        let mut group_extent_m = vec![0.0; view.points.len()];
        for g in &features.groups {
            let extent = (view.points[g.last] - view.points[g.first]).norm();
            group_extent_m[g.first..=g.last].fill(extent);
        }
        let mut point_of_beam = vec![NO_POINT; view.beam_bearing_rad.len()];
        for (i, &beam) in view.beam_of_point.iter().enumerate() {
            point_of_beam[beam as usize] = i as u32;
        }
        let beam_xy = point_of_beam
            .iter()
            .map(|&i| match i {
                NO_POINT => [f64::INFINITY; 2],
                i => {
                    let p = view.points[i as usize];
                    [p.x, p.y]
                }
            })
            .collect();
        let polar = PolarIndex::new(&view);
        let range_min = RangeMin::new(&view.free_range_m);
        let edges: Vec<Point> = features.edge_points.iter().map(|e| e.p).collect();
        let edge_grid = PointGrid::new(&edges, EDGE_GRID_CELL_M);
        PreparedScan {
            view,
            features,
            normals,
            spacing_m,
            group_extent_m,
            point_of_beam,
            beam_xy,
            polar,
            range_min,
            edge_grid,
        }
    }

    /// The beam nearest `bearing` [rad], or `None` outside the field of view.
    #[inline]
    pub(crate) fn polar_beam(&self, bearing: f64) -> Option<usize> {
        self.polar.beam(bearing)
    }

    /// The shortest free range ([`View::free_range_m`]) of beams `lo..=hi` [m]; beams without a
    /// return count as infinitely long (they bound nothing).
    #[inline]
    pub(crate) fn min_range(&self, lo: usize, hi: usize) -> f64 {
        self.range_min.query(lo, hi)
    }

    /// The partner of `q` (this scan's frame): the nearest of the points measured by the beams
    /// around `q`'s bearing, as its index and squared distance [m²]; `None` outside the field of
    /// view or where those beams returned nothing.
    #[inline]
    pub(crate) fn nearest(&self, q: &Point) -> Option<(usize, f64)> {
        let k = self.polar.beam(crate::geometry::fast_atan2(q.y, q.x))?;
        self.nearest_around(k, q)
    }

    /// [`nearest`](Self::nearest) when the beam at `q`'s bearing is known.
    #[inline]
    pub(crate) fn nearest_around(&self, k: usize, q: &Point) -> Option<(usize, f64)> {
        let lo = k.saturating_sub(PARTNER_WINDOW_BEAMS);
        let hi = (k + PARTNER_WINDOW_BEAMS + 1).min(self.point_of_beam.len());
        // The first nearest, as a plain loop over the window would find it; a beam without a
        // point is infinitely far.
        let (mut nearest, mut best_d2) = (usize::MAX, f64::INFINITY);
        for (b, xy) in self.beam_xy[lo..hi].iter().enumerate() {
            let d2 = (xy[0] - q.x).powi(2) + (xy[1] - q.y).powi(2);
            if d2 < best_d2 {
                (nearest, best_d2) = (lo + b, d2);
            }
        }
        (nearest != usize::MAX).then(|| (self.point_of_beam[nearest] as usize, best_d2))
    }
}

/// True when neither sensor is tilted. Two searches that test poses beyond the votes (every
/// rotation in full, the corridor search) and the forgiving of passers-by against weak rivals
/// are for level pairs only; the point pairs are for every pair; the wall test of the
/// consistency check is for tilted pairs only.
pub(crate) fn level(a: &PreparedScan, b: &PreparedScan) -> bool {
    a.view.pitch_rad == 0.0 && b.view.pitch_rad == 0.0
}

/// A beam without a point.
const NO_POINT: u32 = u32::MAX;

/// Cell size of the edge-point hash grid [m]; at least the largest T_epd used.
pub(crate) const EDGE_GRID_CELL_M: f64 = 0.5;

/// Unit normals by total least squares over the scan-order neighbours within a radius that grows
/// with the local point spacing (walls seen at grazing incidence are sparse), and each point's
/// spacing: the smaller gap to its scan-order neighbours [m].
fn point_normals(points: &[Point]) -> (Vec<Option<Vector>>, Vec<f64>) {
    let n = points.len();
    let gap = |i: usize, j: usize| (points[i] - points[j]).norm();
    let spacing: Vec<f64> = (0..n)
        .map(|i| {
            let back = if i > 0 { gap(i, i - 1) } else { f64::INFINITY };
            let front = if i + 1 < n {
                gap(i, i + 1)
            } else {
                f64::INFINITY
            };
            let s = back.min(front);
            if s.is_finite() {
                s
            } else {
                0.0
            }
        })
        .collect();
    let normals = (0..n)
        .map(|i| {
            let p = points[i];
            let radius = (NORMAL_SPACINGS * spacing[i]).clamp(NORMAL_RADIUS_M, NORMAL_MAX_RADIUS_M);
            let near = |j: &usize| (points[*j] - p).norm() <= radius;
            let lo = (0..i).rev().take_while(near).last().unwrap_or(i);
            let hi = ((i + 1)..n).take_while(near).last().unwrap_or(i);
            if hi + 1 - lo < NORMAL_MIN_POINTS {
                return None;
            }
            let pts = &points[lo..=hi];
            let m = pts.len() as f64;
            let c = pts.iter().fold(Vector::zeros(), |a, q| a + q.coords) / m;
            let (mut cxx, mut cxy, mut cyy) = (0.0, 0.0, 0.0);
            for q in pts {
                let d = q.coords - c;
                cxx += d.x * d.x;
                cxy += d.x * d.y;
                cyy += d.y * d.y;
            }
            let (cxx, cxy, cyy) = (cxx / m, cxy / m, cyy / m);
            let phi = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
            let half_tr = 0.5 * (cxx + cyy);
            let disc = (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
            let rms = (half_tr - disc).max(0.0).sqrt();
            (rms <= NORMAL_MAX_RMS_M).then(|| Vector::new(-phi.sin(), phi.cos()))
        })
        .collect();
    (normals, spacing)
}

/// Bearing → nearest beam, by a table of bins an eighth of the beam spacing wide, each holding
/// the beam nearest its centre (so a lookup errs by at most a sixteenth of a spacing).
pub(crate) struct PolarIndex {
    first_rad: f64,
    inv_res: f64,
    beam_of_bin: Vec<u32>,
    /// Half a beam spacing beyond the first and last beam [rad].
    lo_rad: f64,
    hi_rad: f64,
}

impl PolarIndex {
    fn new(view: &View) -> PolarIndex {
        let b = &view.beam_bearing_rad;
        let (first, last) = view.bearing_limits();
        let step = view.bearing_step_rad.max(1e-4);
        let res = 0.125 * step;
        let bins = (((last - first) / res).ceil() as usize + 1).min(1 << 22);
        let mut beam_of_bin = Vec::with_capacity(bins);
        let mut k = 0usize;
        for i in 0..bins {
            let a = first + (i as f64 + 0.5) * res;
            while k + 1 < b.len() && (b[k + 1] - a).abs() <= (b[k] - a).abs() {
                k += 1;
            }
            beam_of_bin.push(k as u32);
        }
        PolarIndex {
            first_rad: first,
            inv_res: 1.0 / res,
            beam_of_bin,
            lo_rad: first - 0.5 * step,
            hi_rad: last + 0.5 * step,
        }
    }

    /// The beam nearest `bearing`, or `None` outside the field of view.
    #[inline]
    pub(crate) fn beam(&self, bearing: f64) -> Option<usize> {
        if bearing < self.lo_rad || bearing > self.hi_rad {
            return None;
        }
        // Truncation, not `floor`: equal here (the cast saturates below 0 at 0) and `floor` is a
        // library call on baseline x86-64.
        let bin = ((bearing - self.first_rad) * self.inv_res) as usize;
        self.beam_of_bin
            .get(bin.min(self.beam_of_bin.len().saturating_sub(1)))
            .map(|&k| k as usize)
    }
}

/// Range-minimum queries over the beams in O(1): a sparse table of minima over power-of-two
/// windows, built in O(n log n).
pub(crate) struct RangeMin {
    levels: Vec<Vec<f64>>,
}

impl RangeMin {
    fn new(ranges: &[f64]) -> RangeMin {
        let base: Vec<f64> = ranges
            .iter()
            .map(|&r| if r.is_finite() { r } else { f64::INFINITY })
            .collect();
        let mut levels = vec![base];
        let mut width = 1;
        while 2 * width <= ranges.len() {
            let prev = &levels[levels.len() - 1];
            let next: Vec<f64> = (0..=(ranges.len() - 2 * width))
                .map(|i| prev[i].min(prev[i + width]))
                .collect();
            levels.push(next);
            width *= 2;
        }
        RangeMin { levels }
    }

    /// min over `lo..=hi`.
    #[inline]
    fn query(&self, lo: usize, hi: usize) -> f64 {
        let len = hi + 1 - lo;
        let level = (usize::BITS - 1 - len.leading_zeros()) as usize;
        let row = &self.levels[level];
        row[lo].min(row[hi + 1 - (1 << level)])
    }
}

/// A uniform hash grid over a few points, in compressed rows: the points of a cell are
/// contiguous in `items`.
pub(crate) struct PointGrid {
    cell: f64,
    origin: Point,
    cols: usize,
    rows: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl PointGrid {
    pub(crate) fn new(points: &[Point], cell: f64) -> PointGrid {
        let (mut lo, mut hi) = (Point::new(0.0, 0.0), Point::new(0.0, 0.0));
        if let Some(p0) = points.first() {
            (lo, hi) = (*p0, *p0);
        }
        for p in points {
            lo = Point::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let cols = (((hi.x - lo.x) / cell) as usize + 1).min(4096);
        let rows = (((hi.y - lo.y) / cell) as usize + 1).min(4096);
        let mut grid = PointGrid {
            cell,
            origin: lo,
            cols,
            rows,
            starts: vec![0; cols * rows + 1],
            items: vec![0; points.len()],
        };
        let cells: Vec<usize> = points
            .iter()
            .map(|p| grid.cell_of(p).unwrap_or(0))
            .collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for c in 0..cols * rows {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    fn cell_of(&self, p: &Point) -> Option<usize> {
        let cx = ((p.x - self.origin.x) / self.cell).floor();
        let cy = ((p.y - self.origin.y) / self.cell).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.cols as f64 || cy >= self.rows as f64 {
            return None;
        }
        Some(cy as usize * self.cols + cx as usize)
    }

    /// Calls `f(i)` for every point in the 3×3 cells around `q` (a superset of the points within
    /// one cell size of `q`).
    #[inline]
    pub(crate) fn for_near(&self, q: &Point, mut f: impl FnMut(usize)) {
        let cx = ((q.x - self.origin.x) / self.cell).floor() as i64;
        let cy = ((q.y - self.origin.y) / self.cell).floor() as i64;
        for y in (cy - 1).max(0)..=(cy + 1).min(self.rows as i64 - 1) {
            for x in (cx - 1).max(0)..=(cx + 1).min(self.cols as i64 - 1) {
                let c = y as usize * self.cols + x as usize;
                for &i in &self.items[self.starts[c] as usize..self.starts[c + 1] as usize] {
                    f(i as usize);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan::Scan;

    #[test]
    fn polar_index_finds_nearest_beam_and_rejects_outside() {
        let scan = Scan::uniform(-1.0, 0.1, vec![1.0; 21], 0.1, 30.0).unwrap();
        let v = View::level(&scan);
        let p = PolarIndex::new(&v);
        assert_eq!(p.beam(-1.0), Some(0));
        assert_eq!(p.beam(-0.96), Some(0));
        assert_eq!(p.beam(-0.94), Some(1));
        assert_eq!(p.beam(1.0), Some(20));
        assert_eq!(p.beam(1.06), None);
        assert_eq!(p.beam(-1.2), None);
    }

    #[test]
    fn range_minimum_matches_brute_force() {
        let ranges: Vec<f64> = (0..100)
            .map(|i| {
                if i % 7 == 3 {
                    f64::NAN
                } else {
                    ((i * 37) % 23) as f64 + 0.5
                }
            })
            .collect();
        let rm = RangeMin::new(&ranges);
        for lo in 0..100 {
            for hi in lo..100 {
                let brute = ranges[lo..=hi]
                    .iter()
                    .filter(|r| r.is_finite())
                    .fold(f64::INFINITY, |a, &b| a.min(b));
                assert_eq!(rm.query(lo, hi), brute, "{lo}..={hi}");
            }
        }
    }

    #[test]
    fn grid_neighbourhood_matches_brute_force() {
        let pts: Vec<Point> = (0..200)
            .map(|i| {
                let a = i as f64 * 0.37;
                Point::new(5.0 * a.cos() + 0.01 * i as f64, 3.0 * (1.3 * a).sin())
            })
            .collect();
        let g = PointGrid::new(&pts, 0.5);
        for q in [
            Point::new(0.0, 0.0),
            Point::new(4.9, 1.0),
            Point::new(-3.0, -2.9),
            Point::new(20.0, 0.0),
        ] {
            let mut found = Vec::new();
            g.for_near(&q, |i| found.push(i));
            for (i, p) in pts.iter().enumerate() {
                if (p - q).norm() <= 0.5 {
                    assert!(found.contains(&i), "point {i} near {q:?} missed");
                }
            }
        }
    }

    #[test]
    fn normals_are_perpendicular_to_a_wall() {
        let pts: Vec<Point> = (0..50)
            .map(|i| Point::new(2.0, -1.0 + 0.04 * i as f64))
            .collect();
        let (n, spacing) = point_normals(&pts);
        assert!(spacing.iter().all(|s| (s - 0.04).abs() < 1e-9));
        for v in n.iter().flatten() {
            assert!((v.x.abs() - 1.0).abs() < 1e-9);
        }
        assert!(n.iter().all(Option::is_some));
    }
}
