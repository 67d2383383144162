//! Global registration of two scans with no initial guess (§3.4–§3.5, then beyond).
//!
//! [`register`] finds `a_from_b`, sensor B's pose in sensor A's frame (p_A = R(θ)·p_B + t,
//! eq. 15), from one scan of each. One file per stage:
//! - [`prepared`]: features (§3.3) and the indices every stage queries;
//! - [`hypotheses`]: line-pair and edge-point-pair hypotheses (§3.4.1–§3.4.2), by voting;
//! - [`score`]: MATCH = β·SIM + (1−β)·CON (eq. 8–14);
//! - [`consistency`]: agreement, overlap and the free-space test (§3.5);
//! - [`refine`]: robust symmetric point-to-line ICP and the pose covariance;
//! - [`decide`]: the confidence judgement against the best distinct alternative.
//!
//! [`register_near`] does the same within a [`Region`] around a rough pose, for when one is
//! known.

pub mod consistency;
pub mod decide;
pub mod hypotheses;
pub mod prepared;
pub mod refine;
pub mod score;

pub use consistency::{point_verdicts, Consistency, ConsistencyParams, Tally, Verdict};
pub use decide::{Alternative, DecisionParams, Doubt, Region, Registration, Status};
pub use hypotheses::{generate_hypotheses, Hypothesis, HypothesisParams};
pub use prepared::PreparedScan;
pub use refine::{refine, RefineParams, Refinement};
pub use score::{match_score, MatchScore, ScoreParams, ScoreScratch};

use crate::features::FeatureParams;
use crate::params::check_closed;
use crate::scan::{Mount, Scan, View};
use crate::ParamError;
use serde::{Deserialize, Serialize};

/// Parameters of the whole registration, nested as the pipeline runs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterParams {
    /// Beams → points (§4.1).
    pub projection: ProjectionParams,
    /// Feature extraction (§3.3).
    pub features: FeatureParams,
    /// Hypothesis generation (§3.4.1–§3.4.2).
    pub hypotheses: HypothesisParams,
    /// The MATCH score (eq. 8–14).
    pub score: ScoreParams,
    /// Agreement and the free-space test (§3.5).
    pub consistency: ConsistencyParams,
    /// Local refinement.
    pub refine: RefineParams,
    /// Confidence.
    pub decision: DecisionParams,
}

impl RegisterParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.projection.validate()?;
        self.features.validate()?;
        self.hypotheses.validate()?;
        self.score.validate()?;
        self.consistency.validate()?;
        self.refine.validate()?;
        self.decision.validate()
    }

    /// True when a pose whose strict test ([`consistency_at`]) is `check` is consistent enough
    /// to be a match: at most `consistency.max_violation_ratio` of either scan's visible surface
    /// in the other's free space, and at least `decision.min_agreeing_m` and
    /// `decision.min_support` agreeing. What `register` asks of a candidate before refining it
    /// in full.
    pub fn accepts(&self, check: &Consistency) -> bool {
        check.violation_ratio() <= self.consistency.max_violation_ratio
            && check.agreeing_m() >= self.decision.min_agreeing_m
            && check.support() >= self.decision.min_support
    }

    /// [`accepts`](Self::accepts), and for a pair with a tilted sensor at most
    /// `consistency.tilted_max_wall_violation_m` of wall in the other's free space: what
    /// `register` asks of its answer, refined in full, before judging it against the
    /// alternatives. (Not of a candidate's quick refinement: a pose a centimetre off can put a
    /// few points of a wall seen at grazing incidence within the free-space margin.)
    pub fn accepts_answer(&self, check: &Consistency) -> bool {
        self.accepts(check)
            && check.wall_violating_m() <= self.consistency.tilted_max_wall_violation_m
    }
}

/// Parameters of the projection of beams to the horizontal plane (eq. 16).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProjectionParams {
    /// Hits lower than this above the floor are floor, dropped when the height is known [m].
    pub floor_margin_m: f64,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        Self {
            floor_margin_m: 0.08,
        }
    }
}

impl ProjectionParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_closed("projection.floor_margin_m", self.floor_margin_m, 0.0, 10.0)
    }
}

/// Projects and prepares one scan for registration.
pub fn prepare(scan: &Scan, mount: &Mount, params: &RegisterParams) -> PreparedScan {
    let view = View::new(scan, mount, params.projection.floor_margin_m);
    PreparedScan::new(view, &params.features)
}

