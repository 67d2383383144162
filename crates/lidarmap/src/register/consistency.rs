//! Does a pose make physical sense? Agreement, overlap and the free-space test (§3.5).
//!
//! Input: prepared scans A and B and a pose `a_from_b`. Each point of B is moved into A's frame
//! and classified against what A measured; then each point of A against B, the same way:
//! - **agrees**: it lies on a surface the other sensor measured (within a point-to-surface
//!   tolerance of the nearest point, along that point's normal where it has one);
//! - **violates**: the other sensor's beams around it all reached farther, with a margin: the
//!   point sits in space that sensor saw as empty (§3.5, fig. 6);
//! - **occluded** or **unknown**: behind the other's surfaces, outside its field of view, or
//!   toward beams with no return — no evidence either way.
//!
//! Every tally is in metres of measured surface, not in points: each point stands for the
//! stretch of surface between it and its neighbours (its spacing, capped). Counting points would
//! let the densely sampled wall a sensor is mounted on — hundreds of points within a metre —
//! outvote the room, and two wall-mounted sensors placed back to back on each other's wall would
//! "agree" on little but that.
//!
//! The paper rejects a hypothesis when one sensor's segments lie between the other sensor and
//! the surfaces it measured. Testing points along the measured rays is the same idea with finer
//! grain: a few stray points (people, noise, mixed pixels at edges) are tolerated through a
//! violation ratio instead of vetoing the pose.
//!
//! Complexity: O(n) for n tested points (the partner search and the ray test are table lookups).

use crate::geometry::{Point, Pose2};
use crate::params::check_range;
use crate::register::prepared::{level, PreparedScan};
use serde::{Deserialize, Serialize};

/// Point spacing beyond which a scan is not taken to have measured the surface between [m].
const MAX_SPACING_M: f64 = 0.5;

/// Parameters of the consistency test (§3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConsistencyParams {
    /// Largest point-to-surface distance of a point that agrees, for a refined pose [m].
    pub agree_tol_m: f64,
    /// The same for an unrefined hypothesis, whose pose may be off by a cell or a degree [m].
    pub coarse_agree_tol_m: f64,
    /// A point violates free space when the other sensor saw the disk of this radius around it
    /// as empty, for a refined pose [m].
    pub free_margin_m: f64,
    /// The same for an unrefined hypothesis [m].
    pub coarse_free_margin_m: f64,
    /// …plus this much per metre of range, for angular error and beam width [m/m].
    pub free_margin_per_m: f64,
    /// Largest share of visible points in the other's free space, for a refined pose [-].
    pub max_violation_ratio: f64,
    /// The same for an unrefined hypothesis [-].
    pub coarse_max_violation_ratio: f64,
    /// Points tested per scan for an unrefined hypothesis (evenly subsampled) [-].
    pub coarse_points: usize,
    /// For a pair with a tilted sensor, the most surface of walls (groups, §3.3.1, longer than
    /// `wall_min_extent_m` end to end) either scan may put in the other's free space at a
    /// refined pose, both directions together [m]. A tilted sensor's free space ends where its
    /// beams meet the floor, so a wrong pose contradicts it on a few decimetres at most, well
    /// within `max_violation_ratio`; but what it contradicts there is wall, which no passer-by
    /// explains. Assumes the walls stand from the floor to above both scan planes. 1e6: off.
    pub tilted_max_wall_violation_m: f64,
    /// A group at least this long end to end is wall (longer than a passer-by) [m].
    pub wall_min_extent_m: f64,
}

impl Default for ConsistencyParams {
    fn default() -> Self {
        Self {
            agree_tol_m: 0.08,
            coarse_agree_tol_m: 0.3,
            free_margin_m: 0.12,
            coarse_free_margin_m: 0.35,
            free_margin_per_m: 0.01,
            max_violation_ratio: 0.06,
            coarse_max_violation_ratio: 0.25,
            coarse_points: 250,
            tilted_max_wall_violation_m: 0.1,
            wall_min_extent_m: 0.5,
        }
    }
}

