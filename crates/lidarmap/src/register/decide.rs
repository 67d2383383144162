//! Which hypothesis, and how sure: the shortlist, refinement and the confidence judgement.
//!
//! 1. **Shortlist.** The strongest hypotheses by votes, and every hypothesis at the strongest
//!    `full_rotations` rotations, and the `full_rotation_point_peaks` strongest point-pair
//!    hypotheses at each of the strongest `point_rotations` (at most four distinct survivors
//!    join), are tested for free-space consistency
//!    (§3.5) with a tolerance fit for an unrefined pose and ranked by the surface that agrees
//!    minus the surface that contradicts (one beyond the strongest by votes is dropped once
//!    either scan is certain to have less than a quarter of `full_rotation_min_evidence` of its
//!    surface agreeing, or a spread quarter of it shows less than an eighth: it is most unlikely
//!    to count, and most hypotheses put a scan where the other saw nothing, which no free-space
//!    exit cuts short); the first few *distinct* survivors (more than `distinct_m` or
//!    `distinct_deg` apart) go on: at most `refined` of those found by votes, and at most eight
//!    more beyond them, so that the thousands tested beyond the votes never crowd out the
//!    strongest by votes (one of those near a survivor found by votes that the slots crowded out
//!    counts as found by votes). One of the strongest that fails is aligned briefly and tested
//!    again (a vote peak can sit half a metre from its pose). The best `clean_candidates` distinct
//!    ones the coarse test found clean (nothing in free space), beyond those, are held in
//!    reserve. The paper's MATCH (eq. 14) is computed for the poses that are refined and
//!    reported with the result, but does not rank: it rewards aligned segments wherever they
//!    are, and ranks wall-rich wrong poses too high at low overlap.
//! 2. **Refine** each survivor ([`refine`](super::refine)) and test it again, now at sensor-noise
//!    tolerance: its support (the share of both scans' points that the other scan confirms), its
//!    overlap and its violation ratio.
//! 3. **Judge.** A pose only the full rotations found (none of the strongest by votes refined to
//!    it) counts only when its evidence is at least `full_rotation_min_evidence` of both scans'
//!    surface, or `segment_backed_min_evidence` where the two scans' segments agree as well (the
//!    paper's MATCH at the pose at least `segment_backed_min_match`). When no candidate is
//!    consistent and supported enough, the reserve is refined too and all are judged again; a
//!    pose only the reserve found counts only when it is still clean refined, with evidence of
//!    at least `clean_min_evidence` of both scans' surface. When still
//!    nothing is consistent (level sensors), the **corridor search**: hypotheses whose position is
//!    at least twice as uncertain along one direction as across it lie along a corridor's walls,
//!    where the truth can be metres from any vote peak; their lines are sampled with the coarse
//!    test every 0.2 m up to `corridor_reach_m` either side and the best local maxima refined, as
//!    candidates beyond the votes. The
//!    best-supported consistent candidate, refined in full (when it fails then, the next one
//!    refined in full, and so on; the one that failed still counts as an alternative), is
//!    - `matched` when it has enough agreeing points, its pose is well determined (the
//!      covariance's largest position and heading deviations are small: a bare corridor is not)
//!      and no distinct consistent alternative comes within `ambiguity_ratio` of its evidence,
//!      with contradicted surface weighted 10× or `doubt_contradiction_weight` (an answer that
//!      puts a metre of one scan in the other's free space is doubted when a cleaner pose
//!      explains a fair part as much; for level sensors, a pose too weak to be a match itself
//!      doubts an answer agreeing on `forgiven_doubt_min_agreeing_m` only for what the answer's
//!      passers-by do not explain), none would but for passers-by (small objects within
//!      `passer_by_m` that the other scan does not confirm at the answer, forgiven in both:
//!      with people about, the pose that hides them is cleaner than the truth), and — once the
//!      slide search and the evidence scan (step 4) have settled the answer — none at about its
//!      heading agrees on more surface while contradicting at most
//!      `outexplained_max_violation_m`;
//!    - `ambiguous` when it is good but a distinct alternative is about as good (symmetric
//!      corridors, repeated rooms) or its pose is not determined along some direction;
//!    - `no_match` when nothing is consistent and supported enough.
//! 4. **Slide search.** Narrow refinements from starts either side of the answer along its least
//!    certain direction; a pose with more evidence replaces it (the status stands, but for the
//!    last test of step 3). Along a corridor the refinement's wide first gate can settle 0.2 m off.
//!    Then, where the answer's position is at least twice as uncertain along one direction as
//!    across it, the **evidence scan**: the strict evidence every 2 cm along it up to
//!    `scan_reach_m` either side, the best sample refined with a 5 cm gate (a basin narrower
//!    than the slide's starts are apart).
//! 5. **Rival scan.** A `matched` answer whose position at its heading is at least twice as
//!    uncertain along one direction as across it is sampled every 5 cm along that direction from
//!    `distinct_m` out to `rival_reach_m` either side; a sample that rivals the answer (step 3's
//!    test, in full) makes it `ambiguous` and is reported first among the alternatives. Along a
//!    hall's walls a few small bumps make the covariance look pinned while a pose a metre along
//!    explains nearly as much.
//!
//! With a [`Region`] ([`register_near`](super::register_near)), only candidates in it count, at
//! every step: the shortlist, the answer, the slide and evidence scans' moves, the alternatives
//! and the rivals.
//!
//! A wrong `matched` is the worst outcome — a wrong map that looks right — so every doubt goes
//! to `ambiguous` or `no_match`.

use crate::geometry::{angle_diff, Pose2};
use crate::params::{check_closed, check_range};
use crate::register::consistency::{
    check_consistency, check_consistency_within, Consistency, PassersBy, Strictness, Within,
};
use crate::register::hypotheses::{point_pair_hypotheses, Hypothesis};
use crate::register::prepared::{level, PreparedScan};
use crate::register::refine::{information, refine, RefineParams, Refinement};
use crate::register::score::{match_score, ScoreScratch};
use crate::register::RegisterParams;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Parameters of the shortlist and the judgement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecisionParams {
    /// Hypotheses tested for consistency, strongest votes first [-].
    pub scored: usize,
    /// Of those, the strongest this many that fail the coarse test, each with at least 60 % of
    /// the strongest one's votes, are aligned briefly (a few ICP steps) and tested again: a vote
    /// peak can sit half a metre from the pose it stands for, far enough to put walls in the
    /// other sensor's free space [-].
    pub rescued: usize,
    /// Every hypothesis at the strongest this many rotations (ranked by their strongest
    /// hypothesis) is tested as well, however few votes it has: at the right rotation the true
    /// translation's peak can rank in the middle of that rotation's peaks, behind crossings of
    /// unrelated parallel walls (a simulated yujin-office pair at 23 % overlap: 26th of 48 at
    /// the strongest rotation, 697th by votes) [-]. 0: by votes only. The default, 36, is every
    /// rotation the histogram gives (`hypotheses.max_rotations` peaks, each with
    /// `rotation_neighbours` either side): the truths of nine held-out pairs at 20–30 % overlap
    /// that came out `no_match` ranked 144th–1,663rd of about 1,728 by votes, at rotations
    /// outside the strongest 8 (in a building of right angles a rotation's three aliases vote
    /// about as much). Not for a pair with a tilted sensor: seeing only the walls near it (its
    /// farther beams end on the floor), it fits elsewhere by chance too often (in the tilted
    /// 50-sensor maps about half the pairs it added were wrong, and one site came out 9.6 m off;
    /// with every rotation, seed 3's tilted yujin-office-50 placed 34 sensors instead of 50).
    pub full_rotations: usize,
    /// A pose only that search found (no candidate from the `scored` strongest refined to it)
    /// counts, as the answer or as an alternative, only when its evidence (surface agreeing
    /// minus 10× surface in the other's free space) is at least this share of both scans'
    /// surface: the more poses tested, the likelier one fits by chance (without it a 15.6 m
    /// shift at 9 % overlap matched, support 0.22; with the support alone, a tilted pair 3 m off
    /// with 0.67 m in free space, support 0.36) [-].
    pub full_rotation_min_evidence: f64,
    /// … or at least this share, when the two scans' segments also agree there: the paper's
    /// MATCH (eq. 14) at the pose is at least `segment_backed_min_match`. At 20–30 % overlap a
    /// true pose only the full rotations find can have no more than a quarter of the surface
    /// agreeing; the chance fits with as little are mostly clutter that agrees without one wall
    /// segment of one scan lying on one of the other's [-].
    pub segment_backed_min_evidence: f64,
    /// The MATCH that backs such a pose (about one segment pair shared end to end scores 1) [-].
    pub segment_backed_min_match: f64,
    /// When none of the strongest candidates is consistent once refined, up to this many more
    /// are refined: the best of those the coarse test found clean (none of either scan's surface
    /// in the other's free space, at least `min_agreeing_m` agreeing) that the strongest crowded
    /// out. A wrong pose that lays long walls over each other explains more at the coarse
    /// tolerance, contradictions and all, than the truth of a pair that shares little (an L
    /// corridor's two arms laid over each other, against a truth at 15–30 % overlap) [-].
    /// 0: none.
    pub clean_candidates: usize,
    /// A pose only those found counts only when, refined, it is still clean and its evidence is
    /// at least this share of both scans' surface (the more poses refined, the likelier one fits
    /// by chance) [-].
    pub clean_min_evidence: f64,
    /// At each of the strongest `point_rotations` rotations, this many hypotheses more from
    /// point pairs (two points on a surface, their normals agreeing, vote for the translation that
    /// puts one on the other): where two scans share shelves, desks and door frames rather than
    /// walls long enough for a segment in both, line pairs and edge points miss the translation;
    /// they count as found by the full rotations [-]. 0: none.
    pub full_rotation_point_peaks: usize,
    /// The rotations the point pairs vote at, the strongest first (ranked as the full rotations
    /// are). For tilted sensors too, which see furniture and door frames more than long walls
    /// (unlike the full rotations, which put tilted maps off: BENCHMARKS.md, *Point pairs for
    /// tilted sensors*) [-].
    pub point_rotations: usize,
    /// Distinct consistent hypotheses refined, at most [-] …
    pub refined: usize,
    /// … each with at least this share of the strongest one's coarse evidence (surface agreeing
    /// minus 3× surface contradicting, at the coarse tolerances) [-].
    pub min_coarse_share: f64,
    /// Two poses farther apart than this are distinct [m] …
    pub distinct_m: f64,
    /// … or turned more than this [deg].
    pub distinct_deg: f64,
    /// A distinct alternative (determined or not) with at least this share of the best one's
    /// evidence (surface agreeing minus 10× surface in the other's free space) makes the result
    /// ambiguous [-].
    pub ambiguity_ratio: f64,
    /// An alternative counts only when its violation ratio exceeds the best's by at most this
    /// [-]: it contradicts the scans no more than the answer does, up to noise and passers-by.
    pub violation_slack: f64,
    /// An alternative also makes the result ambiguous when it has `ambiguity_ratio` of the best
    /// one's evidence counted with surface in the other's free space weighted this much instead
    /// of 10×: an answer that puts a metre of one scan where the other saw free space is in
    /// doubt when a pose that contradicts less explains a fair part as much (most of the false
    /// matches this catches are a room's 180° twin) [-].
    pub doubt_contradiction_weight: f64,
    /// At that weight, a candidate too weak to be a match itself (agreeing on less than
    /// `min_agreeing_m`) is weighed against an answer agreeing on at least this much with the
    /// answer's passers-by forgiven (small objects within `passer_by_m` the other scan does not
    /// confirm at it): five people in a scan put half a metre to a metre and a half of a right
    /// answer's 11–38 m in the other's free space, and a pose seeing next to nothing in common
    /// then doubted it. Below this, anything in free space still leaves so little overlap about
    /// as likely as the answer: the wrong answers that rule alone kept from `matched` (8 m and
    /// more off, twins at under 10 % overlap) agreed on 4.7–6.8 m. Level sensors only (a tilted
    /// room's 90° twin had 0.73 m of short groups in free space) [m].
    pub forgiven_doubt_min_agreeing_m: f64,
    /// A distinct alternative that agrees on more surface than the answer (after the slide
    /// search and the evidence scan) also makes it ambiguous when it puts at most this much
    /// surface in the other sensor's free space, however much cleaner the answer is: a shifted
    /// pose that explains more and contradicts only a few decimetres says the scans fit in more
    /// than one place along the same walls. (In the five pair reports it turns four false
    /// matches ambiguous and no right answer; without the heading limit below it costs right
    /// answers whose 180° twins explain more, and 50-sensor maps their bridging pairs:
    /// BENCHMARKS.md) [m] …
    pub outexplained_max_violation_m: f64,
    /// … when it is turned at most this from the answer [deg].
    pub outexplained_max_turn_deg: f64,
    /// Least agreeing surface (both scans together) for a match [m].
    pub min_agreeing_m: f64,
    /// Least support (share of both scans' surface confirmed by the other) for a match [-].
    pub min_support: f64,
    /// Least support of a match between two sensors hidden from each other (each behind a
    /// surface the other measured) [-]. (At 0.35, in the five pair reports, it made four right
    /// answers ambiguous, supports 0.22–0.34 in cluttered labs, and caught one wrong one, support
    /// 0.17; at 0.2 it catches that one alone.)
    pub min_hidden_support: f64,
    /// Largest position standard deviation of a match, along its weakest direction [m].
    pub max_position_std_m: f64,
    /// Largest heading standard deviation of a match [deg].
    pub max_heading_std_deg: f64,
    /// Alternatives reported [-].
    pub alternatives: usize,
    /// Starts either side of the answer, along its least certain direction, from which a
    /// narrow refinement looks for a better optimum nearby (a corridor's wide first gate can pull
    /// the refinement a few decimetres along it) [-]. 0: no search.
    pub slide_steps: usize,
    /// Spacing of those starts, and the narrow refinement's first gate [m].
    pub slide_step_m: f64,
    /// Where the answer's position deviation along its least certain direction is under this
    /// many times that across it, the slide search starts across that direction too: with the
    /// position about as certain along every direction, the least certain one points anywhere
    /// [-]. 1 or less: along it only.
    pub slide_across_anisotropy: f64,
    /// Where the answer's position is at least twice as uncertain along one direction as across
    /// it (a corridor), the evidence is sampled every 2 cm up to this far either side along it
    /// and the best sample refined with a 5 cm gate: a true pose's basin there can be too narrow
    /// for the slide search [m]. 0: no scan.
    pub scan_reach_m: f64,
    /// Where the answer's position is at least twice as uncertain along one direction as across
    /// it, the evidence is also sampled every 5 cm from `distinct_m` out to this far either side
    /// along it; the best sample on each side, tested in full, that rivals the answer makes it
    /// ambiguous: down a corridor whose walls have a few small bumps the covariance can look
    /// pinned while a pose a metre along explains nearly as much [m]. 0: no rival scan.
    pub rival_reach_m: f64,
    /// When no candidate is consistent, the coarse test is also sampled every 0.2 m up to this
    /// far either side along the weak axis of each candidate found by votes that lies along a
    /// corridor's walls (its position twice as uncertain along one direction as across it), and
    /// the best local maxima are refined as candidates beyond the votes: in a corridor the two
    /// scans' segments of one wall need not share any length at the truth, so the translation
    /// along it has no vote peak. Level sensors only [m]. 0: no search.
    pub corridor_reach_m: f64,
    /// A distinct alternative also makes the answer ambiguous when it would rival it but for
    /// passers-by: small objects (groups no longer than this end to end) in the other sensor's
    /// free space that the other scan does not confirm at the answer, forgiven in both. With
    /// people about, the pose that hides them in the other's shadow is cleaner than the truth and
    /// every twin (the periodic corridor with five people: 10 of 24 single-scan pairs were false
    /// matches). The forgiven rival must then contradict at most 0.1 m more than the answer and
    /// be acceptable by itself; only ever a doubt there (but see
    /// `forgiven_doubt_min_agreeing_m`) [m]. 0: off.
    pub passer_by_m: f64,
}