/// B's pose in A's frame from one scan of each, with no initial guess.
///
/// ```
/// use lidarmap::register::{register, prepare, RegisterParams, Status};
/// use lidarmap::scan::Mount;
/// use lidarmap::sim::{simulate_scan, SensorModel, WorldKind};
/// use rand::SeedableRng;
///
/// let scenario = WorldKind::Room.scenario();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
/// let model = SensorModel::utm30lx();
/// let (_, world_from_a) = &scenario.sensors[0];
/// let (_, world_from_b) = &scenario.sensors[1];
/// let a = simulate_scan(&scenario.world, world_from_a, &model, &[], &mut rng);
/// let b = simulate_scan(&scenario.world, world_from_b, &model, &[], &mut rng);
/// let params = RegisterParams::default();
/// let (pa, pb) = (prepare(&a, &Mount::LEVEL, &params), prepare(&b, &Mount::LEVEL, &params));
/// let result = register(&pa, &pb, &params).unwrap();
/// assert_eq!(result.status, Status::Matched);
/// let truth = world_from_a.inverse() * *world_from_b;
/// let (dt, dr) = result.a_from_b.unwrap().distance_to(&truth);
/// assert!(dt < 0.05 && dr < 0.5f64.to_radians());
/// ```
pub fn register(
    a: &PreparedScan,
    b: &PreparedScan,
    params: &RegisterParams,
) -> Result<Registration, ParamError> {
    params.validate()?;
    let started = std::time::Instant::now();
    // 1. Features of both scans (§3.3) are in the prepared scans.
    // 2. Hypotheses from line pairs and edge-point pairs (§3.4.1, §3.4.2).
    let hypotheses = generate_hypotheses(a, b, &params.hypotheses);
    // 3. Score MATCH = β·SIM + (1−β)·CON (eq. 14); keep the best distinct ones that pass the
    //    free-space check (§3.5).
    let candidates = decide::shortlist(a, b, &hypotheses, params);
    // 4. Refine each locally; judge confidence against the best distinct alternative.
    let mut result = decide::judge(a, b, &hypotheses, &candidates, params, None);
    result.diagnostics.hypotheses = hypotheses.len();
    result.diagnostics.time_ms = started.elapsed().as_secs_f64() * 1e3;
    Ok(result)
}

/// B's pose in A's frame, searched only in `region`: for a pose known roughly (a tape measure, a
/// previous calibration), or to choose among the alternatives of an `ambiguous` answer. Within
/// the region the judgement is [`register`]'s: `matched` when one pose there is consistent and
/// clearly better than any other there. A region holding a wrong twin gets the twin.
///
/// Beyond the hypotheses that fall in the region, every pose of a grid over it (a translation
/// cell and a rotation bin apart, `hypotheses.translation_cell_m` and
/// `hypotheses.rotation_bin_deg`) is tested, so the search does not depend on the votes there;
/// for a region too large for that (more than [`MAX_REGION_GRID_POSES`] poses: the default
/// 1 m and 15° are 2511) the hypotheses alone.
pub fn register_near(
    a: &PreparedScan,
    b: &PreparedScan,
    params: &RegisterParams,
    region: &Region,
) -> Result<Registration, ParamError> {
    params.validate()?;
    region.validate()?;
    let started = std::time::Instant::now();
    let h = &params.hypotheses;
    // Hypotheses within a cell and a bin of the region: their pose may be that far off.
    let loose = Region {
        radius_m: region.radius_m + h.translation_cell_m,
        turn_deg: region.turn_deg + h.rotation_bin_deg,
        ..*region
    };
    let mut hypotheses: Vec<Hypothesis> = generate_hypotheses(a, b, h)
        .into_iter()
        .filter(|hyp| loose.contains(&hyp.a_from_b))
        .collect();
    let voted = hypotheses.len();
    if let Some(grid) = region_grid(region, h) {
        hypotheses.extend(grid.into_iter().map(|a_from_b| Hypothesis {
            a_from_b,
            votes: 0.0,
        }));
    }
    // Every one of them tested, none "beyond the votes".
    let mut within = params.clone();
    within.decision.scored = hypotheses.len();
    within.decision.full_rotations = 0;
    let candidates =
        decide::shortlist(a, b, &hypotheses, &within).filter(|pose| loose.contains(pose));
    // No corridor search: the region's grid is tested in full.
    let mut result = decide::judge(a, b, &[], &candidates, &within, Some(region));
    result.diagnostics.hypotheses = voted;
    result.diagnostics.time_ms = started.elapsed().as_secs_f64() * 1e3;
    Ok(result)
}