impl ConsistencyParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        check_range("consistency.agree_tol_m", self.agree_tol_m, 0.0, 10.0)?;
        check_range(
            "consistency.coarse_agree_tol_m",
            self.coarse_agree_tol_m,
            0.0,
            10.0,
        )?;
        check_range("consistency.free_margin_m", self.free_margin_m, 0.0, 10.0)?;
        check_range(
            "consistency.coarse_free_margin_m",
            self.coarse_free_margin_m,
            0.0,
            10.0,
        )?;
        check_range(
            "consistency.free_margin_per_m",
            self.free_margin_per_m,
            -1e-12,
            1.0,
        )?;
        check_range(
            "consistency.max_violation_ratio",
            self.max_violation_ratio,
            -1e-12,
            1.0,
        )?;
        check_range(
            "consistency.coarse_max_violation_ratio",
            self.coarse_max_violation_ratio,
            -1e-12,
            1.0,
        )?;
        check_range(
            "consistency.tilted_max_wall_violation_m",
            self.tilted_max_wall_violation_m,
            -1e-12,
            1e6,
        )?;
        check_range(
            "consistency.wall_min_extent_m",
            self.wall_min_extent_m,
            0.0,
            100.0,
        )?;
        check_range(
            "consistency.coarse_points",
            self.coarse_points as f64,
            0.5,
            1e7,
        )
    }
}

/// Most surface one point stands for [m].
const MAX_POINT_SURFACE_M: f64 = 0.25;

/// One direction's test: the surface measured by one scan against the other's measurements.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tally {
    /// Surface tested [m].
    pub tested_m: f64,
    /// Surface on a surface the other sensor measured [m].
    pub agree_m: f64,
    /// Surface in space the other sensor saw as empty [m].
    pub violate_m: f64,
    /// Of that, surface of walls (groups at least `wall_min_extent_m` long), counted only when
    /// either sensor is tilted [m].
    pub violate_wall_m: f64,
}

impl Tally {
    /// Share of the points the other sensor could see that sit in its free space.
    pub fn violation_ratio(&self) -> f64 {
        ratio(self.violate_m, self.agree_m + self.violate_m)
    }
}

/// Both directions of the test.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Consistency {
    /// B's points against A's scan.
    pub b_in_a: Tally,
    /// A's points against B's scan.
    pub a_in_b: Tally,
}

impl Consistency {
    /// Share of both scans' measured surface that the other scan confirms, in [0, 1]: the
    /// support score.
    pub fn support(&self) -> f64 {
        ratio(
            self.agreeing_m(),
            self.b_in_a.tested_m + self.a_in_b.tested_m,
        )
    }

    /// Share of both scans' measured surface the other sensor could see (agreeing or not), in
    /// [0, 1]: the overlap the pose implies.
    pub fn overlap(&self) -> f64 {
        let visible = self.agreeing_m() + self.violating_m();
        ratio(visible, self.b_in_a.tested_m + self.a_in_b.tested_m)
    }

    /// The worse direction's violation ratio.
    pub fn violation_ratio(&self) -> f64 {
        self.b_in_a
            .violation_ratio()
            .max(self.a_in_b.violation_ratio())
    }

    /// Surface that agrees, both directions [m].
    pub fn agreeing_m(&self) -> f64 {
        self.b_in_a.agree_m + self.a_in_b.agree_m
    }

    /// Surface in the other sensor's free space, both directions [m].
    pub fn violating_m(&self) -> f64 {
        self.b_in_a.violate_m + self.a_in_b.violate_m
    }

    /// Of that, surface of walls, both directions, when either sensor is tilted; 0 for a level
    /// pair [m].
    pub fn wall_violating_m(&self) -> f64 {
        self.b_in_a.violate_wall_m + self.a_in_b.violate_wall_m
    }
}

fn ratio(num: f64, den: f64) -> f64 {
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// How strict a test is: refined poses are held to the sensor's noise, hypotheses to their
/// quantisation; and which points' presence in the other's free space is forgiven.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Strictness<'a> {
    pub agree_tol_m: f64,
    pub free_margin_m: f64,
    pub max_points: usize,
    pub forgiven: Option<&'a PassersBy>,
}

impl Strictness<'static> {
    /// For a refined pose: the sensor's noise, every point.
    pub fn strict(params: &ConsistencyParams) -> Self {
        Strictness {
            agree_tol_m: params.agree_tol_m,
            free_margin_m: params.free_margin_m,
            max_points: usize::MAX,
            forgiven: None,
        }
    }

    /// For an unrefined hypothesis: its quantisation, a subsample.
    pub fn coarse(params: &ConsistencyParams) -> Self {
        Strictness {
            agree_tol_m: params.coarse_agree_tol_m,
            free_margin_m: params.coarse_free_margin_m,
            max_points: params.coarse_points,
            forgiven: None,
        }
    }
}