impl Default for DecisionParams {
    fn default() -> Self {
        Self {
            scored: 400,
            rescued: 16,
            full_rotations: 36,
            full_rotation_min_evidence: 0.3,
            segment_backed_min_evidence: 0.25,
            segment_backed_min_match: 0.5,
            full_rotation_point_peaks: 12,
            clean_candidates: 8,
            clean_min_evidence: 0.2,
            point_rotations: 12,
            refined: 32,
            min_coarse_share: 0.3,
            distinct_m: 0.5,
            distinct_deg: 5.0,
            ambiguity_ratio: 0.7,
            violation_slack: 0.015,
            doubt_contradiction_weight: 50.0,
            forgiven_doubt_min_agreeing_m: 8.0,
            outexplained_max_violation_m: 0.5,
            outexplained_max_turn_deg: 10.0,
            min_agreeing_m: 4.0,
            min_support: 0.15,
            min_hidden_support: 0.2,
            max_position_std_m: 0.05,
            max_heading_std_deg: 0.5,
            alternatives: 3,
            slide_steps: 3,
            slide_step_m: 0.2,
            slide_across_anisotropy: 2.0,
            scan_reach_m: 0.4,
            rival_reach_m: 3.0,
            corridor_reach_m: 20.0,
            passer_by_m: 0.5,
        }
    }
}

impl DecisionParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        check_range("decision.scored", self.scored as f64, 0.5, 1e7)?;
        check_closed(
            "decision.full_rotations",
            self.full_rotations as f64,
            0.0,
            1e6,
        )?;
        check_closed(
            "decision.full_rotation_min_evidence",
            self.full_rotation_min_evidence,
            0.0,
            1.0,
        )?;
        check_closed(
            "decision.segment_backed_min_evidence",
            self.segment_backed_min_evidence,
            0.0,
            1.0,
        )?;
        check_closed(
            "decision.segment_backed_min_match",
            self.segment_backed_min_match,
            0.0,
            1e6,
        )?;
        check_closed(
            "decision.clean_candidates",
            self.clean_candidates as f64,
            0.0,
            1e4,
        )?;
        check_closed(
            "decision.clean_min_evidence",
            self.clean_min_evidence,
            0.0,
            1.0,
        )?;
        check_closed(
            "decision.full_rotation_point_peaks",
            self.full_rotation_point_peaks as f64,
            0.0,
            1e4,
        )?;
        check_closed(
            "decision.point_rotations",
            self.point_rotations as f64,
            0.0,
            1e6,
        )?;
        check_closed("decision.rescued", self.rescued as f64, 0.0, 1e7)?;
        check_range("decision.refined", self.refined as f64, 0.5, 1e4)?;
        check_closed("decision.min_coarse_share", self.min_coarse_share, 0.0, 1.0)?;
        check_range("decision.distinct_m", self.distinct_m, 0.0, 100.0)?;
        check_range("decision.distinct_deg", self.distinct_deg, 0.0, 180.0)?;
        check_closed("decision.ambiguity_ratio", self.ambiguity_ratio, 0.0, 1.0)?;
        check_closed("decision.violation_slack", self.violation_slack, 0.0, 1.0)?;
        check_closed(
            "decision.doubt_contradiction_weight",
            self.doubt_contradiction_weight,
            0.0,
            1e6,
        )?;
        check_closed(
            "decision.forgiven_doubt_min_agreeing_m",
            self.forgiven_doubt_min_agreeing_m,
            0.0,
            1e6,
        )?;
        check_closed(
            "decision.outexplained_max_violation_m",
            self.outexplained_max_violation_m,
            0.0,
            1e6,
        )?;
        check_closed(
            "decision.outexplained_max_turn_deg",
            self.outexplained_max_turn_deg,
            0.0,
            180.0,
        )?;
        check_closed("decision.min_agreeing_m", self.min_agreeing_m, 0.0, 1e7)?;
        check_closed("decision.min_support", self.min_support, 0.0, 1.0)?;
        check_closed(
            "decision.min_hidden_support",
            self.min_hidden_support,
            0.0,
            1.0,
        )?;
        check_range(
            "decision.max_position_std_m",
            self.max_position_std_m,
            0.0,
            100.0,
        )?;
        check_range(
            "decision.max_heading_std_deg",
            self.max_heading_std_deg,
            0.0,
            180.0,
        )?;
        check_closed("decision.alternatives", self.alternatives as f64, 0.0, 1e4)?;
        check_closed("decision.slide_steps", self.slide_steps as f64, 0.0, 100.0)?;
        check_range("decision.slide_step_m", self.slide_step_m, 0.0, 10.0)?;
        check_closed(
            "decision.slide_across_anisotropy",
            self.slide_across_anisotropy,
            0.0,
            1e3,
        )?;
        check_closed("decision.scan_reach_m", self.scan_reach_m, 0.0, 10.0)?;
        check_closed("decision.rival_reach_m", self.rival_reach_m, 0.0, 100.0)?;
        check_closed(
            "decision.corridor_reach_m",
            self.corridor_reach_m,
            0.0,
            1000.0,
        )?;
        check_closed("decision.passer_by_m", self.passer_by_m, 0.0, 10.0)
    }

    /// True when `p` and `q` are farther apart than `distinct_m` or `distinct_deg`.
    pub(crate) fn distinct(&self, p: &Pose2, q: &Pose2) -> bool {
        let (dt, dr) = p.distance_to(q);
        dt > self.distinct_m || dr > self.distinct_deg.to_radians()
    }
}

/// Where B may be, for [`register_near`](super::register_near): within `radius_m` of
/// `around`'s position and `turn_deg` of its heading (B's pose in A's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// The rough pose [m, rad].
    pub around: Pose2,
    /// How far B's position may be from it [m].
    pub radius_m: f64,
    /// How far B's heading may be from it [deg].
    pub turn_deg: f64,
}

impl Region {
    /// Largest radius accepted [m] …
    pub const MAX_RADIUS_M: f64 = 1000.0;
    /// … and largest turn [deg].
    pub const MAX_TURN_DEG: f64 = 180.0;

    /// True when `pose` is in the region.
    pub fn contains(&self, pose: &Pose2) -> bool {
        let (dt, dr) = pose.distance_to(&self.around);
        dt <= self.radius_m && dr <= self.turn_deg.to_radians()
    }

    /// Checks the region: a finite pose, a radius in (0, [`MAX_RADIUS_M`](Self::MAX_RADIUS_M)]
    /// and a turn in (0, [`MAX_TURN_DEG`](Self::MAX_TURN_DEG)].
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        if !self.around.is_finite() {
            return Err(crate::ParamError {
                name: "region.around",
                value: format!("{:?}", self.around),
                reason: "must be a finite pose",
            });
        }
        check_range("region.radius_m", self.radius_m, 0.0, Self::MAX_RADIUS_M)?;
        check_range("region.turn_deg", self.turn_deg, 0.0, Self::MAX_TURN_DEG)
    }
}

/// How sure the registration is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// One consistent pose, clearly better than any distinct alternative.
    Matched,
    /// A consistent pose, but a distinct alternative is about as good or the pose is not
    /// determined along some direction.
    Ambiguous,
    /// Nothing consistent and supported enough: no real overlap, or too little structure.
    NoMatch,
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Status::Matched => "matched",
            Status::Ambiguous => "ambiguous",
            Status::NoMatch => "no_match",
        })
    }
}

/// A distinct candidate pose and how well it did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alternative {
    /// B's pose in A's frame.
    pub a_from_b: Pose2,
    /// Its support (see [`Registration::score`]).
    pub score: f64,
    /// Its implied overlap.
    pub overlap: f64,
    /// Its free-space violation ratio.
    pub violation_ratio: f64,
}

/// Counts and timings behind a result.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// Segments of A and B.
    pub segments: (usize, usize),
    /// Edge points of A and B.
    pub edge_points: (usize, usize),
    /// Hypotheses generated.
    pub hypotheses: usize,
    /// Distinct consistent hypotheses refined.
    pub refined: usize,
    /// Refinement iterations of the result.
    pub iterations: usize,
    /// Wall time of `register` [ms].
    pub time_ms: f64,
}

/// The answer of [`register`](super::register).
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// How sure.
    pub status: Status,
    /// B's pose in A's frame; `None` for `no_match`.
    pub a_from_b: Option<Pose2>,
    /// Support of the pose: the share of both scans' measured surface that the other scan
    /// confirms, in [0, 1]; 0 for `no_match`.
    pub score: f64,
    /// MATCH (eq. 14) at the pose, the paper's score.
    pub match_score: f64,
    /// The overlap the pose implies: the share of both scans' surface the other sensor could see.
    pub overlap: f64,
    /// Share of the visible points that lie in the other sensor's free space.
    pub violation_ratio: f64,
    /// Covariance of (x [m], y [m], θ [rad]) from the refinement's normal equations.
    pub covariance: [[f64; 3]; 3],
    /// The best distinct alternatives, best first.
    pub alternatives: Vec<Alternative>,
    /// Why the result is not `matched`.
    pub doubt: Option<Doubt>,
    /// Counts and timings.
    pub diagnostics: Diagnostics,
}

/// Why a registration is not `matched`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Doubt {
    /// A distinct alternative explains the scans nearly as well.
    Rival,
    /// The pose is not pinned in some direction (a bare corridor, one wall).
    Undetermined,
    /// Each sensor sits behind a surface the other measured, and too little agrees for that.
    Hidden,
    /// Nothing passed the free-space test with enough agreeing surface.
    NothingConsistent,
}

impl Doubt {
    /// A one-line explanation.
    pub fn explain(&self) -> &'static str {
        match self {
            Doubt::Rival => "a distinct alternative explains the scans nearly as well",
            Doubt::Undetermined => "the pose is not pinned in every direction (a bare corridor or a single wall)",
            Doubt::Hidden => "each sensor sits behind a surface the other measured, and too little agrees for that",
            Doubt::NothingConsistent => "no pose passes the free-space test with enough agreeing surface",
        }
    }
}

/// A hypothesis that survived the coarse free-space test.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Candidate {
    pub(crate) a_from_b: Pose2,
    coarse_rank: f64,
    /// The coarse test found none of either scan's surface in the other's free space, with at
    /// least `min_agreeing_m` agreeing.
    clean: bool,
    beyond_votes: bool,
    /// Only in the shortlist's clean reserve.
    reserve: bool,
}

/// The shortlist: the strongest distinct candidates, and the clean ones they crowded out, to be
/// refined when none of the strongest is consistent.
pub(crate) struct Shortlist {
    pub(crate) strongest: Vec<Candidate>,
    pub(crate) clean: Vec<Candidate>,
}

impl Shortlist {
    /// Only the candidates `keep` accepts.
    pub(crate) fn filter(self, keep: impl Fn(&Pose2) -> bool) -> Shortlist {
        let only = |v: Vec<Candidate>| v.into_iter().filter(|c| keep(&c.a_from_b)).collect();
        Shortlist {
            strongest: only(self.strongest),
            clean: only(self.clean),
        }
    }
}