/// Most poses of a region's grid that [`register_near`] tests: eight times the default
/// region's, whose grid about doubles the time of a pair.
pub const MAX_REGION_GRID_POSES: usize = 20_000;

/// Poses a translation cell and a rotation bin apart covering `region` [m, rad]; `None` when
/// they would be more than [`MAX_REGION_GRID_POSES`].
fn region_grid(region: &Region, params: &HypothesisParams) -> Option<Vec<crate::geometry::Pose2>> {
    let cell = params.translation_cell_m;
    let bin = params.rotation_bin_deg;
    let n_xy = (region.radius_m / cell).floor();
    let n_theta = (region.turn_deg / bin).floor();
    // Cheaply too many: the square inscribed in the disk alone holds (2⌊n/√2⌋ + 1)² cells per
    // rotation (and this bounds the loops below).
    let inscribed = 2.0 * (n_xy / std::f64::consts::SQRT_2).floor() + 1.0;
    if inscribed * inscribed * (2.0 * n_theta + 1.0) > MAX_REGION_GRID_POSES as f64 {
        return None;
    }
    let (n_xy, n_theta) = (n_xy as i64, n_theta as i64);
    let offsets: Vec<(f64, f64)> = (-n_xy..=n_xy)
        .flat_map(|i| (-n_xy..=n_xy).map(move |j| (i as f64 * cell, j as f64 * cell)))
        .filter(|(dx, dy)| dx.hypot(*dy) <= region.radius_m)
        .collect();
    let rotations = (2 * n_theta + 1) as usize;
    if offsets.len() * rotations > MAX_REGION_GRID_POSES {
        return None;
    }
    let c = region.around;
    Some(
        (-n_theta..=n_theta)
            .flat_map(|k| {
                let theta = c.theta + (k as f64 * bin).to_radians();
                offsets
                    .iter()
                    .map(move |(dx, dy)| crate::geometry::Pose2::new(c.x + dx, c.y + dy, theta))
            })
            .collect(),
    )
}

/// The strict consistency test (§3.5) of one pose: support, overlap and violations.
pub fn consistency_at(
    a: &PreparedScan,
    b: &PreparedScan,
    a_from_b: &crate::geometry::Pose2,
    params: &RegisterParams,
) -> Consistency {
    let strict = consistency::Strictness::strict(&params.consistency);
    consistency::check_consistency(a, b, a_from_b, &params.consistency, strict)
}

/// Simulated pairs for the registration stages' unit tests.
#[cfg(test)]
pub(crate) mod test_pairs {
    use super::{prepare, PreparedScan, RegisterParams};
    use crate::geometry::Pose2;
    use crate::scan::Mount;
    use crate::sim::{simulate_scan, Circle, SensorModel, World, WorldKind};
    use rand::SeedableRng;

    /// UTM-30LX-EW scans of `world` from two level sensors (one generator seeded with `seed`,
    /// A's scan first), prepared with the defaults, and B's true pose in A's frame.
    pub(crate) fn simulated_pair(
        world: &World,
        world_from_a: &Pose2,
        world_from_b: &Pose2,
        seed: u64,
    ) -> (PreparedScan, PreparedScan, Pose2) {
        simulated_pair_with_people(world, world_from_a, world_from_b, (&[], &[]), seed)
    }

    /// [`simulated_pair`] with people (circles) in A's scan and in B's.
    pub(crate) fn simulated_pair_with_people(
        world: &World,
        world_from_a: &Pose2,
        world_from_b: &Pose2,
        people: (&[Circle], &[Circle]),
        seed: u64,
    ) -> (PreparedScan, PreparedScan, Pose2) {
        let model = SensorModel::utm30lx();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let a = simulate_scan(world, world_from_a, &model, people.0, &mut rng);
        let b = simulate_scan(world, world_from_b, &model, people.1, &mut rng);
        let params = RegisterParams::default();
        (
            prepare(&a, &Mount::LEVEL, &params),
            prepare(&b, &Mount::LEVEL, &params),
            world_from_a.inverse() * *world_from_b,
        )
    }