impl Strictness<'_> {
    /// The same test with `passers_by` in the other's free space not counted against a pose.
    pub fn forgiving(self, passers_by: &PassersBy) -> Strictness<'_> {
        Strictness {
            forgiven: Some(passers_by),
            ..self
        }
    }
}

/// Tests `a_from_b` in both directions.
pub(crate) fn check_consistency(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    params: &ConsistencyParams,
    strictness: Strictness,
) -> Consistency {
    let all = Within::violation(f64::INFINITY);
    let (forgiven_a, forgiven_b) = forgiven_points(strictness);
    Consistency {
        b_in_a: tally(a, b, a_from_b, params, strictness, forgiven_b, all).unwrap_or_default(),
        a_in_b: tally(
            b,
            a,
            &a_from_b.inverse(),
            params,
            strictness,
            forgiven_a,
            all,
        )
        .unwrap_or_default(),
    }
}

/// What a pose must reach for [`check_consistency_within`] to finish testing it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Within {
    /// The most violation ratio kept [-].
    pub max_violation_ratio: f64,
    /// The least share of each scan's tested surface that agrees [-]; 0: no floor.
    pub min_agree_share: f64,
}

impl Within {
    /// A violation limit alone.
    pub fn violation(max_violation_ratio: f64) -> Self {
        Self {
            max_violation_ratio,
            min_agree_share: 0.0,
        }
    }
}

/// [`check_consistency`] for a pose kept only when its violation ratio is at most
/// `within.max_violation_ratio` and in each direction at least `within.min_agree_share` of the
/// tested surface agrees: `None` as soon as it is certain to miss either, or, once a spread
/// quarter of a scan is tested, nearly certain (violations at twice the limit, or agreement under
/// half the floor). But for those nearly certain exits, the answer of testing everything and
/// then the limits, at a fraction of the cost for the many hypotheses that fill the other
/// sensor's free space or put a scan where the other saw nothing.
pub(crate) fn check_consistency_within(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    params: &ConsistencyParams,
    strictness: Strictness,
    within: Within,
) -> Option<Consistency> {
    let (forgiven_a, forgiven_b) = forgiven_points(strictness);
    let b_in_a = tally(a, b, a_from_b, params, strictness, forgiven_b, within)?;
    let a_in_b = tally(
        b,
        a,
        &a_from_b.inverse(),
        params,
        strictness,
        forgiven_a,
        within,
    )?;
    let c = Consistency { b_in_a, a_in_b };
    (c.violation_ratio() <= within.max_violation_ratio).then_some(c)
}

/// The per-point forgiveness masks of A's and B's points, empty where nothing is forgiven.
fn forgiven_points<'a>(strictness: Strictness<'a>) -> (&'a [bool], &'a [bool]) {
    strictness
        .forgiven
        .map_or((&[], &[]), |p| (p.a.as_slice(), p.b.as_slice()))
}

/// A step coprime with `m` near `m`/φ: walking 0, step, 2·step, … modulo `m` visits every index
/// once, each new one far from those before.
fn spread_step(m: usize) -> usize {
    if m < 3 {
        return 1;
    }
    let mut step = ((m as f64) * 0.618_033_988_75) as usize;
    while gcd(step, m) != 1 {
        step += 1;
    }
    step
}

fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Share of the tested surface after which a sample twice over the violation limit rejects.
const SAMPLE_SHARE: f64 = 0.25;

/// Points tested between two checks of the early exit.
const EXIT_CHECK_POINTS: usize = 16;

