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

pub mod consistency;
pub mod decide;
pub mod hypotheses;
pub mod prepared;
pub mod refine;
pub mod score;

pub use consistency::{point_verdicts, Consistency, ConsistencyParams, Tally, Verdict};
pub use decide::{Alternative, DecisionParams, Doubt, Registration, Status};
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
    let mut result = decide::judge(a, b, &candidates, params);
    result.diagnostics.hypotheses = hypotheses.len();
    result.diagnostics.time_ms = started.elapsed().as_secs_f64() * 1e3;
    Ok(result)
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