/// Step 1: test the strongest hypotheses by a coarse consistency test (§3.5); keep the best
/// distinct ones that pass it, ranked by surface agreeing minus surface contradicting.
pub(crate) fn shortlist(
    a: &PreparedScan,
    b: &PreparedScan,
    hypotheses: &[Hypothesis],
    params: &RegisterParams,
) -> Shortlist {
    let d = &params.decision;
    let coarse = Strictness::coarse(&params.consistency);
    // A hypothesis beyond the strongest by votes counts only with `full_rotation_min_evidence`
    // of both scans' surface once refined: one with less than a quarter of that agreeing in
    // either direction at the coarse tolerance is dropped as soon as that is (nearly) certain,
    // most of them after a quarter of a scan. (At half of it, a wrong CARMEN answer at zero
    // overlap lost the rival that made it ambiguous.)
    let by_votes = Within::violation(params.consistency.coarse_max_violation_ratio);
    let floored = Within {
        min_agree_share: 0.25 * d.full_rotation_min_evidence,
        ..by_votes
    };
    let test = |a_from_b: &Pose2, within: Within| {
        let check = check_consistency_within(a, b, a_from_b, &params.consistency, coarse, within)?;
        Some(Candidate {
            a_from_b: *a_from_b,
            coarse_rank: evidence_m(&check, COARSE_CONTRADICTION_WEIGHT),
            clean: check.violating_m() == 0.0 && check.agreeing_m() >= d.min_agreeing_m,
            beyond_votes: false,
            reserve: false,
        })
    };
    let align = RefineParams {
        max_iterations: RESCUE_ITERATIONS,
        initial_gate_m: RESCUE_INITIAL_GATE_M,
        final_gate_m: RESCUE_FINAL_GATE_M,
        max_points: params.refine.max_points.min(RESCUE_POINTS),
        ..params.refine.clone()
    };
    let top_votes = hypotheses.first().map_or(0.0, |h| h.votes);
    // The strongest rotations (each hypothesis carries its rotation's θ exactly).
    let strongest = |wanted: usize| {
        let mut thetas: Vec<f64> = Vec::with_capacity(wanted);
        for h in hypotheses {
            if thetas.len() == wanted {
                break;
            }
            if !thetas.contains(&h.a_from_b.theta) {
                thetas.push(h.a_from_b.theta);
            }
        }
        thetas
    };
    // Tested in full beyond the strongest by votes; not for a tilted sensor.
    let full = if level(a, b) {
        strongest(d.full_rotations)
    } else {
        Vec::new()
    };
    // Hypotheses come strongest votes first; `keep_distinct`'s stable sort keeps that order
    // among equals.
    let scored: Vec<Candidate> = hypotheses
        .par_iter()
        .enumerate()
        .filter(|(i, h)| *i < d.scored || full.contains(&h.a_from_b.theta))
        .filter_map(|(i, h)| {
            let within = if i < d.scored { by_votes } else { floored };
            test(&h.a_from_b, within)
                .or_else(|| {
                    (i < d.rescued && h.votes >= RESCUE_VOTE_SHARE * top_votes)
                        .then(|| test(&refine(a, b, &h.a_from_b, &align).a_from_b, by_votes))?
                })
                .map(|c| Candidate {
                    beyond_votes: i >= d.scored,
                    ..c
                })
        })
        .collect();
    let clean: Vec<Candidate> = scored
        .iter()
        .filter(|c| c.clean)
        .map(|c| Candidate {
            reserve: true,
            ..*c
        })
        .collect();
    let mut kept = found_then_beyond(scored, d);
    // The clean ones the strongest crowded out, best first, however weak beside the strongest.
    let clean: Vec<Candidate> = distinct_best(clean, d, usize::MAX, 0.0)
        .into_iter()
        .filter(|c| kept.iter().all(|k| d.distinct(&k.a_from_b, &c.a_from_b)))
        .take(d.clean_candidates)
        .collect();
    // The point-pair family at the strongest rotations, where no line-pair or edge-point
    // hypothesis tested above is within a cell at that rotation; its distinct survivors join
    // those kept, at most POINT_CANDIDATES of them, so that they never crowd out a candidate of
    // the other families.
    let cell = params.hypotheses.translation_cell_m;
    let rotations = strongest(d.point_rotations);
    let points = point_pair_hypotheses(
        a,
        b,
        &rotations,
        d.full_rotation_point_peaks,
        &params.hypotheses,
    );
    // The translations tested above at those rotations.
    let covered: Vec<Pose2> = hypotheses
        .iter()
        .enumerate()
        .filter(|(i, h)| {
            let theta = h.a_from_b.theta;
            (*i < d.scored || full.contains(&theta)) && rotations.contains(&theta)
        })
        .map(|(_, h)| h.a_from_b)
        .collect();
    let tested: Vec<Candidate> = points
        .par_iter()
        .filter(|p| {
            !covered.iter().any(|h| {
                h.theta == p.a_from_b.theta
                    && (h.translation() - p.a_from_b.translation()).norm() < cell
            })
        })
        .filter_map(|p| test(&p.a_from_b, floored))
        .map(|c| Candidate {
            beyond_votes: true,
            ..c
        })
        .collect();
    let extra: Vec<Candidate> = keep_distinct(tested, d)
        .into_iter()
        .filter(|c| kept.iter().all(|k| d.distinct(&k.a_from_b, &c.a_from_b)))
        .take(POINT_CANDIDATES)
        .collect();
    kept.extend(extra);
    Shortlist {
        strongest: kept,
        clean,
    }
}

/// Distinct candidates that hypotheses beyond the strongest by votes (the full rotations) add to
/// the shortlist, at most [-].
const BEYOND_CANDIDATES: usize = 8;

/// Distinct candidates the point-pair family adds to the shortlist, at most [-].
const POINT_CANDIDATES: usize = 4;

/// Iterations and points per scan of the brief alignment of a hypothesis that failed the coarse
/// test.
const RESCUE_ITERATIONS: usize = 10;
/// Only a hypothesis with this share of the strongest one's votes is rescued [-].
const RESCUE_VOTE_SHARE: f64 = 0.6;
const RESCUE_INITIAL_GATE_M: f64 = 1.0;
const RESCUE_FINAL_GATE_M: f64 = 0.2;
const RESCUE_POINTS: usize = 150;

/// The candidates refined: those [`keep_distinct`] keeps of the strongest by votes, then at most
/// `BEYOND_CANDIDATES` of the rest, distinct from them and each with at least
/// `min_coarse_share` of the strongest one's coarse rank. One of the rest near a kept one found
/// by votes lends it its pose when it ranks higher: the votes vouch for that pose, and the
/// higher-ranked start is the better one to refine; one near a survivor found by votes that the
/// `refined` slots crowded out (strong enough, by `min_coarse_share`, to be kept but for them) is
/// vouched for all the same. Hypotheses beyond the votes are tested by the thousand: mixed in,
/// they would take the refined slots with poses that mostly do not count once refined (they
/// need `full_rotation_min_evidence`), and push out the rival that makes a wrong answer
/// ambiguous (a held-out yujin-room pair at 7 % overlap: matched 9 m off).
fn found_then_beyond(scored: Vec<Candidate>, d: &DecisionParams) -> Vec<Candidate> {
    let best_rank = scored.iter().map(|c| c.coarse_rank).fold(0.0, f64::max);
    let (found, beyond): (Vec<Candidate>, Vec<Candidate>) =
        scored.into_iter().partition(|c| !c.beyond_votes);
    // Those found by votes strong enough to be refined (as `keep_distinct` judges), slots aside:
    // the votes found these poses, and more testing beyond them does not make them less likely.
    let top_found = found.iter().map(|c| c.coarse_rank).fold(0.0, f64::max);
    let found_poses: Vec<Pose2> = found
        .iter()
        .filter(|c| c.coarse_rank >= d.min_coarse_share * top_found)
        .map(|c| c.a_from_b)
        .collect();
    let mut kept = keep_distinct(found, d);
    let mut extra = Vec::new();
    for c in distinct_best(beyond, d, usize::MAX, 0.0) {
        if c.coarse_rank < d.min_coarse_share * best_rank {
            break;
        }
        if let Some(k) = kept
            .iter_mut()
            .find(|k| !d.distinct(&k.a_from_b, &c.a_from_b))
        {
            // Near one found by votes, which vouches for it: the better of the two poses.
            if c.coarse_rank > k.coarse_rank {
                *k = Candidate {
                    beyond_votes: false,
                    ..c
                };
            }
        } else if extra.len() < BEYOND_CANDIDATES {
            // Near one found by votes that stronger ones crowded out of the slots: vouched for
            // all the same. (Two held-out fused L-corridor pairs: the truth, 16 and 24 % overlap,
            // found by votes but crowded out by sixteen 90° twins, every slot there was then,
            // came back from beyond the votes with 0.24 and 0.21 of the surface agreeing, under
            // the 0.3 asked of a pose only they found: `no_match`.)
            let vouched = found_poses.iter().any(|p| !d.distinct(p, &c.a_from_b));
            extra.push(Candidate {
                beyond_votes: !vouched,
                ..c
            });
        }
    }
    kept.extend(extra);
    kept
}

/// The strongest distinct candidates by coarse rank, at most `refined`, each with at least
/// `min_coarse_share` of the strongest one's rank.
fn keep_distinct(scored: Vec<Candidate>, d: &DecisionParams) -> Vec<Candidate> {
    // Refining a candidate with a small share of the strongest one's coarse evidence is mostly
    // time lost: in the accuracy reports no such candidate changed a verdict (their tables are
    // the same with a cut at 35 % as without; at 50 % they change).
    distinct_best(scored, d, d.refined, d.min_coarse_share)
}

/// The strongest distinct candidates by coarse rank, at most `at_most`, each with at least
/// `min_share` of the strongest one's rank; a candidate not distinct from a stronger one merges
/// into it.
fn distinct_best(
    mut scored: Vec<Candidate>,
    d: &DecisionParams,
    at_most: usize,
    min_share: f64,
) -> Vec<Candidate> {
    scored.sort_by(|x, y| y.coarse_rank.total_cmp(&x.coarse_rank));
    let least = min_share * scored.first().map_or(0.0, |c| c.coarse_rank.max(0.0));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in scored {
        if kept.len() >= at_most || c.coarse_rank < least {
            break;
        }
        if let Some(k) = kept
            .iter_mut()
            .find(|k| !d.distinct(&k.a_from_b, &c.a_from_b))
        {
            k.beyond_votes &= c.beyond_votes;
        } else {
            kept.push(c);
        }
    }
    kept
}

/// How much a metre of contradicted surface counts against a metre of agreeing surface, for an
/// unrefined hypothesis (its contradictions may be its pose error's) [-] …
const COARSE_CONTRADICTION_WEIGHT: f64 = 3.0;
/// … and for a refined pose, where a metre of surface in the other sensor's free space is hard
/// evidence against it (noise and passers-by make centimetres, not metres) [-].
const CONTRADICTION_WEIGHT: f64 = 10.0;

/// The evidence for a pose: surface agreeing minus weighted surface contradicting [m].
fn evidence_m(check: &Consistency, contradiction_weight: f64) -> f64 {
    check.agreeing_m() - contradiction_weight * check.violating_m()
}

/// A refined candidate and its strict test.
#[derive(Debug, Clone, Copy)]
struct Refined {
    a_from_b: Pose2,
    beyond_votes: bool,
    reserve: bool,
    check: Consistency,
    /// The paper's MATCH (eq. 14) at the pose.
    match_total: f64,
    covariance: nalgebra::Matrix3<f64>,
    iterations: usize,
}

/// Points per scan and iterations of the quick refinement that ranks the shortlist.
const RANKING_POINTS: usize = 250;
const RANKING_ITERATIONS: usize = 20;
/// Steps below which the quick refinement has converged [m], [deg].
const RANKING_CONVERGED_M: f64 = 1e-4;
const RANKING_CONVERGED_DEG: f64 = 1e-3;

/// Steps 2–3: refine, test strictly, judge; when none of the strongest candidates is
/// consistent, the clean reserve is refined too and all are judged again.
pub(crate) fn judge(
    a: &PreparedScan,
    b: &PreparedScan,
    hypotheses: &[Hypothesis],
    shortlist: &Shortlist,
    params: &RegisterParams,
    region: Option<&Region>,
) -> Registration {
    let strict = Strictness::strict(&params.consistency);
    // 2. A quick refinement of every candidate ranks them (to a millimetre: enough to rank);
    //    the winner is refined in full from its quick pose. (Starting that at the final gate
    //    instead of the widest saves a third of the time and costs real pairs: on the CARMEN
    //    benchmark, 3 % of the 30–50 % band.)
    let quick = quick_refine_params(params);
    let refine_all = |candidates: &[Candidate]| -> Vec<Refined> {
        candidates
            .par_iter()
            .map(|c| Refined {
                beyond_votes: c.beyond_votes,
                reserve: c.reserve,
                ..refine_one(a, b, &c.a_from_b, &quick, params, strict)
            })
            .collect()
    };
    let mut refined = refine_all(&shortlist.strongest);
    let first = conclude(a, b, refined.clone(), params, region, &quick);
    if first.doubt != Some(Doubt::NothingConsistent) {
        return first;
    }
    if !shortlist.clean.is_empty() {
        refined.extend(refine_all(&shortlist.clean));
        let second = conclude(a, b, refined.clone(), params, region, &quick);
        if second.status != Status::NoMatch {
            return second;
        }
    }
    let along = along_corridors(a, b, hypotheses, params, &quick, strict);
    if along.is_empty() {
        return first;
    }
    refined.extend(along);
    let third = conclude(a, b, refined, params, region, &quick);
    if third.status == Status::NoMatch {
        first
    } else {
        third
    }
}