/// Points of `src` moved by `dst_from_src` and tested against `dst`'s measurements; `None` once
/// the violation ratio is certain to exceed `within.max_violation_ratio` (whatever the untested
/// points turn out to be, the share of violations stays above it) or the agreeing share to stay
/// under `within.min_agree_share`, or a spread quarter makes either nearly certain. A point
/// marked in `forgiven` (per point of `src`, or empty) never counts as in `dst`'s free space.
fn tally(
    dst: &PreparedScan,
    src: &PreparedScan,
    dst_from_src: &Pose2,
    params: &ConsistencyParams,
    strictness: Strictness,
    forgiven: &[bool],
    within: Within,
) -> Option<Tally> {
    let rot = dst_from_src.rotation();
    let t = dst_from_src.translation();
    let n = src.view.points.len();
    let stride = n.div_ceil(strictness.max_points.max(1)).max(1);
    let src_origin = Point::from(t);
    let surface = |spacing: &f64| stride as f64 * spacing.min(MAX_POINT_SURFACE_M);
    let tested_m: f64 = src.spacing_m.iter().step_by(stride).map(surface).sum();
    let mut tally = Tally {
        tested_m,
        ..Tally::default()
    };
    let max_violation_ratio = within.max_violation_ratio;
    let min_agree_m = within.min_agree_share * tested_m;
    let early_exit = max_violation_ratio.is_finite() || min_agree_m > 0.0;
    let walls_count = !level(src, dst);
    let mut done_m = 0.0;
    // The tested points in an order that spreads over the scan from the start (a golden-ratio
    // walk over the subsample), so the early exit sees a fair sample of the scan early rather
    // than one wall.
    let m = n.div_ceil(stride);
    let step = spread_step(m);
    let mut j = 0;
    for i in 0..m {
        let idx = j * stride;
        j += step;
        if j >= m {
            j -= m;
        }
        let q = Point::from(rot.apply(&src.view.points[idx].coords) + t);
        let s = surface(&src.spacing_m[idx]);
        done_m += s;
        let forgive = forgiven.get(idx).is_some_and(|&f| f);
        match verdict(dst, &q, &src_origin, params, &strictness, forgive) {
            Verdict::Agrees => tally.agree_m += s,
            Verdict::Violates => {
                tally.violate_m += s;
                if walls_count && src.group_extent_m[idx] >= params.wall_min_extent_m {
                    tally.violate_wall_m += s;
                }
            }
            Verdict::Unknown => {}
        }
        if early_exit && i % EXIT_CHECK_POINTS == EXIT_CHECK_POINTS - 1 {
            // Certain: even if all the rest agrees, the share of violations stays too high.
            let best_agree = tally.agree_m + (tested_m - done_m).max(0.0);
            if tally.violate_m > max_violation_ratio * (best_agree + tally.violate_m)
                || best_agree < min_agree_m
            {
                return None;
            }
            // Near certain: a spread sample of a quarter of the scan already violates at twice
            // the limit (a pose that fits has few violations anywhere; people and noise make a
            // few per cent, not fifty).
            if done_m >= SAMPLE_SHARE * tested_m
                && (tally.violate_m > 2.0 * max_violation_ratio * (tally.agree_m + tally.violate_m)
                    || tally.agree_m < 0.5 * within.min_agree_share * done_m)
            {
                return None;
            }
        }
    }
    (tally.agree_m >= min_agree_m).then_some(tally)
}

/// What the other scan says of one point at a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// On a surface the other sensor measured.
    Agrees,
    /// In space the other sensor saw as empty.
    Violates,
    /// Neither: out of the other's view, behind what it measured, or near a surface.
    Unknown,
}

/// Every point's verdict at `a_from_b`, at the tolerances for a refined pose (what the test of
/// a refined pose counts, point by point): (B's points in A, A's points in B).
pub fn point_verdicts(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &Pose2,
    params: &ConsistencyParams,
) -> (Vec<Verdict>, Vec<Verdict>) {
    let strictness = Strictness::strict(params);
    let one_way = |dst: &PreparedScan, src: &PreparedScan, pose: &Pose2| {
        let (rot, t) = (pose.rotation(), pose.translation());
        let origin = Point::from(t);
        src.view
            .points
            .iter()
            .map(|p| {
                let q = Point::from(rot.apply(&p.coords) + t);
                verdict(dst, &q, &origin, params, &strictness, false)
            })
            .collect()
    };
    (one_way(a, b, a_from_b), one_way(b, a, &a_from_b.inverse()))
}

/// What `dst` says of `q` (in `dst`'s frame), measured by a sensor at `src_origin`: on a
/// surface it measured, in its free space (never when `forgiven`), or neither.
#[inline]
fn verdict(
    dst: &PreparedScan,
    q: &Point,
    src_origin: &Point,
    params: &ConsistencyParams,
    strictness: &Strictness,
    forgiven: bool,
) -> Verdict {
    match dst.polar.beam(crate::geometry::fast_atan2(q.y, q.x)) {
        Some(k) if agrees(dst, k, q, src_origin, strictness.agree_tol_m) => Verdict::Agrees,
        Some(k) if !forgiven && in_free_space(dst, k, q, strictness.free_margin_m, params) => {
            Verdict::Violates
        }
        _ => Verdict::Unknown,
    }
}