    /// The bundled office's sensors 0 and 1, seed 3.
    pub(crate) fn office_pair() -> (PreparedScan, PreparedScan, Pose2) {
        let scenario = WorldKind::Office.scenario();
        simulated_pair(
            &scenario.world,
            &scenario.sensors[0].1,
            &scenario.sensors[1].1,
            3,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use crate::sim::WorldKind;

    /// The bundled periodic corridor (door recesses every 4 m), sensors 0 and 2, seed 2.
    fn corridor_pair() -> (PreparedScan, PreparedScan, Pose2) {
        let scenario = WorldKind::SymmetricCorridor.scenario();
        test_pairs::simulated_pair(
            &scenario.world,
            &scenario.sensors[0].1,
            &scenario.sensors[2].1,
            2,
        )
    }

    fn near(around: Pose2) -> Region {
        Region {
            around,
            radius_m: 1.0,
            turn_deg: 15.0,
        }
    }

    #[test]
    fn a_region_around_the_truth_decides_a_periodic_corridor() {
        let (a, b, truth) = corridor_pair();
        let params = RegisterParams::default();
        let everywhere = register(&a, &b, &params).unwrap();
        assert_eq!(everywhere.status, Status::Ambiguous, "{everywhere:?}");
        // A rough guess: 0.36 m and 4° off.
        let guess = truth * Pose2::new(0.3, -0.2, 4f64.to_radians());
        let found = register_near(&a, &b, &params, &near(guess)).unwrap();
        assert_eq!(found.status, Status::Matched, "{found:?}");
        let (dt, dr) = found.a_from_b.unwrap().distance_to(&truth);
        assert!(
            dt < 0.05 && dr.to_degrees() < 0.5,
            "{dt} m, {}°",
            dr.to_degrees()
        );
        assert!(found
            .alternatives
            .iter()
            .all(|alt| near(guess).contains(&alt.a_from_b)));
    }

    #[test]
    fn a_region_holding_a_twin_gets_the_twin_and_an_empty_one_nothing() {
        let (a, b, truth) = corridor_pair();
        let params = RegisterParams::default();
        let everywhere = register(&a, &b, &params).unwrap();
        let twin = everywhere
            .a_from_b
            .iter()
            .chain(everywhere.alternatives.iter().map(|alt| &alt.a_from_b))
            .find(|p| p.distance_to(&truth).0 > 3.0)
            .copied()
            .expect("a periodic corridor has twins");
        let found = register_near(&a, &b, &params, &near(twin)).unwrap();
        let pose = found.a_from_b.expect("the twin is consistent");
        assert!(near(twin).contains(&pose), "{pose:?} outside");
        assert!(pose.distance_to(&truth).0 > 3.0);
        // 40 m across the corridor: nothing there.
        let nowhere = truth * Pose2::new(0.0, 40.0, 0.0);
        let found = register_near(&a, &b, &params, &near(nowhere)).unwrap();
        assert_eq!(found.status, Status::NoMatch, "{found:?}");
        assert!(found.a_from_b.is_none());
    }

    #[test]
    fn the_region_grid_covers_the_region_a_cell_and_a_bin_apart() {
        let h = HypothesisParams::default();
        let region = near(Pose2::new(1.0, 2.0, 0.3));
        let grid = region_grid(&region, &h).expect("the default region is gridded");
        assert_eq!(
            grid.len(),
            81 * 31,
            "81 cells within 1 m, 0.2 m apart, at 31 rotations"
        );
        assert!(grid.iter().all(|p| region.contains(p)));
        // Every pose of the region is within half a cell diagonal and half a bin of one.
        let probe = Pose2::new(1.0 + 0.53, 2.0 - 0.31, 0.3 + 7.4f64.to_radians());
        let nearest = grid
            .iter()
            .map(|g| g.distance_to(&probe))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)))
            .unwrap();
        assert!(nearest.0 <= 0.1 * 2f64.sqrt() + 1e-9 && nearest.1.to_degrees() <= 0.5 + 1e-9);
        // Too big a region is not gridded.
        let huge = Region {
            radius_m: 1000.0,
            ..region
        };
        assert!(region_grid(&huge, &h).is_none());
    }

    #[test]
    fn a_region_must_be_a_finite_pose_with_a_radius_and_a_turn() {
        let (a, b, truth) = corridor_pair();
        let params = RegisterParams::default();
        for bad in [
            Region {
                radius_m: 0.0,
                ..near(truth)
            },
            Region {
                turn_deg: -1.0,
                ..near(truth)
            },
            near(Pose2::new(f64::NAN, 0.0, 0.0)),
        ] {
            assert!(register_near(&a, &b, &params, &bad).is_err(), "{bad:?}");
        }
    }
}