/// The corridor search, when no candidate is consistent (level sensors only, as the full
/// rotations): hypotheses whose position, at their heading, is at least twice as uncertain along
/// one direction as across it lie on a line of poses along a corridor's walls, and the truth may
/// be far along it from any vote peak. The lines (at most `CORRIDOR_RIDGES`: the first
/// `CORRIDOR_PROBES` hypotheses by votes not on a line already found are probed, each giving its
/// line's direction from the refinement's information at its pose), best pinned across first
/// (the largest eigenvalue of the information's position block), are sampled with the coarse test every
/// `CORRIDOR_STEP_M` up to `decision.corridor_reach_m` either side; the strongest local maxima of
/// its evidence (at most `CORRIDOR_CANDIDATES` distinct), refined quickly, are candidates
/// beyond the votes (they count with `full_rotation_min_evidence`).
///
/// Why: in a corridor each scan has its near walls as segments and its far ones as sparse
/// points at grazing incidence, so the two scans' segments of one wall need not share any
/// length at the truth. The rotation and the line across the corridor are found, but the
/// translation along it has no vote peak: the held-out CARMEN pairs at 30–50 % overlap had nine
/// clean truths (support 0.33–0.50) with no hypothesis within 0.5 m, the nearest on the same
/// line 2–11 m along it.
fn along_corridors(
    a: &PreparedScan,
    b: &PreparedScan,
    hypotheses: &[Hypothesis],
    params: &RegisterParams,
    quick: &RefineParams,
    strict: Strictness,
) -> Vec<Refined> {
    let d = &params.decision;
    if d.corridor_reach_m <= 0.0 || !level(a, b) {
        return Vec::new();
    }
    let lines = corridor_lines(a, b, hypotheses, params);
    if lines.is_empty() {
        return Vec::new();
    }
    let coarse = Strictness::coarse(&params.consistency);
    let within = Within {
        max_violation_ratio: params.consistency.coarse_max_violation_ratio,
        min_agree_share: 0.25 * d.full_rotation_min_evidence,
    };
    let step = CORRIDOR_STEP_M;
    let n = (d.corridor_reach_m / step).round() as i64;
    let at = |(p, u): &(Pose2, nalgebra::Vector2<f64>), k: i64| {
        let s = k as f64 * step;
        Pose2::new(p.x + u.x * s, p.y + u.y * s, p.theta)
    };
    let mut peaks: Vec<(f64, Pose2)> = lines
        .par_iter()
        .flat_map_iter(|line| {
            let evidence: Vec<Option<f64>> = (-n..=n)
                .map(|k| {
                    check_consistency_within(
                        a,
                        b,
                        &at(line, k),
                        &params.consistency,
                        coarse,
                        within,
                    )
                    .map(|c| evidence_m(&c, COARSE_CONTRADICTION_WEIGHT))
                })
                .collect();
            // Local maxima (a plateau counts once, at its first sample).
            (0..evidence.len())
                .filter_map(|i| {
                    let e = evidence[i]?;
                    let before = i.checked_sub(1).and_then(|j| evidence[j]);
                    let after = evidence.get(i + 1).copied().flatten();
                    (before.is_none_or(|x| e > x) && after.is_none_or(|x| e >= x))
                        .then(|| (e, at(line, i as i64 - n)))
                })
                .collect::<Vec<_>>()
        })
        .collect();
    peaks.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut kept: Vec<Pose2> = Vec::new();
    for (_, p) in peaks {
        if kept.len() == CORRIDOR_CANDIDATES {
            break;
        }
        if kept.iter().all(|k| d.distinct(k, &p)) {
            kept.push(p);
        }
    }
    kept.par_iter()
        .map(|p| Refined {
            beyond_votes: true,
            ..refine_one(a, b, p, quick, params, strict)
        })
        .collect()
}

/// The corridor search's lines: (a pose on it, its direction), strongest first.
fn corridor_lines(
    a: &PreparedScan,
    b: &PreparedScan,
    hypotheses: &[Hypothesis],
    params: &RegisterParams,
) -> Vec<(Pose2, nalgebra::Vector2<f64>)> {
    let d = &params.decision;
    let probe = RefineParams {
        max_points: CORRIDOR_PROBE_POINTS,
        ..params.refine.clone()
    };
    // (pose, direction, information across it)
    let mut lines: Vec<(Pose2, nalgebra::Vector2<f64>, f64)> = Vec::new();
    let mut probed = 0;
    for h in hypotheses {
        if probed == CORRIDOR_PROBES {
            break;
        }
        let p = &h.a_from_b;
        let on_a_line = lines.iter().any(|(q, u, _)| {
            let off = p.translation() - q.translation();
            angle_diff(p.theta, q.theta).abs() <= d.distinct_deg.to_radians()
                && (off.x * u.y - off.y * u.x).abs() <= d.distinct_m
        });
        if on_a_line {
            continue;
        }
        probed += 1;
        let info = information(a, b, p, params.refine.initial_gate_m, &probe);
        // At its heading the position's information is the translation block; its weakest
        // direction is the line's.
        let Some((axis, anisotropy)) =
            weak_axis_of_information(info.fixed_view::<2, 2>(0, 0).into_owned())
        else {
            continue;
        };
        if anisotropy >= SCAN_ANISOTROPY {
            let across = info.fixed_view::<2, 2>(0, 0).symmetric_eigenvalues().max();
            lines.push((*p, axis, across));
        }
    }
    lines.sort_by(|x, y| y.2.total_cmp(&x.2));
    lines
        .into_iter()
        .take(CORRIDOR_RIDGES)
        .map(|(p, u, _)| (p, u))
        .collect()
}

/// The direction a position information matrix is smallest along (unit), and how many times
/// larger the deviation along it is than across it; `None` when singular or not finite.
fn weak_axis_of_information(info: nalgebra::Matrix2<f64>) -> Option<(nalgebra::Vector2<f64>, f64)> {
    weak_axis_of(info.try_inverse()?)
}

/// The corridor search's step [m]: the translation grid's cell.
const CORRIDOR_STEP_M: f64 = 0.2;
/// Distinct lines it samples, at most [-] …
const CORRIDOR_RIDGES: usize = 8;
/// … and the distinct local maxima it refines [-].
const CORRIDOR_CANDIDATES: usize = 8;
/// Hypotheses whose direction is probed, at most (those on a line already found are not) [-] …
const CORRIDOR_PROBES: usize = 256;
/// … each on this many points per scan [-].
const CORRIDOR_PROBE_POINTS: usize = 100;

/// The quick refinement that ranks the shortlist: fewer points and iterations, looser
/// convergence.
fn quick_refine_params(params: &RegisterParams) -> RefineParams {
    RefineParams {
        max_iterations: params.refine.max_iterations.min(RANKING_ITERATIONS),
        max_points: params.refine.max_points.min(RANKING_POINTS),
        converged_m: params.refine.converged_m.max(RANKING_CONVERGED_M),
        converged_deg: params.refine.converged_deg.max(RANKING_CONVERGED_DEG),
        ..params.refine.clone()
    }
}

/// Step 3 on refined candidates.
fn conclude(
    a: &PreparedScan,
    b: &PreparedScan,
    mut refined: Vec<Refined>,
    params: &RegisterParams,
    region: Option<&Region>,
    quick: &RefineParams,
) -> Registration {
    let d = &params.decision;
    let inside = |p: &Pose2| region.is_none_or(|g| g.contains(p));
    let strict = Strictness::strict(&params.consistency);
    // Most evidence first; refinement may bring two candidates to one pose: keep the better.
    refined.sort_by(|x, y| y.evidence().total_cmp(&x.evidence()));
    let mut distinct: Vec<Refined> = Vec::new();
    for r in refined {
        if let Some(k) = distinct
            .iter_mut()
            .find(|k| !d.distinct(&k.a_from_b, &r.a_from_b))
        {
            // A strong candidate refined near it vouches for a pose only the full rotations
            // found; not for one only the clean reserve found: that the strongest refine near a
            // pose but not onto it is no evidence for it.
            k.beyond_votes &= r.beyond_votes;
        } else {
            distinct.push(r);
        }
    }
    // A pose only the full rotations or the clean reserve found counts only with more evidence
    // (multiple testing); with a region, only poses in it count.
    distinct.retain(|r| r.vouched(d) && inside(&r.a_from_b));
    let acceptable = |r: &Refined| params.accepts(&r.check);
    let diagnostics = Diagnostics {
        segments: (a.features.segments.len(), b.features.segments.len()),
        edge_points: (a.features.edge_points.len(), b.features.edge_points.len()),
        refined: distinct.len(),
        ..Default::default()
    };
    // Refined in full, the answer is judged as its quick refinement was; a pose only the clean
    // reserve found must still be vouched for there (clean once refined). One that fails refined
    // in full gives way to the next consistent one (it stays among the alternatives, where its
    // quick test may well rival that one): the first failing used to end the search at
    // `no_match` with the truth next in line (a held-out fused utexas-gdc-2 pair at 29 %).
    let best = distinct
        .iter()
        .filter(|r| acceptable(r))
        .map(|r| Refined {
            reserve: r.reserve,
            ..refine_one(a, b, &r.a_from_b, &params.refine, params, strict)
        })
        .find(|r| {
            params.accepts_answer(&r.check) && inside(&r.a_from_b) && (!r.reserve || r.vouched(d))
        });
    let Some(best) = best else {
        return Registration {
            status: Status::NoMatch,
            a_from_b: None,
            score: 0.0,
            match_score: 0.0,
            overlap: 0.0,
            violation_ratio: 0.0,
            covariance: [[0.0; 3]; 3],
            alternatives: distinct
                .iter()
                .take(d.alternatives)
                .map(Refined::alternative)
                .collect(),
            doubt: Some(Doubt::NothingConsistent),
            diagnostics,
        };
    };
    // 3. A rival: distinct, as consistent as the answer, and supported nearly as well.
    let others: Vec<&Refined> = distinct
        .iter()
        .filter(|r| d.distinct(&r.a_from_b, &best.a_from_b))
        .collect();
    let forgiven = ForgivenAnswer::new(a, b, &best, params, strict);
    let forgiven_evidence = || evidence_m(forgiven.check(), d.doubt_contradiction_weight);
    // Level sensors only: the one tilted pair of seeds 1–5 it changed became a false match (a
    // room's 90° twin, its 0.73 m in free space short groups).
    let forgives = d.passer_by_m > 0.0 && level(a, b);
    let rival = others.iter().any(|r| {
        r.rivals(&best, d) && !(forgives && r.weak_rival_forgiven(&best, d, forgiven_evidence))
    }) || rivals_but_for_passers_by(a, b, &best, &others, &forgiven, params);
    // Two sensors that each sit behind a surface the other measured are in different spaces
    // unless much of what they saw agrees: back-to-back placements on either side of a wall, or
    // rooms alike, explain a little agreement too easily.
    let hidden = origin_hidden(a, &best.a_from_b) && origin_hidden(b, &best.a_from_b.inverse());
    let supported = !hidden || best.check.support() >= d.min_hidden_support;
    let doubt = if rival {
        Some(Doubt::Rival)
    } else if !best.determined(d) {
        Some(Doubt::Undetermined)
    } else if !supported {
        Some(Doubt::Hidden)
    } else {
        None
    };
    // 4. The status is judged; the pose may still sit in a neighbouring optimum along a
    //    corridor.
    let in_region_or = |moved: Refined, best: Refined| {
        if inside(&moved.a_from_b) {
            moved
        } else {
            best
        }
    };
    let best = in_region_or(slide(a, b, best, quick, params, strict), best);
    let best = in_region_or(scan_weak_axis(a, b, best, params, strict), best);
    // 5. Against that final pose (before the slide a corridor's answer can explain half of what
    //    it does after), an alternative at its heading that explains more, and still distinct
    //    from it (the slide may have moved the answer onto one).
    let doubt = doubt.or_else(|| {
        others
            .iter()
            .any(|r| d.distinct(&r.a_from_b, &best.a_from_b) && r.outexplains(&best, d))
            .then_some(Doubt::Rival)
    });
    // 6. A matched answer along a corridor: a rival further along it (step 5 of the module
    //    doc).
    let along = if doubt.is_none() {
        rival_along_weak_axis(a, b, &best, params, strict).filter(|r| inside(&r.a_from_b))
    } else {
        None
    };
    let doubt = doubt.or(along.map(|_| Doubt::Rival));
    let others: Vec<&Refined> = along.iter().chain(others).collect();
    let status = if doubt.is_none() {
        Status::Matched
    } else {
        Status::Ambiguous
    };
    let mut covariance = [[0.0; 3]; 3];
    for (i, row) in covariance.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = best.covariance[(i, j)];
        }
    }
    Registration {
        status,
        a_from_b: Some(best.a_from_b),
        score: best.check.support(),
        match_score: best.match_total,
        overlap: best.check.overlap(),
        violation_ratio: best.check.violation_ratio(),
        covariance,
        alternatives: others
            .iter()
            .take(d.alternatives)
            .map(|r| r.alternative())
            .collect(),
        doubt,
        diagnostics: Diagnostics {
            iterations: best.iterations,
            ..diagnostics
        },
    }
}