/// Passers-by: per point of each scan, whether it belongs to a small object (a group, §3.3.1,
/// bounded by range jumps on both sides, spanning at most `max_extent_m` end to end) that the
/// other scan confirms at none of the reference poses (at most half its points agree at each).
/// A pillar both sensors saw is confirmed at the true pose; a person who walked by is confirmed
/// nowhere. The free-space test forgives them ([`Strictness::forgiving`]).
#[derive(Debug, Clone)]
pub(crate) struct PassersBy {
    /// Per point of A.
    a: Vec<bool>,
    /// Per point of B.
    b: Vec<bool>,
}

impl PassersBy {
    /// The passers-by of both scans, judged at `references` (B's poses in A's frame), at
    /// `strictness`'s agreement tolerance.
    pub fn new(
        a: &PreparedScan,
        b: &PreparedScan,
        references: &[Pose2],
        params: &ConsistencyParams,
        strictness: Strictness,
        max_extent_m: f64,
    ) -> PassersBy {
        let inverse: Vec<Pose2> = references.iter().map(Pose2::inverse).collect();
        let one_way = |dst, src, at: &[Pose2]| {
            unconfirmed_small_objects(dst, src, at, params, &strictness, max_extent_m)
        };
        PassersBy {
            b: one_way(a, b, references),
            a: one_way(b, a, &inverse),
        }
    }
}

/// One scan's half of [`PassersBy::new`]: `src`'s points, confirmed by `dst` at
/// `dst_from_src_references`.
fn unconfirmed_small_objects(
    dst: &PreparedScan,
    src: &PreparedScan,
    dst_from_src_references: &[Pose2],
    params: &ConsistencyParams,
    strictness: &Strictness,
    max_extent_m: f64,
) -> Vec<bool> {
    let points = &src.view.points;
    let mut forgiven = vec![false; points.len()];
    // Each reference's rotation and translation, computed once.
    let frames: Vec<_> = dst_from_src_references
        .iter()
        .map(|pose| (pose.rotation(), pose.translation()))
        .collect();
    // Only agreement matters here: forgiven, the free-space test is skipped.
    let agrees_at = |(rot, t): &(crate::geometry::Rotation, crate::geometry::Vector),
                     idx: usize| {
        let q = Point::from(rot.apply(&points[idx].coords) + t);
        verdict(dst, &q, &Point::from(*t), params, strictness, true) == Verdict::Agrees
    };
    for g in &src.features.groups {
        if src.group_extent_m[g.first] > max_extent_m {
            continue;
        }
        let n = g.last - g.first + 1;
        let confirmed = frames.iter().any(|frame| {
            2 * (g.first..=g.last)
                .filter(|&idx| agrees_at(frame, idx))
                .count()
                > n
        });
        if !confirmed {
            forgiven[g.first..=g.last].fill(true);
        }
    }
    forgiven
}

/// True when `q` (in `dst`'s frame), measured by a sensor at `src_origin`, lies on a surface
/// `dst` measured, seen from the same side.
///
/// The side matters: a surface has one face toward each sensor that sees it, and two sensors on
/// opposite sides of a wall see two faces a wall's thickness apart. Without the test, rooms on
/// either side of a wall placed back to back "agree" on that wall with no free space violated
/// (each sensor's points lie behind the other's wall) — the commonest confident wrong pose in a
/// building of rectangular rooms. The source sensor may sit up to `tol` behind the surface's
/// line (a sensor just off the wall it is mounted on, a coarse pose). `k` is `dst`'s beam at
/// `q`'s bearing.
#[inline]
fn agrees(dst: &PreparedScan, k: usize, q: &Point, src_origin: &Point, tol: f64) -> bool {
    let Some((i, d2)) = dst.nearest_around(k, q) else {
        return false;
    };
    let p = dst.view.points[i];
    // Beyond a couple of point spacings from the partner the surface was not measured there.
    let spacing = dst.spacing_m[i].min(MAX_SPACING_M);
    let reach = tol + 2.0 * spacing;
    if d2 > reach * reach {
        return false;
    }
    match dst.normals[i] {
        Some(n) => {
            // Orient the normal toward dst's sensor (the origin); the source sensor must not be
            // behind the surface.
            let toward_dst = if n.dot(&p.coords) < 0.0 { n } else { -n };
            n.dot(&(q - p)).abs() <= tol && toward_dst.dot(&(src_origin - p)) >= -tol
        }
        None => d2 <= (tol + spacing).powi(2),
    }
}