/// True when a distinct candidate rivals `best` once the surface of passers-by (small objects,
/// groups no longer than `decision.passer_by_m` end to end, that the other scan does not
/// confirm at `best`: a person, not a wall or a pillar) no longer counts as in the other's free
/// space, for both: with people about, the pose that happens to hide them in the other's shadow
/// is cleaner than the truth and every twin, and on the plain count nothing rivals it. Only ever
/// a doubt: it makes answers `ambiguous`, never `matched`.
fn rivals_but_for_passers_by(
    a: &PreparedScan,
    b: &PreparedScan,
    best: &Refined,
    others: &[&Refined],
    forgiven_best: &ForgivenAnswer,
    params: &RegisterParams,
) -> bool {
    let d = &params.decision;
    if d.passer_by_m <= 0.0 {
        return false;
    }
    // Forgiving can only raise the answer's evidence: a candidate that agrees on less than the
    // ratio of its plain evidence at the higher weight cannot rival it.
    let floor = d.ambiguity_ratio
        * evidence_m(
            &best.check,
            d.doubt_contradiction_weight.max(CONTRADICTION_WEIGHT),
        );
    let mut near = others
        .iter()
        .filter(|r| r.check.violating_m() > 0.0 && r.check.agreeing_m() >= floor)
        .peekable();
    if near.peek().is_none() {
        return false;
    }
    let forgiving = forgiven_best.forgiving();
    let best = Refined {
        check: *forgiven_best.check(),
        ..*best
    };
    near.any(|r| {
        let r = Refined {
            check: check_consistency(a, b, &r.a_from_b, &params.consistency, forgiving),
            ..**r
        };
        r.check.violating_m() <= best.check.violating_m() + PASSER_BY_SLACK_M
            && r.check.agreeing_m() >= d.min_agreeing_m
            && r.check.support() >= d.min_support
            && r.rivals(&best, d)
    })
}

/// The answer judged with its own passers-by forgiven (every small object, a group no longer
/// than `decision.passer_by_m` end to end, in the other's free space that the other scan does
/// not confirm at the answer), worked out once, when first needed: the forgiving of weak rivals
/// and the rivals but for passers-by both judge against it.
struct ForgivenAnswer<'s> {
    a: &'s PreparedScan,
    b: &'s PreparedScan,
    answer: Pose2,
    params: &'s RegisterParams,
    strict: Strictness<'s>,
    /// The passers-by, and the answer's consistency with them forgiven.
    judged: std::cell::OnceCell<(PassersBy, Consistency)>,
}

impl<'s> ForgivenAnswer<'s> {
    fn new(
        a: &'s PreparedScan,
        b: &'s PreparedScan,
        answer: &Refined,
        params: &'s RegisterParams,
        strict: Strictness<'s>,
    ) -> Self {
        Self {
            a,
            b,
            answer: answer.a_from_b,
            params,
            strict,
            judged: std::cell::OnceCell::new(),
        }
    }

    fn judged(&self) -> &(PassersBy, Consistency) {
        self.judged.get_or_init(|| {
            let passers_by = PassersBy::new(
                self.a,
                self.b,
                std::slice::from_ref(&self.answer),
                &self.params.consistency,
                self.strict,
                self.params.decision.passer_by_m,
            );
            let check = check_consistency(
                self.a,
                self.b,
                &self.answer,
                &self.params.consistency,
                self.strict.forgiving(&passers_by),
            );
            (passers_by, check)
        })
    }

    /// The strictness that forgives the answer's passers-by, for judging other poses.
    fn forgiving(&self) -> Strictness<'_> {
        self.strict.forgiving(&self.judged().0)
    }

    /// The answer's consistency with its passers-by forgiven.
    fn check(&self) -> &Consistency {
        &self.judged().1
    }
}

/// Surface in the other's free space, beyond the answer's, that a candidate rivalling it but for
/// passers-by may keep once they are forgiven: noise, not a pillar [m].
const PASSER_BY_SLACK_M: f64 = 0.1;

/// Distance behind a measured surface beyond which a sensor's origin is hidden from the other [m]
/// …
const HIDDEN_MARGIN_M: f64 = 0.3;
/// … up to this far behind it: beyond, the surface is furniture or a pillar in a shared space, not
/// the wall between two spaces [m].
const HIDDEN_DEPTH_M: f64 = 3.0;

/// True when the origin of the frame `dst_from_src` maps into lies just behind the surface `dst`
/// measured toward it (between [`HIDDEN_MARGIN_M`] and [`HIDDEN_DEPTH_M`] behind). Outside `dst`'s field of view, or toward a beam with no return, nothing
/// says so.
fn origin_hidden(dst: &PreparedScan, dst_from_src: &Pose2) -> bool {
    let o = dst_from_src.translation();
    let r = o.norm();
    let Some(k) = dst.polar_beam(o.y.atan2(o.x)) else {
        return false;
    };
    let range = dst.view.beam_range_m[k];
    range.is_finite() && range + HIDDEN_MARGIN_M < r && range + HIDDEN_DEPTH_M > r
}

impl Refined {
    /// Whether it may count: found among the strongest by votes, or, for a pose only the full
    /// rotations found, with evidence of at least `full_rotation_min_evidence` of both scans'
    /// surface (or `segment_backed_min_evidence` with a MATCH of `segment_backed_min_match`),
    /// and for one only the clean reserve found, still clean once refined (nothing in the
    /// other's free space) and with `clean_min_evidence`.
    fn vouched(&self, d: &DecisionParams) -> bool {
        let tested = self.check.b_in_a.tested_m + self.check.a_in_b.tested_m;
        let evidence = self.evidence();
        let backed = evidence >= d.segment_backed_min_evidence * tested
            && self.match_total >= d.segment_backed_min_match;
        (!self.beyond_votes || evidence >= d.full_rotation_min_evidence * tested || backed)
            && (!self.reserve
                || (self.check.violating_m() == 0.0 && evidence >= d.clean_min_evidence * tested))
    }

    /// True when the covariance's largest position and heading deviations are small.
    fn determined(&self, d: &DecisionParams) -> bool {
        let cov = self.covariance;
        let position_std = cov
            .fixed_view::<2, 2>(0, 0)
            .symmetric_eigenvalues()
            .max()
            .max(0.0)
            .sqrt();
        let heading_std = cov[(2, 2)].max(0.0).sqrt();
        position_std.is_finite()
            && position_std <= d.max_position_std_m
            && heading_std <= d.max_heading_std_deg.to_radians()
    }

    /// True when this distinct candidate makes `best` doubtful: it contradicts the scans no more
    /// than `best` does (up to `violation_slack`) and has at least `ambiguity_ratio` of its
    /// evidence, counted with surface in the other's free space weighted 10× or
    /// `doubt_contradiction_weight` (either will do: a candidate a little less clean than `best`
    /// keeps its standing at 10×, a cleaner one that explains less gains it at the higher
    /// weight). Whether its own pose is determined does not matter: an alternative along a bare
    /// corridor that explains the scans about as well is doubt all the same. (Counting only
    /// determined rivals let 5 more false matches through on the CARMEN benchmark's 323 pairs,
    /// 3 of them at zero overlap.)
    fn rivals(&self, best: &Refined, d: &DecisionParams) -> bool {
        let as_clean =
            self.check.violation_ratio() <= best.check.violation_ratio() + d.violation_slack;
        let nearly_as_good = [CONTRADICTION_WEIGHT, d.doubt_contradiction_weight]
            .iter()
            .any(|&w| evidence_m(&self.check, w) >= d.ambiguity_ratio * evidence_m(&best.check, w));
        as_clean && nearly_as_good
    }

    /// True when this candidate, which [`rivals`](Self::rivals) `best`, does so only at
    /// `doubt_contradiction_weight`, agrees on less than a match needs, and falls short of the
    /// ratio once `best`'s passers-by are forgiven (`forgiven_evidence`: `best`'s evidence at that
    /// weight then), `best` agreeing on at least `forgiven_doubt_min_agreeing_m`: see that
    /// parameter. Only the weak: a twin that agrees on as much as a match needs doubts an answer
    /// whatever the answer's contradictions are (a seed-1 office pair with people, in the
    /// eighteenth session's draw, whose 180° twin put 0.79 m of small objects in free space).
    fn weak_rival_forgiven(
        &self,
        best: &Refined,
        d: &DecisionParams,
        forgiven_evidence: impl FnOnce() -> f64,
    ) -> bool {
        best.check.violating_m() > 0.0
            && best.check.agreeing_m() >= d.forgiven_doubt_min_agreeing_m
            && self.check.agreeing_m() < d.min_agreeing_m
            && self.evidence() < d.ambiguity_ratio * best.evidence()
            && evidence_m(&self.check, d.doubt_contradiction_weight)
                < d.ambiguity_ratio * forgiven_evidence()
    }

    /// True when this distinct candidate, at about `best`'s heading (within
    /// `outexplained_max_turn_deg`), agrees on more surface than `best` and puts at most
    /// `outexplained_max_violation_m` of it in the other sensor's free space: a shifted pose a
    /// little short of consistent that explains more says the scans fit in more than one place
    /// along the same walls, however much cleaner `best` is.
    fn outexplains(&self, best: &Refined, d: &DecisionParams) -> bool {
        self.check.agreeing_m() > best.check.agreeing_m()
            && self.check.violating_m() <= d.outexplained_max_violation_m
            && angle_diff(self.a_from_b.theta, best.a_from_b.theta).abs()
                <= d.outexplained_max_turn_deg.to_radians()
    }

    /// The evidence for its pose at the plain contradiction weight [m].
    fn evidence(&self) -> f64 {
        evidence_m(&self.check, CONTRADICTION_WEIGHT)
    }

    /// The direction its position is least certain along (unit) and how many times larger the
    /// position deviation is along it than across it; `None` for a degenerate covariance.
    fn weak_axis(&self) -> Option<(nalgebra::Vector2<f64>, f64)> {
        weak_axis_of(self.covariance.fixed_view::<2, 2>(0, 0).into_owned())
    }

    /// As [`weak_axis`](Self::weak_axis), for the position at the answer's heading (the
    /// covariance conditioned on θ): along a corridor the marginal's major axis can be the
    /// lever arm of the heading's uncertainty instead of the corridor.
    fn weak_axis_at_heading(&self) -> Option<(nalgebra::Vector2<f64>, f64)> {
        let c = self.covariance;
        if c[(2, 2)] <= 0.0 || !c[(2, 2)].is_finite() {
            return self.weak_axis();
        }
        let cross = c.fixed_view::<2, 1>(0, 2).into_owned();
        weak_axis_of(c.fixed_view::<2, 2>(0, 0) - cross * cross.transpose() / c[(2, 2)])
    }

    /// Its pose moved `s` metres along `axis`, heading unchanged.
    fn shifted(&self, axis: &nalgebra::Vector2<f64>, s: f64) -> Pose2 {
        Pose2::new(
            self.a_from_b.x + axis.x * s,
            self.a_from_b.y + axis.y * s,
            self.a_from_b.theta,
        )
    }

    fn alternative(&self) -> Alternative {
        Alternative {
            a_from_b: self.a_from_b,
            score: self.check.support(),
            overlap: self.check.overlap(),
            violation_ratio: self.check.violation_ratio(),
        }
    }
}

/// The direction a position covariance is largest along (unit) and how many times larger the
/// deviation is along it than across it; `None` when it is not finite.
fn weak_axis_of(position: nalgebra::Matrix2<f64>) -> Option<(nalgebra::Vector2<f64>, f64)> {
    let eigen = position.symmetric_eigen();
    let (major, minor) = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let axis = eigen.eigenvectors.column(major).into_owned();
    let (lmax, lmin) = (eigen.eigenvalues[major], eigen.eigenvalues[minor]);
    if !(lmax.is_finite() && axis.iter().all(|v| v.is_finite())) {
        return None;
    }
    let anisotropy = if lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    };
    Some((axis, anisotropy))
}

/// The slide search: narrow refinements started `slide_step_m`, 2·`slide_step_m`, … either
/// side of `best` along its covariance's major axis (and across it, where the position is about
/// as certain either way: `slide_across_anisotropy`), each quick; the one with the most evidence,
/// refined in full with the narrow gate, replaces `best` when it has more evidence than `best`.
///
/// Why: the refinement's first gate is wide (0.6 m) so that a hypothesis a cell or a degree off
/// converges; along a corridor that same gate can pull it into an optimum 0.2 m down the
/// corridor, with less agreeing surface than the truth and a larger residual. Started within
/// 0.2 m of the truth with a 0.2 m gate it converges to the truth.
fn slide(
    a: &PreparedScan,
    b: &PreparedScan,
    best: Refined,
    quick: &RefineParams,
    params: &RegisterParams,
    strict: Strictness,
) -> Refined {
    let d = &params.decision;
    if d.slide_steps == 0 {
        return best;
    }
    let Some((axis, anisotropy)) = best.weak_axis() else {
        return best;
    };
    let across = nalgebra::Vector2::new(-axis.y, axis.x);
    let axes: &[nalgebra::Vector2<f64>] = if anisotropy < d.slide_across_anisotropy {
        &[axis, across]
    } else {
        &[axis]
    };
    let gate = d.slide_step_m.max(params.refine.final_gate_m);
    let narrow_quick = RefineParams {
        initial_gate_m: gate,
        max_points: quick.max_points.min(SLIDE_POINTS),
        ..quick.clone()
    };
    let starts: Vec<(&nalgebra::Vector2<f64>, f64)> = axes
        .iter()
        .flat_map(|axis| {
            (1..=d.slide_steps).flat_map(move |k| [(axis, k as f64), (axis, -(k as f64))])
        })
        .collect();
    let found = starts
        .into_par_iter()
        .map(|(axis, k)| {
            let start = best.shifted(axis, k * d.slide_step_m);
            let r = refine(a, b, &start, &narrow_quick);
            // Back where it started from: nothing new to test.
            let (dt, dr) = r.a_from_b.distance_to(&best.a_from_b);
            if dt < SLIDE_SAME_M && dr < SLIDE_SAME_DEG.to_radians() {
                return None;
            }
            Some(tested(a, b, r, params, strict))
        })
        .flatten()
        .max_by(|x, y| x.evidence().total_cmp(&y.evidence()));
    let Some(found) = found.filter(|f| f.evidence() > best.evidence()) else {
        return best;
    };
    refined_if_better(a, b, best, &found.a_from_b, gate, params, strict)
}