/// True when `q` lies in `dst`'s free space with a clearance of at least the margin: every beam
/// whose ray passes within the margin of `q` (a window of ±asin(margin / r) around its bearing)
/// reached more than the margin beyond it (a floor hit as far as the floor), and the beams at its
/// bearing did return. The disk test, not a single-ray one, is what makes it fair to points near
/// a surface seen at grazing incidence (the wall a sensor is mounted on): they are within the
/// margin of that surface, so some ray in the window hits it short of them. Windows that leave
/// the field of view decide nothing. `k` is `dst`'s beam at `q`'s bearing.
#[inline]
fn in_free_space(
    dst: &PreparedScan,
    k: usize,
    q: &Point,
    margin_m: f64,
    params: &ConsistencyParams,
) -> bool {
    let r = q.coords.norm();
    let margin = margin_m + params.free_margin_per_m * r;
    if r <= margin {
        return false;
    }
    // A floor hit bounds free space as a wall hit does: the beam met nothing before the floor.
    let ranges = &dst.view.free_range_m;
    let n = ranges.len();
    // Evidence at the bearing itself: two of the three nearest beams returned (from a surface
    // or the floor).
    let lo3 = k.saturating_sub(1);
    let hi3 = (k + 1).min(n - 1);
    if ranges[lo3..=hi3].iter().filter(|r| r.is_finite()).count() < 2 {
        return false;
    }
    let half = (margin / r).min(1.0).asin();
    // The ceiling by truncation (`ceil` is a library call on baseline x86-64): x ≥ 0.
    let x = half / dst.view.bearing_step_rad.max(1e-6);
    let w = x as usize;
    let w = if (w as f64) < x { w + 1 } else { w }.min(MAX_WINDOW_BEAMS);
    if k < w || k + w >= n {
        return false;
    }
    dst.min_range(k - w, k + w) > r + margin
}

/// Widest beam window of the free-space test, each side [-].
const MAX_WINDOW_BEAMS: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::test_pairs::office_pair;
    use crate::register::{prepare, RegisterParams};
    use crate::scan::{Mount, Scan};

    /// A 10 × 7 m room with a pillar 5 m out that both sensors see from the south, A and B on
    /// the south wall 4 m apart facing north, and one person (a 0.2 m circle) in B's scan only;
    /// prepared, with B's true pose in A's frame.
    fn room_with_a_passer_by() -> (PreparedScan, PreparedScan, Pose2) {
        use crate::sim::{Circle, World};
        let mut world = World::new();
        world.add_rectangle(Point::new(0.0, 0.0), Point::new(10.0, 7.0));
        world.add_circle(Circle {
            center: Point::new(5.0, 5.0),
            radius_m: 0.15,
        });
        let person = Circle {
            center: Point::new(5.0, 2.5),
            radius_m: 0.2,
        };
        let north = std::f64::consts::FRAC_PI_2;
        crate::register::test_pairs::simulated_pair_with_people(
            &world,
            &Pose2::new(3.0, 0.1, north),
            &Pose2::new(7.0, 0.1, north),
            (&[], &[person]),
            4,
        )
    }

    #[test]
    fn a_passer_by_in_free_space_is_forgiven_and_a_pillar_both_saw_is_not() {
        let (a, b, truth) = room_with_a_passer_by();
        let params = ConsistencyParams::default();
        let strict = Strictness::strict(&params);
        // The surface of each scan in the other's free space at `pose` that is forgiven when
        // the passers-by are judged at `references`: (B's in A, A's in B).
        let forgiven = |pose: &Pose2, references: &[Pose2], max_extent_m: f64| {
            let passers_by = PassersBy::new(&a, &b, references, &params, strict, max_extent_m);
            let plain = check_consistency(&a, &b, pose, &params, strict);
            let forgiving = check_consistency(&a, &b, pose, &params, strict.forgiving(&passers_by));
            (
                plain.b_in_a.violate_m - forgiving.b_in_a.violate_m,
                plain.a_in_b.violate_m - forgiving.a_in_b.violate_m,
            )
        };
        // At the truth: the person B saw stands where A saw through to the far wall; its
        // visible arc (about 0.6 m of circumference, each point's surface capped) is forgiven,
        // and nothing of A's was in B's free space.
        let (b_in_a, a_in_b) = forgiven(&truth, &[truth], 0.5);
        assert!(b_in_a > 0.2 && b_in_a < 0.8, "{b_in_a}");
        assert_eq!(a_in_b, 0.0);
        // Nothing else is: forgiven, the truth is clean.
        let passers_by = PassersBy::new(&a, &b, &[truth], &params, strict, 0.5);
        let check = check_consistency(&a, &b, &truth, &params, strict.forgiving(&passers_by));
        assert_eq!(check.violating_m(), 0.0);
        // B moved 1 m west: its pillar lands in A's free space. Judged against the truth (or
        // against both poses), where the pillar agrees, it is no passer-by; judged against the
        // moved pose alone, it is one.
        let moved = Pose2::new(truth.x, truth.y + 1.0, truth.theta);
        let (confirmed, _) = forgiven(&moved, &[truth], 0.5);
        let (confirmed_somewhere, _) = forgiven(&moved, &[moved, truth], 0.5);
        let (unconfirmed, _) = forgiven(&moved, &[moved], 0.5);
        assert_eq!(confirmed, confirmed_somewhere);
        assert!(
            unconfirmed > confirmed + 0.1,
            "{unconfirmed} against {confirmed}"
        );
        // Objects longer than the limit are never passers-by.
        assert_eq!(forgiven(&truth, &[truth], 0.1), (0.0, 0.0));
    }

    #[test]
    fn wall_in_free_space_is_counted_for_a_tilted_pair_and_a_passer_by_is_not() {
        let (a, mut b, truth) = room_with_a_passer_by();
        let params = ConsistencyParams::default();
        let strict = Strictness::strict(&params);
        let check = |a: &PreparedScan, b: &PreparedScan, pose: &Pose2| {
            check_consistency(a, b, pose, &params, strict)
        };
        // 0.3 m east of the truth: the room's walls in the other's free space.
        let off = Pose2::new(truth.x + 0.3, truth.y, truth.theta);
        // Level: never counted.
        for pose in [truth, off] {
            assert_eq!(check(&a, &b, &pose).wall_violating_m(), 0.0);
        }
        // B tilted (the flag alone: its points stay as they are).
        b.view.pitch_rad = 0.1;
        // At the truth the person B saw is in A's free space, a group shorter than a wall.
        let at_truth = check(&a, &b, &truth);
        assert!(at_truth.violating_m() > 0.2, "{at_truth:?}");
        assert_eq!(at_truth.wall_violating_m(), 0.0);
        // Off it, walls are, in both directions.
        let at_off = check(&a, &b, &off);
        assert!(at_off.b_in_a.violate_wall_m > 0.1, "{at_off:?}");
        assert!(at_off.a_in_b.violate_wall_m > 0.1, "{at_off:?}");
        assert!(at_off.wall_violating_m() <= at_off.violating_m());
        // With every group too short to be wall, none is.
        let short = ConsistencyParams {
            wall_min_extent_m: 100.0,
            ..params.clone()
        };
        let c = check_consistency(&a, &b, &off, &short, Strictness::strict(&short));
        assert_eq!(c.wall_violating_m(), 0.0);
        assert!(c.violating_m() > 0.1);
    }

    #[test]
    fn point_verdicts_are_what_the_strict_test_counts() {
        let (a, b, truth) = room_with_a_passer_by();
        let params = ConsistencyParams::default();
        // At the truth (the person in A's free space) and 0.3 m off (walls in free space too).
        for pose in [truth, Pose2::new(truth.x + 0.3, truth.y, truth.theta)] {
            let (b_in_a, a_in_b) = point_verdicts(&a, &b, &pose, &params);
            let sum = |scan: &PreparedScan, verdicts: &[Verdict], of: Verdict| -> f64 {
                verdicts
                    .iter()
                    .zip(&scan.spacing_m)
                    .filter(|(v, _)| **v == of)
                    .map(|(_, s)| s.min(MAX_POINT_SURFACE_M))
                    .sum()
            };
            let check = check_consistency(&a, &b, &pose, &params, Strictness::strict(&params));
            assert!(check.violating_m() > 0.1, "{check:?}");
            for (tally, scan, verdicts) in
                [(check.b_in_a, &b, &b_in_a), (check.a_in_b, &a, &a_in_b)]
            {
                assert!((tally.agree_m - sum(scan, verdicts, Verdict::Agrees)).abs() < 1e-9);
                assert!((tally.violate_m - sum(scan, verdicts, Verdict::Violates)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn a_floor_hit_bounds_free_space_as_far_as_the_floor() {
        // Pitched 30° nose down at 1 m, every beam of ±45° meets the floor: slant d = 2 / cos θ,
        // 2·cos 30° = 1.73 m ahead horizontally.
        let mount = Mount {
            height_m: Some(1.0),
            pitch_rad: 30f64.to_radians(),
        };
        let step = 0.25f64.to_radians();
        let n = 361;
        let first = -45f64.to_radians();
        let ranges = (0..n)
            .map(|i| 2.0 / (first + i as f64 * step).cos())
            .collect();
        let scan = Scan::uniform(first, step, ranges, 0.1, 30.0).unwrap();
        let params = RegisterParams::default();
        let a = prepare(&scan, &mount, &params);
        assert_eq!(a.view.floor_hits, n);
        assert!(a.view.points.is_empty());
        let c = &params.consistency;
        let k = a.polar_beam(0.0).unwrap();
        // 1 m ahead: the beams around it crossed it to the floor, 0.73 m beyond.
        assert!(in_free_space(
            &a,
            k,
            &Point::new(1.0, 0.0),
            c.free_margin_m,
            c
        ));
        // 2.5 m ahead: beyond where the beams met the floor, nothing is known.
        assert!(!in_free_space(
            &a,
            k,
            &Point::new(2.5, 0.0),
            c.free_margin_m,
            c
        ));
    }

    #[test]
    fn spread_step_visits_every_index_once() {
        for m in [1, 2, 3, 4, 10, 250, 251, 1081] {
            let step = spread_step(m);
            let mut seen = vec![false; m];
            let mut j = 0;
            for _ in 0..m {
                assert!(!seen[j], "m = {m}: {j} twice");
                seen[j] = true;
                j = (j + step) % m;
            }
            assert!(seen.iter().all(|&s| s));
        }
    }

    #[test]
    fn an_agreement_floor_drops_a_pose_that_puts_a_scan_where_the_other_saw_nothing() {
        let (a, b, truth) = office_pair();
        let params = ConsistencyParams::default();
        let coarse = Strictness::coarse(&params);
        let limit = Within::violation(params.coarse_max_violation_ratio);
        let floor = Within {
            min_agree_share: 0.1,
            ..limit
        };
        // B 200 m away: nothing agrees and nothing contradicts, so the violation limit alone
        // keeps it.
        let away = Pose2::new(200.0, 0.0, 0.0) * truth;
        let kept = check_consistency_within(&a, &b, &away, &params, coarse, limit)
            .expect("nothing contradicts it");
        assert_eq!(kept.agreeing_m(), 0.0);
        assert!(check_consistency_within(&a, &b, &away, &params, coarse, floor).is_none());
        // The true pose clears the floor with the same tallies as without it.
        let full = check_consistency(&a, &b, &truth, &params, coarse);
        for t in [full.b_in_a, full.a_in_b] {
            assert!(t.agree_m > 0.1 * t.tested_m, "{t:?}");
        }
        let floored = check_consistency_within(&a, &b, &truth, &params, coarse, floor)
            .expect("the true pose agrees");
        assert!((floored.agreeing_m() - full.agreeing_m()).abs() < 1e-9);
        // A floor the truth cannot reach in one direction drops it.
        let b_share = full.b_in_a.agree_m / full.b_in_a.tested_m;
        let a_share = full.a_in_b.agree_m / full.a_in_b.tested_m;
        let above = Within {
            min_agree_share: b_share.min(a_share) + 0.01,
            ..limit
        };
        assert!(check_consistency_within(&a, &b, &truth, &params, coarse, above).is_none());
    }

    #[test]
    fn early_exit_keeps_a_good_pose_exactly_and_rejects_a_bad_one() {
        let (a, b, truth) = office_pair();
        let params = ConsistencyParams::default();
        let coarse = Strictness::coarse(&params);
        let limit = params.coarse_max_violation_ratio;
        let full = check_consistency(&a, &b, &truth, &params, coarse);
        assert!(full.violation_ratio() <= limit);
        let within =
            check_consistency_within(&a, &b, &truth, &params, coarse, Within::violation(limit))
                .expect("the true pose is consistent");
        for (x, y) in [(within.b_in_a, full.b_in_a), (within.a_in_b, full.a_in_b)] {
            assert!((x.agree_m - y.agree_m).abs() < 1e-9);
            assert!((x.violate_m - y.violate_m).abs() < 1e-9);
            assert!((x.tested_m - y.tested_m).abs() < 1e-9);
        }
        // B turned by 90° about its own position fills A's free space.
        let wrong = truth * Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let full = check_consistency(&a, &b, &wrong, &params, coarse);
        assert!(full.violation_ratio() > limit, "{}", full.violation_ratio());
        assert!(check_consistency_within(
            &a,
            &b,
            &wrong,
            &params,
            coarse,
            Within::violation(limit)
        )
        .is_none());
    }
}