/// The evidence scan: where the answer's position is much less certain along one direction than
/// across it (a corridor), the strict evidence at poses every `SCAN_STEP_M` up to
/// `decision.scan_reach_m` either side along it, on a subsample; the best, refined with a narrow
/// gate, replaces the answer when it has more evidence. Why: a true pose's ICP basin along a
/// corridor can be under 5 cm wide on one side, too narrow for the slide search's starts (the
/// simulated yujin-office-50 pair s05–s06: started 5 cm from the truth toward an optimum 0.23 m
/// along the corridor, the refinement goes there with any gate of 0.2 m or more).
fn scan_weak_axis(
    a: &PreparedScan,
    b: &PreparedScan,
    best: Refined,
    params: &RegisterParams,
    strict: Strictness,
) -> Refined {
    let reach = params.decision.scan_reach_m;
    let Some((axis, anisotropy)) = best.weak_axis() else {
        return best;
    };
    if reach <= 0.0 || anisotropy < SCAN_ANISOTROPY {
        return best;
    }
    // The answer itself is the sample at 0; on a tie the sample nearer it wins, so a shift
    // must do strictly better.
    let n = (reach / SCAN_STEP_M).round() as i64;
    let Some((s_best, _)) = (-n..=n)
        .into_par_iter()
        .map(|k| {
            let s = k as f64 * SCAN_STEP_M;
            (
                s,
                sampled_evidence(a, b, &best.shifted(&axis, s), params, strict),
            )
        })
        .max_by(more_evidence_then_nearer)
    else {
        return best;
    };
    if s_best == 0.0 {
        return best;
    }
    let start = best.shifted(&axis, s_best);
    refined_if_better(a, b, best, &start, SCAN_GATE_M, params, strict)
}

/// The rival scan: where the answer's position is much less certain along one direction than
/// across it at its heading, the evidence (on a subsample) at poses every `RIVAL_STEP_M` from
/// `distinct_m` out to `decision.rival_reach_m` either side along it. The best sample on each
/// side with at least `ambiguity_ratio` of the answer's sampled evidence is tested in full, and
/// returned when it rivals the answer: the scans do not pin the pose to `distinct_m` along that
/// direction, whatever the refinement's covariance says (it sees only the residuals near the
/// answer).
fn rival_along_weak_axis(
    a: &PreparedScan,
    b: &PreparedScan,
    best: &Refined,
    params: &RegisterParams,
    strict: Strictness,
) -> Option<Refined> {
    let d = &params.decision;
    let (axis, anisotropy) = best.weak_axis_at_heading()?;
    if d.rival_reach_m <= d.distinct_m || anisotropy < SCAN_ANISOTROPY {
        return None;
    }
    let score = |s: f64| sampled_evidence(a, b, &best.shifted(&axis, s), params, strict);
    let at_answer = score(0.0);
    if at_answer <= 0.0 {
        return None;
    }
    let first = (d.distinct_m / RIVAL_STEP_M).ceil() as i64;
    let last = (d.rival_reach_m / RIVAL_STEP_M).floor() as i64;
    [1.0, -1.0]
        .par_iter()
        .filter_map(|&side| {
            let (s, e) = (first..=last)
                .map(|k| {
                    let s = side * k as f64 * RIVAL_STEP_M;
                    (s, score(s))
                })
                .max_by(more_evidence_then_nearer)?;
            if e < d.ambiguity_ratio * at_answer {
                return None;
            }
            let a_from_b = best.shifted(&axis, s);
            let shifted = Refined {
                a_from_b,
                check: check_consistency(a, b, &a_from_b, &params.consistency, strict),
                match_total: match_at(a, b, &a_from_b, params),
                iterations: 0,
                ..*best
            };
            shifted.rivals(best, d).then_some(shifted)
        })
        .max_by(|x, y| x.evidence().total_cmp(&y.evidence()))
}

/// The evidence at `pose` (surface agreeing minus 10× surface contradicting) on a subsample of
/// `SCAN_POINTS` points per scan, at `strict`'s tolerances: what the evidence and rival scans
/// sample [m].
fn sampled_evidence(
    a: &PreparedScan,
    b: &PreparedScan,
    pose: &Pose2,
    params: &RegisterParams,
    strict: Strictness,
) -> f64 {
    let sample = Strictness {
        max_points: SCAN_POINTS,
        ..strict
    };
    evidence_m(
        &check_consistency(a, b, pose, &params.consistency, sample),
        CONTRADICTION_WEIGHT,
    )
}

/// Orders (shift, evidence) samples by evidence, and on a tie the one nearer the answer first.
fn more_evidence_then_nearer(x: &(f64, f64), y: &(f64, f64)) -> std::cmp::Ordering {
    x.1.total_cmp(&y.1).then(y.0.abs().total_cmp(&x.0.abs()))
}

/// The rival scan's step [m].
const RIVAL_STEP_M: f64 = 0.05;

/// `start` refined in full with a first gate of `gate_m`, when that has more evidence than
/// `best`; else `best`.
fn refined_if_better(
    a: &PreparedScan,
    b: &PreparedScan,
    best: Refined,
    start: &Pose2,
    gate_m: f64,
    params: &RegisterParams,
    strict: Strictness,
) -> Refined {
    let narrow = RefineParams {
        initial_gate_m: gate_m,
        final_gate_m: gate_m.min(params.refine.final_gate_m),
        ..params.refine.clone()
    };
    let full = refine_one(a, b, start, &narrow, params, strict);
    if full.evidence() > best.evidence() {
        full
    } else {
        best
    }
}

/// The evidence scan runs where the position deviation along the weakest direction is at least
/// this many times that across it [-].
const SCAN_ANISOTROPY: f64 = 2.0;
/// Its step [m].
const SCAN_STEP_M: f64 = 0.02;
/// Points per scan of each sample's test [-].
const SCAN_POINTS: usize = 150;
/// The gate of the refinement of the best sample [m].
const SCAN_GATE_M: f64 = 0.05;

/// Points per scan of the slide search's quick refinements [-].
const SLIDE_POINTS: usize = 250;
/// A slide start that converges this close to the answer found nothing new [m], [deg].
const SLIDE_SAME_M: f64 = 0.02;
const SLIDE_SAME_DEG: f64 = 0.2;

fn refine_one(
    a: &PreparedScan,
    b: &PreparedScan,
    start: &Pose2,
    refine_params: &RefineParams,
    params: &RegisterParams,
    strict: Strictness,
) -> Refined {
    tested(a, b, refine(a, b, start, refine_params), params, strict)
}

/// The paper's MATCH (eq. 14) at `a_from_b`.
fn match_at(a: &PreparedScan, b: &PreparedScan, a_from_b: &Pose2, params: &RegisterParams) -> f64 {
    match_score(a, b, a_from_b, &params.score, &mut ScoreScratch::default()).total
}

/// A refinement with its strict test.
fn tested(
    a: &PreparedScan,
    b: &PreparedScan,
    r: Refinement,
    params: &RegisterParams,
    strict: Strictness,
) -> Refined {
    Refined {
        a_from_b: r.a_from_b,
        beyond_votes: false,
        reserve: false,
        check: check_consistency(a, b, &r.a_from_b, &params.consistency, strict),
        match_total: match_at(a, b, &r.a_from_b, params),
        covariance: r.covariance,
        iterations: r.iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::consistency::Tally;
    use crate::register::test_pairs::{office_pair, simulated_pair};
    use crate::register::{generate_hypotheses, register};
    use crate::sim::WorldKind;
    use nalgebra::{Matrix3, Vector3};

    /// A refined candidate with `agree_m` of agreeing and `violate_m` of contradicting surface
    /// (half in each direction, of 20 m tested each way) and a position deviation.
    fn refined(agree_m: f64, violate_m: f64, position_std_m: f64) -> Refined {
        let tally = Tally {
            tested_m: 20.0,
            agree_m: agree_m / 2.0,
            violate_m: violate_m / 2.0,
            violate_wall_m: 0.0,
        };
        let s2 = position_std_m * position_std_m;
        Refined {
            a_from_b: Pose2::IDENTITY,
            beyond_votes: false,
            reserve: false,
            check: Consistency {
                b_in_a: tally,
                a_in_b: tally,
            },
            match_total: 0.0,
            covariance: Matrix3::from_diagonal(&Vector3::new(s2, s2, 1e-8)),
            iterations: 1,
        }
    }

    #[test]
    fn an_alternative_along_a_bare_corridor_still_rivals_the_answer() {
        let d = DecisionParams::default();
        let best = refined(10.0, 0.0, 0.01);
        let corridor = refined(8.0, 0.0, 0.5);
        assert!(best.determined(&d));
        assert!(!corridor.determined(&d));
        // Evidence 8 m against 10 m: 0.8 ≥ the ambiguity ratio 0.7.
        assert!(corridor.rivals(&best, &d));
    }

    #[test]
    fn a_rival_needs_nearly_the_evidence_and_no_more_contradiction() {
        let d = DecisionParams::default();
        let best = refined(10.0, 0.0, 0.01);
        // 6.9 m of 10 m: just under the ratio.
        assert!(!refined(6.9, 0.0, 0.01).rivals(&best, &d));
        assert!(refined(7.1, 0.0, 0.01).rivals(&best, &d));
        // Agreeing 10 m and contradicting 0.3 m: evidence 10 − 10·0.3 = 7 m ≥ 7 m, but its
        // violation ratio 0.15/5.15 = 2.9 % exceeds the best's 0 % by more than the slack.
        assert!(!refined(10.0, 0.3, 0.01).rivals(&best, &d));
        // 0.1 m contradicting: ratio 1.0 %, within the slack of 1.5 %; evidence 9 m.
        assert!(refined(10.0, 0.1, 0.01).rivals(&best, &d));
    }

    #[test]
    fn only_a_weak_rival_of_a_strong_answer_is_weighed_against_its_forgiven_evidence() {
        let d = DecisionParams::default();
        // Agreeing 21.6 m, 0.49 m in free space: −2.9 m at 50×, 21.6 m once forgiven.
        let answer = refined(21.6, 0.49, 0.01);
        let weak = refined(1.5, 0.0, 0.01);
        assert!(weak.rivals(&answer, &d));
        assert!(weak.weak_rival_forgiven(&answer, &d, || 21.6));
        // Unless, forgiven, the answer still has too little evidence (its contradictions were not
        // small objects): 1.5 m ≥ 0.7 × 2.0 m.
        assert!(!weak.weak_rival_forgiven(&answer, &d, || 2.0));
        // A rival agreeing on what a match needs is never forgiven.
        assert!(!refined(4.1, 0.0, 0.01).weak_rival_forgiven(&answer, &d, || 21.6));
        // Nor is any rival of an answer agreeing on under 8 m.
        let weak_answer = refined(4.7, 0.17, 0.01);
        assert!(weak.rivals(&weak_answer, &d));
        assert!(!weak.weak_rival_forgiven(&weak_answer, &d, || 4.7));
    }

    #[test]
    fn an_answer_that_contradicts_free_space_is_rivalled_by_a_cleaner_pose_explaining_less() {
        // The simulated office pair #50: the answer, a 180° twin, agrees on 31.5 m and puts
        // 0.79 m where the other sensor saw free space; the truth agrees on 10.7 m, contradicting
        // nothing. Evidence at 10×: 23.6 m against 10.7 m, under the ratio; at 50×: −8 m.
        let d = DecisionParams::default();
        let twin = refined(31.5, 0.79, 0.01);
        let truth = refined(10.7, 0.0, 0.01);
        assert!(truth.rivals(&twin, &d));
        let plain = DecisionParams {
            doubt_contradiction_weight: 10.0,
            ..d.clone()
        };
        assert!(!truth.rivals(&twin, &plain));
        // An answer that contradicts nothing is not doubted for it.
        assert!(!truth.rivals(&refined(31.5, 0.0, 0.01), &d));
    }

    #[test]
    fn an_alternative_at_the_answers_heading_that_explains_more_and_contradicts_little_doubts_it() {
        // An answer agreeing on 5.3 m and contradicting nothing; an alternative at its heading
        // agreeing on 5.4 m and contradicting 0.35 m. Its violation ratio, 0.175 / 2.875 = 6.1 %
        // each way, is far above the answer's 0 % plus the slack: no rival by evidence.
        let d = DecisionParams::default();
        let answer = refined(5.3, 0.0, 0.01);
        let shifted = refined(5.4, 0.35, 0.01);
        assert!(!shifted.rivals(&answer, &d));
        assert!(shifted.outexplains(&answer, &d));
        // Explaining less, contradicting more than half a metre, or turned 20°: no doubt.
        assert!(!refined(5.2, 0.35, 0.01).outexplains(&answer, &d));
        assert!(!refined(5.4, 0.7, 0.01).outexplains(&answer, &d));
        let turned = Refined {
            a_from_b: Pose2::new(0.0, 0.0, 20f64.to_radians()),
            ..shifted
        };
        assert!(!turned.outexplains(&answer, &d));
        let off = DecisionParams {
            outexplained_max_violation_m: 0.0,
            ..d
        };
        assert!(!shifted.outexplains(&answer, &off));
    }

    /// A coarse candidate at x along the x axis, unrefined.
    fn candidate_at(x: f64, coarse_rank: f64, beyond_votes: bool) -> Candidate {
        Candidate {
            a_from_b: Pose2::new(x, 0.0, 0.0),
            coarse_rank,
            clean: false,
            beyond_votes,
            reserve: false,
        }
    }

    #[test]
    fn candidates_beyond_the_votes_never_crowd_out_those_found_by_votes() {
        let d = DecisionParams::default();
        let c = candidate_at;
        // 16 found by votes, ranks 10…25; 30 beyond them, all stronger (ranks 30…59), and one
        // stronger still at the pose of a found one.
        let mut scored: Vec<Candidate> = (0..16)
            .map(|k| c(k as f64, 10.0 + k as f64, false))
            .collect();
        scored.extend((0..30).map(|k| c(100.0 + k as f64, 30.0 + k as f64, true)));
        scored.push(c(15.1, 60.0, true));
        let kept = found_then_beyond(scored, &d);
        let found = kept.iter().filter(|k| !k.beyond_votes).count();
        assert_eq!(found, d.refined.min(16), "{kept:?}");
        let beyond: Vec<f64> = kept
            .iter()
            .filter(|k| k.beyond_votes)
            .map(|k| k.a_from_b.x)
            .collect();
        // The strongest beyond the votes, but not the one at a found pose: that one lends the
        // found one its better pose.
        assert_eq!(beyond.len(), BEYOND_CANDIDATES);
        assert_eq!(beyond[0], 129.0);
        assert!(!beyond.contains(&15.1));
        let lent = kept
            .iter()
            .find(|k| k.a_from_b.x == 15.1)
            .expect("the better pose");
        assert!(!lent.beyond_votes && lent.coarse_rank == 60.0);
        assert!(!kept.iter().any(|k| k.a_from_b.x == 15.0));
        // Those beyond the votes with less than `min_coarse_share` of the strongest one's rank,
        // wherever it was found, are not refined.
        let few = vec![
            c(0.0, 10.0, false),
            c(100.0, 60.0, true),
            c(200.0, 0.29 * 60.0, true),
            c(300.0, 0.31 * 60.0, true),
        ];
        let xs: Vec<f64> = found_then_beyond(few, &d)
            .iter()
            .map(|k| k.a_from_b.x)
            .collect();
        assert_eq!(xs, [0.0, 100.0, 300.0]);
        // Mixed in as before, the beyond ones would take every slot.
        let slots = d.refined;
        let mut mixed: Vec<Candidate> = (0..slots)
            .map(|k| c(k as f64, 10.0 + k as f64, false))
            .collect();
        mixed.extend((0..slots + 14).map(|k| c(1000.0 + k as f64, (10 + slots + k) as f64, true)));
        assert!(keep_distinct(mixed, &d).iter().all(|k| k.beyond_votes));
    }

    #[test]
    fn a_pose_beyond_the_votes_near_one_the_slots_crowded_out_is_vouched_for_by_the_votes() {
        let d = DecisionParams::default();
        let c = candidate_at;
        // Found by votes, as many as there are slots (ranks 40 down to 30); two more found by
        // votes are crowded out: one strong enough to be refined but for the slots
        // (13 ≥ 0.3 × 40), one not (11).
        let slots = d.refined;
        let mut scored: Vec<Candidate> = (0..slots)
            .map(|k| c(k as f64, 40.0 - 10.0 * k as f64 / slots as f64, false))
            .collect();
        scored.push(c(50.0, 13.0, false));
        scored.push(c(70.0, 11.0, false));
        // Beyond the votes, each stronger than either: near the first, near the second, and
        // near none.
        scored.extend([
            c(50.1, 15.0, true),
            c(70.1, 14.0, true),
            c(90.0, 13.0, true),
        ]);
        let kept = found_then_beyond(scored, &d);
        let beyond_votes = |x: f64| {
            kept.iter()
                .find(|k| k.a_from_b.x == x)
                .unwrap_or_else(|| panic!("{x} kept: {kept:?}"))
                .beyond_votes
        };
        assert!(!beyond_votes(50.1));
        assert!(beyond_votes(70.1));
        assert!(beyond_votes(90.0));
        // The crowded-out ones themselves are not refined.
        assert!(!kept
            .iter()
            .any(|k| k.a_from_b.x == 50.0 || k.a_from_b.x == 70.0));
        assert_eq!(kept.len(), slots + 3);
    }

    #[test]
    fn a_candidate_that_fails_refined_in_full_gives_way_to_the_next_and_doubts_it() {
        // The office pair's truth, quick-refined, behind a candidate whose quick test claimed
        // more evidence at a pose 200 m off, where refined in full nothing agrees.
        let (a, b, truth) = office_pair();
        let params = RegisterParams::default();
        let strict = Strictness::strict(&params.consistency);
        let quick = quick_refine_params(&params);
        let right = refine_one(&a, &b, &truth, &quick, &params, strict);
        let tally = Tally {
            agree_m: right.check.agreeing_m(),
            ..right.check.b_in_a
        };
        let failing = Refined {
            a_from_b: Pose2::new(200.0, 0.0, 0.0) * truth,
            check: Consistency {
                b_in_a: tally,
                a_in_b: tally,
            },
            ..right
        };
        assert!(failing.evidence() > right.evidence());
        let r = conclude(&a, &b, vec![failing, right], &params, None, &quick);
        // Judged on the truth; the candidate that failed still rivals it by its quick test.
        assert_eq!(r.status, Status::Ambiguous);
        assert_eq!(r.doubt, Some(Doubt::Rival));
        let (dt, dr) = r.a_from_b.expect("a pose").distance_to(&truth);
        assert!(dt < 0.02 && dr < 0.2f64.to_radians(), "{dt} m, {dr} rad");
        assert!(r
            .alternatives
            .iter()
            .any(|alt| alt.a_from_b.distance_to(&failing.a_from_b).0 < 1e-9));
        // Alone, the truth matches.
        let alone = conclude(&a, &b, vec![right], &params, None, &quick);
        assert_eq!(alone.status, Status::Matched);
    }

    #[test]
    fn the_shortlist_keeps_the_strongest_distinct_candidates_down_to_a_share_of_the_best() {
        let d = DecisionParams::default();
        let c = |x: f64, coarse_rank: f64| Candidate {
            a_from_b: Pose2::new(x, 0.0, 0.0),
            coarse_rank,
            clean: false,
            beyond_votes: false,
            reserve: false,
        };
        let scored = vec![
            c(0.0, 5.0), // 0.2 m from a stronger one: not distinct
            c(3.0, 2.9), // under 30 % of the strongest: not refined
            c(0.2, 9.0),
            c(5.0, 10.0),
            c(1.0, 3.1),
        ];
        let kept: Vec<f64> = keep_distinct(scored.clone(), &d)
            .iter()
            .map(|c| c.coarse_rank)
            .collect();
        assert_eq!(kept, [10.0, 9.0, 3.1]);
        let two = DecisionParams {
            refined: 2,
            ..d.clone()
        };
        assert_eq!(keep_distinct(scored.clone(), &two).len(), 2);
        // Only the full rotations found 0.2 and 5.0; 0.0, found by votes too, vouches for 0.2.
        let mut found = scored;
        found[2].beyond_votes = true;
        found[3].beyond_votes = true;
        let beyond: Vec<bool> = keep_distinct(found, &d)
            .iter()
            .map(|c| c.beyond_votes)
            .collect();
        assert_eq!(beyond, [true, false, false]);
    }

    #[test]
    fn by_default_every_rotation_the_histogram_gives_is_tested_in_full() {
        use crate::register::generate_hypotheses;
        let d = DecisionParams::default();
        let h = crate::register::HypothesisParams::default();
        assert_eq!(
            d.full_rotations,
            h.max_rotations * (2 * h.rotation_neighbours + 1)
        );
        // On a simulated pair: every hypothesis's rotation is among the `full_rotations`
        // strongest.
        let world = WorldKind::Office.scenario().world;
        let (a, b, _) = simulated_pair(
            &world,
            &Pose2::new(1.0, 1.0, 0.3),
            &Pose2::new(4.0, 3.0, 2.0),
            5,
        );
        let params = RegisterParams::default();
        let hypotheses = generate_hypotheses(&a, &b, &params.hypotheses);
        let mut thetas: Vec<f64> = hypotheses.iter().map(|h| h.a_from_b.theta).collect();
        thetas.sort_by(f64::total_cmp);
        thetas.dedup();
        assert!(thetas.len() > 8, "{} rotations", thetas.len());
        assert!(
            thetas.len() <= d.full_rotations,
            "{} rotations",
            thetas.len()
        );
    }

    #[test]
    fn a_pose_only_the_full_rotations_found_counts_only_with_more_evidence() {
        let d = DecisionParams::default();
        // Of 40 m tested: 10 m agreeing (evidence 0.25 of it), 14 m (0.35), and 14 m with
        // 0.3 m in free space (14 − 10 × 0.3 = 11 m: 0.275, though its support is 0.35).
        let weak = refined(10.0, 0.0, 0.01);
        let strong = refined(14.0, 0.0, 0.01);
        let stained = refined(14.0, 0.3, 0.01);
        assert_eq!(d.full_rotation_min_evidence, 0.3);
        assert!([weak, strong, stained].iter().all(|r| r.vouched(&d)));
        let beyond = |r: Refined| Refined {
            beyond_votes: true,
            ..r
        };
        assert!(!beyond(weak).vouched(&d));
        assert!(beyond(strong).vouched(&d));
        assert!((stained.check.support() - 0.35).abs() < 1e-12);
        assert!(!beyond(stained).vouched(&d));
        // With the two scans' segments agreeing there (MATCH 0.5), a quarter is enough.
        assert_eq!(d.segment_backed_min_evidence, 0.25);
        let backed = |r: Refined, m: f64| Refined {
            match_total: m,
            ..beyond(r)
        };
        assert!(backed(weak, 0.5).vouched(&d));
        assert!(!backed(weak, 0.49).vouched(&d));
        assert!(!backed(refined(9.9, 0.0, 0.01), 2.0).vouched(&d));
        // Only the clean reserve found it: evidence of a fifth of the 40 m tested, 8 m.
        assert_eq!(d.clean_min_evidence, 0.2);
        let reserve = |r: Refined| Refined { reserve: true, ..r };
        assert!(reserve(weak).vouched(&d));
        assert!(!reserve(refined(7.9, 0.0, 0.01)).vouched(&d));
        assert!(refined(7.9, 0.0, 0.01).vouched(&d));
        assert!(!reserve(refined(10.0, 0.3, 0.01)).vouched(&d));
        // Clean when chosen, it must stay clean refined: 1 cm in free space is too much.
        assert!(!reserve(refined(10.0, 0.01, 0.01)).vouched(&d));
        assert!(refined(10.0, 0.01, 0.01).vouched(&d));
    }

    #[test]
    fn clean_candidates_the_strongest_crowd_out_are_refined_when_nothing_else_is_consistent() {
        // Two sensors of the bundled L corridor that share about 16 % of what they see (`bench
        // accuracy` pair 12). The strongest candidates, all metres off, explain more at the
        // coarse tolerance than the truth, which the coarse test finds clean; none of them
        // survives its strict test. With 16 refined slots (the default until the thirteenth
        // session) the strongest crowd the truth out; with the 32 of today it is refined with
        // them.
        let world = WorldKind::LCorridor.scenario().world;
        let world_from_a = Pose2::new(2.946, 0.201, 1.2539);
        let world_from_b = Pose2::new(0.132, 6.341, -0.4468);
        let (a, b, truth) = simulated_pair(&world, &world_from_a, &world_from_b, 2);
        let defaults = RegisterParams::default();
        let mut params = defaults.clone();
        params.decision.refined = 16;
        let near_truth = |p: &Pose2| {
            let (dt, dr) = p.distance_to(&truth);
            dt < 0.3 && dr < 3f64.to_radians()
        };
        let hypotheses = generate_hypotheses(&a, &b, &params.hypotheses);
        let list = shortlist(&a, &b, &hypotheses, &params);
        assert!(!list.strongest.iter().any(|c| near_truth(&c.a_from_b)));
        assert!(list.clean.iter().any(|c| near_truth(&c.a_from_b)));
        let found = register(&a, &b, &params).unwrap();
        assert_eq!(found.status, Status::Matched);
        let (dt, dr) = found.a_from_b.unwrap().distance_to(&truth);
        assert!(dt < 0.02 && dr < 0.2f64.to_radians(), "{dt} m, {dr} rad");
        params.decision.clean_candidates = 0;
        assert_eq!(register(&a, &b, &params).unwrap().status, Status::NoMatch);
        let list = shortlist(&a, &b, &hypotheses, &defaults);
        assert!(list.strongest.iter().any(|c| near_truth(&c.a_from_b)));
        let found = register(&a, &b, &defaults).unwrap();
        assert_eq!(found.status, Status::Matched);
        assert!(near_truth(&found.a_from_b.unwrap()));
    }

    #[test]
    fn an_origin_is_hidden_just_behind_a_surface_the_other_measured_not_before_or_far_beyond() {
        let (a, _, _) = office_pair();
        // A's beam nearest straight ahead, and the surface it measured.
        let k = a.polar_beam(0.0).unwrap();
        let bearing = a.view.beam_bearing_rad[k];
        let range = a.view.beam_range_m[k];
        assert!(range.is_finite() && range > 3.0, "{range}");
        let at = |r: f64| Pose2::new(r * bearing.cos(), r * bearing.sin(), 2.0);
        assert!(origin_hidden(&a, &at(range + 1.0)));
        assert!(
            !origin_hidden(&a, &at(range - 1.0)),
            "in front of the surface"
        );
        assert!(!origin_hidden(&a, &at(range + 0.1)), "within the margin");
        assert!(
            !origin_hidden(&a, &at(range + 5.0)),
            "a room beyond, not the one behind"
        );
    }

    #[test]
    fn the_evidence_scan_finds_the_truth_along_a_weak_axis_the_refinement_missed() {
        // An answer 0.2 m from the truth along x, whose covariance says x is its weak direction
        // (10 cm against 1 cm): the scan samples the evidence along x and refines the best
        // sample with a 5 cm gate, back to the truth. Without the scan the answer stays.
        let (a, b, truth) = office_pair();
        let params = RegisterParams::default();
        let strict = Strictness::strict(&params.consistency);
        let off = Pose2::new(truth.x + 0.2, truth.y, truth.theta);
        let answer = Refined {
            a_from_b: off,
            beyond_votes: false,
            reserve: false,
            check: check_consistency(&a, &b, &off, &params.consistency, strict),
            match_total: match_at(&a, &b, &off, &params),
            covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 1e-4, 1e-6)),
            iterations: 1,
        };
        let found = scan_weak_axis(&a, &b, answer, &params, strict);
        let (dt, dr) = found.a_from_b.distance_to(&truth);
        assert!(dt < 0.02 && dr < 0.2f64.to_radians(), "{dt} m, {dr} rad");
        let mut without = params.clone();
        without.decision.scan_reach_m = 0.0;
        assert_eq!(
            scan_weak_axis(&a, &b, answer, &without, strict).a_from_b,
            off
        );
        // An isotropic answer is not scanned: its covariance names no weak direction.
        let round = Refined {
            covariance: Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-6)),
            ..answer
        };
        assert_eq!(scan_weak_axis(&a, &b, round, &params, strict).a_from_b, off);
    }

    /// The truth refined in full, with its strict test.
    fn refined_truth(a: &PreparedScan, b: &PreparedScan, truth: &Pose2) -> Refined {
        let params = RegisterParams::default();
        let strict = Strictness::strict(&params.consistency);
        refine_one(a, b, truth, &params.refine, &params, strict)
    }

    #[test]
    fn a_corridor_pinned_only_by_a_shallow_recess_has_a_rival_along_it() {
        // A corridor 2.4 m wide and 80 m long (its ends beyond the sensors' 30 m), with one
        // recess 1 m wide and 5 cm deep in a wall: the recess' edges pin x to millimetres in the
        // refinement's covariance, but the pose 0.5 m along the corridor explains nearly all the
        // same surface and contradicts nothing.
        use crate::geometry::Point;
        let mut world = crate::sim::World::new();
        world.add_polyline(&[
            Point::new(-40.0, 1.2),
            Point::new(1.0, 1.2),
            Point::new(1.0, 1.25),
            Point::new(2.0, 1.25),
            Point::new(2.0, 1.2),
            Point::new(40.0, 1.2),
        ]);
        world.add_segment(Point::new(-40.0, -1.2), Point::new(40.0, -1.2));
        let (a, b, truth) = crate::register::test_pairs::simulated_pair(
            &world,
            &Pose2::new(0.0, -1.1, 90f64.to_radians()),
            &Pose2::new(3.0, 1.1, -90f64.to_radians()),
            5,
        );
        let params = RegisterParams::default();
        let strict = Strictness::strict(&params.consistency);
        let answer = refined_truth(&a, &b, &truth);
        assert!(answer.determined(&params.decision), "{answer:?}");
        let rival = rival_along_weak_axis(&a, &b, &answer, &params, strict)
            .expect("a rival along the corridor");
        // At the answer's heading and across-corridor position, at least `distinct_m` along (A
        // faces across the corridor: in its frame the corridor runs along y).
        let along = rival.a_from_b.y - answer.a_from_b.y;
        let across = rival.a_from_b.x - answer.a_from_b.x;
        assert!(
            along.abs() > 0.49 && across.abs() < 0.01,
            "{along} m along, {across} m across"
        );
        assert_eq!(rival.a_from_b.theta, answer.a_from_b.theta);
        assert!(rival.rivals(&answer, &params.decision));
        let mut off = params.clone();
        off.decision.rival_reach_m = 0.0;
        assert!(rival_along_weak_axis(&a, &b, &answer, &off, strict).is_none());
    }

    #[test]
    fn a_room_pinned_by_its_walls_has_no_rival_along_any_axis() {
        let (a, b, truth) = office_pair();
        let params = RegisterParams::default();
        let strict = Strictness::strict(&params.consistency);
        let answer = refined_truth(&a, &b, &truth);
        // Whatever direction the covariance names, a shift of half a metre or more in the office
        // loses too much: forced anisotropic along x, then along y.
        for (sx, sy) in [(0.01, 1e-4), (1e-4, 0.01)] {
            let forced = Refined {
                covariance: Matrix3::from_diagonal(&Vector3::new(sx, sy, 1e-6)),
                ..answer
            };
            assert!(rival_along_weak_axis(&a, &b, &forced, &params, strict).is_none());
        }
    }

    #[test]
    fn passers_by_make_a_periodic_corridors_twin_ambiguous() {
        // The bundled periodic corridor (door recesses every 4 m), sensors 0 and 2, five people
        // in each scan (seed 2). Without forgiving passers-by the answer is a twin 8.3 m off:
        // the one pose that hides every person in the other sensor's shadow, so every other
        // twin, the truth included, is dirtier by a person or two and none rivals it.
        use crate::scan::Mount;
        use crate::sim::{simulate_scan, People, SensorModel, WorldKind};
        use rand::SeedableRng;
        let scenario = WorldKind::SymmetricCorridor.scenario();
        let (world_from_a, world_from_b) = (scenario.sensors[0].1, scenario.sensors[2].1);
        let model = SensorModel::utm30lx();
        let people = People::new(5, 0.2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let crowd_a = people.sample(&scenario.world, &mut rng);
        let a = simulate_scan(&scenario.world, &world_from_a, &model, &crowd_a, &mut rng);
        let crowd_b = people.sample(&scenario.world, &mut rng);
        let b = simulate_scan(&scenario.world, &world_from_b, &model, &crowd_b, &mut rng);
        let mut params = RegisterParams::default();
        let a = crate::register::prepare(&a, &Mount::LEVEL, &params);
        let b = crate::register::prepare(&b, &Mount::LEVEL, &params);
        let truth = world_from_a.inverse() * world_from_b;
        let found = crate::register::register(&a, &b, &params).unwrap();
        assert_eq!(found.status, Status::Ambiguous, "{found:?}");
        assert_eq!(found.doubt, Some(Doubt::Rival));
        params.decision.passer_by_m = 0.0;
        let plain = crate::register::register(&a, &b, &params).unwrap();
        assert_eq!(plain.status, Status::Matched, "{plain:?}");
        let (dt, _) = plain.a_from_b.unwrap().distance_to(&truth);
        assert!(dt > 4.0, "{dt} m");
    }

    #[test]
    fn a_strong_hypothesis_half_a_metre_off_is_aligned_and_shortlisted() {
        let (a, b, truth) = office_pair();
        let mut params = RegisterParams::default();
        // The point pairs at the hypothesis' rotation find the truth by themselves: off, to
        // test the rescue alone.
        params.decision.full_rotation_point_peaks = 0;
        // The truth moved 0.54 m and turned 1°, as a vote peak between two ridges can be.
        let off = truth * Pose2::new(-0.5, 0.2, 1f64.to_radians());
        let hypotheses = [Hypothesis {
            a_from_b: off,
            votes: 10.0,
        }];
        let near_truth = |c: &[Candidate]| {
            c.iter().any(|c| {
                let (dt, dr) = c.a_from_b.distance_to(&truth);
                dt < 0.1 && dr < 0.5f64.to_radians()
            })
        };
        let mut without = params.clone();
        without.decision.rescued = 0;
        let plain = shortlist(&a, &b, &hypotheses, &without);
        assert!(
            plain.strongest.is_empty() && plain.clean.is_empty(),
            "the offset pose passes the coarse test: {:?}",
            plain.strongest
        );
        let rescued = shortlist(&a, &b, &hypotheses, &params).strongest;
        assert!(near_truth(&rescued), "{rescued:?} vs {truth:?}");
    }

    /// Pair `index` of the simulated pairs without real maps drawn with `sim`, asserted to be
    /// from `source`.
    fn drawn_pair(
        sim: crate::eval::SimPairParams,
        index: usize,
        source: &str,
    ) -> crate::eval::EvalPair {
        let pair = crate::eval::sim_pairs(None, &sim).swap_remove(index);
        assert_eq!(pair.source, source);
        pair
    }

    /// Pair `index` of the simulated pairs without real maps drawn with `sim`, from `source`:
    /// `matched` within 5 cm and 0.5° with the defaults. Returns its outcome once `without` has
    /// changed them.
    fn matched_by_default(
        sim: crate::eval::SimPairParams,
        index: usize,
        source: &str,
        without: impl FnOnce(&mut RegisterParams),
    ) -> crate::eval::Outcome {
        use crate::eval::evaluate;
        let pair = &drawn_pair(sim, index, source);
        let mut params = RegisterParams::default();
        let found = evaluate(pair, &params, None);
        assert_eq!(found.status, Status::Matched, "{found:?}");
        let (dt, dr) = found.error.unwrap();
        assert!(dt < 0.05 && dr < 0.5f64.to_radians(), "{dt} m, {dr} rad");
        without(&mut params);
        evaluate(pair, &params, None)
    }

    #[test]
    fn the_corridor_search_finds_a_truth_no_vote_peak_is_near() {
        // `bench accuracy --seed 1 --placements 6 --verbose` without real maps, pair #71: two
        // sensors in the bundled floor's corridor, 35 % overlap. No candidate found by votes is
        // consistent; the truth lies along the corridor from them.
        let sim = crate::eval::SimPairParams {
            placements_per_world: 6,
            seed: 1,
            ..Default::default()
        };
        let plain = matched_by_default(sim, 71, "floor", |p| p.decision.corridor_reach_m = 0.0);
        assert_eq!(plain.status, Status::NoMatch, "{plain:?}");
        assert_eq!(plain.doubt, Some(Doubt::NothingConsistent));
    }

    #[test]
    fn a_pose_with_a_quarter_agreeing_counts_when_the_segments_back_it() {
        // `bench accuracy --seed 1 --placements 10 --verbose` without real maps, pair #8: two
        // sensors of the bundled L corridor sharing 13 % of their view, no people. Only
        // the full rotations find the truth, with support 0.28 (evidence under 0.3) and walls
        // of both scans on each other (MATCH 0.87, over 0.5).
        let sim = crate::eval::SimPairParams {
            placements_per_world: 10,
            seed: 1,
            ..Default::default()
        };
        let plain = matched_by_default(sim, 8, "l-corridor", |p| {
            p.decision.segment_backed_min_evidence = p.decision.full_rotation_min_evidence
        });
        assert_eq!(plain.status, Status::NoMatch, "{plain:?}");
    }

    #[test]
    fn the_point_pairs_find_a_tilted_pair_nothing_else_finds() {
        // `bench accuracy --tilted --seed 2 --verbose` without real maps, pair #21: two tilted
        // sensors of the bundled room sharing 12 % of what they keep above the floor. No line
        // pair or edge-point hypothesis tested is near the truth; a point pair is.
        let sim = crate::eval::SimPairParams {
            tilted: true,
            seed: 2,
            ..Default::default()
        };
        let plain = matched_by_default(sim, 21, "room", |p| {
            p.decision.full_rotation_point_peaks = 0
        });
        assert_eq!(plain.status, Status::NoMatch, "{plain:?}");
    }

    #[test]
    fn a_tilted_pair_is_not_matched_where_a_wall_lies_in_the_others_free_space() {
        // `bench accuracy --tilted --seed 1 --verbose`, pair #27: two tilted sensors at the two
        // dead ends of the bundled L corridor, sharing nothing. The ends look alike; the
        // answer that lays one on the other, 17.6 m off, puts the door frames near each end a
        // few decimetres into the other's free space: within the violation ratio, but wall.
        use crate::eval::evaluate;
        let sim = crate::eval::SimPairParams {
            tilted: true,
            seed: 1,
            ..Default::default()
        };
        let pair = &drawn_pair(sim, 27, "l-corridor");
        assert_eq!(pair.overlap, 0.0);
        let found = evaluate(pair, &RegisterParams::default(), None);
        assert_ne!(found.status, Status::Matched, "{found:?}");
        let mut params = RegisterParams::default();
        params.consistency.tilted_max_wall_violation_m = 1e6;
        let fooled = evaluate(pair, &params, None);
        assert_eq!(fooled.status, Status::Matched, "{fooled:?}");
        let (dt, _) = fooled.error.unwrap();
        assert!(dt > 10.0, "{dt} m");
    }

    #[test]
    fn people_in_free_space_do_not_let_a_pose_seeing_next_to_nothing_doubt_a_strong_answer() {
        // `bench accuracy --seed 1 --people 5 --verbose`, pair #75: two sensors of the bundled
        // floor sharing 71 % of their view, five people in each scan. The answer, right to the
        // millimetre, puts people in the other's free space, so its evidence at 50× is
        // negative; a clean pose agreeing on less than a match needs made it `ambiguous`.
        let sim = crate::eval::SimPairParams {
            people: 5,
            seed: 1,
            ..Default::default()
        };
        let plain = matched_by_default(sim, 75, "floor", |p| {
            p.decision.forgiven_doubt_min_agreeing_m = 1e6
        });
        assert_eq!(plain.status, Status::Ambiguous, "{plain:?}");
        assert_eq!(plain.doubt, Some(Doubt::Rival));
    }
}
