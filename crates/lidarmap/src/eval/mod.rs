//! Accuracy reports: many scan pairs with known relative poses, registered and tabulated by
//! overlap band, next to a plain ICP started at identity (what ICP does with no initial guess).
//!
//! - [`sim_pairs`]: pairs of simulated UTM-30LX-EW scans in the bundled worlds and in real
//!   building maps (ROS map_server grids), stratified by overlap;
//! - [`carmen_pairs`]: pairs of real SICK scans from CARMEN logs with corrected poses, far apart
//!   in time, standing in for fixed sensors;
//! - [`evaluate`] runs registration and the baseline on each pair; [`AccuracyTable`] bins the
//!   outcomes and prints the table;
//! - [`map_sites`] and [`run_map_site`]: whole sites of 8, 20 and 50 wall-mounted sensors,
//!   mapped with [`build_map`](crate::map::build_map), timed and judged per sensor.
//!
//! "Correct" and "precise" count only `matched` results; a `matched` result outside the correct
//! tolerance is a false match, the outcome the registration must avoid above all.

mod carmen_pairs;
mod map_sites;
mod sim_pairs;
mod table;

pub use carmen_pairs::{carmen_pairs, CarmenLog, CARMEN_LOGS};
pub use map_sites::{
    map_sites, map_sites_markdown, run_map_site, MapSite, MapSiteOutcome, MapSiteParams,
    PLACED_TOL_DEG, PLACED_TOL_M,
};
pub use sim_pairs::{real_map_worlds, sim_pairs, SimPairParams};
pub use table::{AccuracyTable, Band, Tolerances};

use crate::geometry::Pose2;
use crate::register::{
    consistency_at, prepare, refine, register, register_near, RefineParams, Region, RegisterParams,
    Status,
};
use crate::scan::{Mount, Scan};
use rand::SeedableRng;

/// One pair of scans with the truth.
#[derive(Debug, Clone)]
pub struct EvalPair {
    /// Where the pair comes from (world or log name).
    pub source: String,
    /// Scan of sensor A (the target).
    pub a: Scan,
    /// Scan of sensor B (the source).
    pub b: Scan,
    /// How A and B are mounted (level for real logs).
    pub mounts: (Mount, Mount),
    /// B's true pose in A's frame.
    pub a_from_b: Pose2,
    /// The true overlap: the mean over both scans of the share of returns the other sensor also
    /// sees, in [0, 1].
    pub overlap: f64,
}

/// What happened to one pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Where the pair comes from.
    pub source: String,
    /// Its true overlap.
    pub overlap: f64,
    /// The registration's verdict.
    pub status: Status,
    /// Translation [m] and rotation [rad] error of the returned pose, when there is one.
    pub error: Option<(f64, f64)>,
    /// Wall time of prepare + register [ms].
    pub time_ms: f64,
    /// Translation [m] and rotation [rad] error of the ICP baseline from identity.
    pub icp_error: (f64, f64),
    /// The registration's support score (0 without a pose).
    pub score: f64,
    /// The overlap the registration's pose implies.
    pub implied_overlap: f64,
    /// The support of the truth, by the same test.
    pub truth_score: f64,
    /// The share of the worse direction's visible surface in the other's free space at the
    /// truth (the strict test's violation ratio).
    pub truth_violation: f64,
    /// True when the truth passes the test `register` asks of an answer
    /// ([`RegisterParams::accepts`]): where it fails (a scene that changed between the scans, a
    /// person in one, too little in common), a method that rejects poses contradicting free
    /// space cannot find it.
    pub truth_consistent: bool,
    /// Why the result is not `matched`.
    pub doubt: Option<crate::register::Doubt>,
}

/// A rough guess of pair `index`'s pose, as an installer's tape measure would give it: the truth
/// moved `error_m` in a random direction and turned `error_deg` either way (drawn from `seed`
/// and `index`), searched within `radius_m` and `turn_deg` of it.
pub fn guessed_region(
    pair: &EvalPair,
    index: usize,
    seed: u64,
    (error_m, error_deg): (f64, f64),
    (radius_m, turn_deg): (f64, f64),
) -> Region {
    let mut rng =
        rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (index as u64).wrapping_mul(GUESS_SEED_MIX));
    Region {
        around: crate::map::displaced(&pair.a_from_b, (error_m, error_deg), &mut rng),
        radius_m,
        turn_deg,
    }
}

/// Spreads pair indices over the seed space (an odd 64-bit constant, the golden ratio's).
const GUESS_SEED_MIX: u64 = 0x9e37_79b9_7f4a_7c15;

/// Refinement settings of the baseline: ICP from identity with a wide correspondence gate, as a
/// user would run it with no initial guess.
pub fn baseline_icp_params() -> RefineParams {
    RefineParams {
        max_iterations: 60,
        initial_gate_m: 2.0,
        final_gate_m: 0.12,
        ..RefineParams::default()
    }
}

/// Registers one pair (within `near` when given: [`register_near`]) and runs the baseline.
pub fn evaluate(pair: &EvalPair, params: &RegisterParams, near: Option<&Region>) -> Outcome {
    let started = std::time::Instant::now();
    let pa = prepare(&pair.a, &pair.mounts.0, params);
    let pb = prepare(&pair.b, &pair.mounts.1, params);
    let result = match near {
        Some(region) => register_near(&pa, &pb, params, region),
        None => register(&pa, &pb, params),
    };
    let time_ms = started.elapsed().as_secs_f64() * 1e3;
    let (status, error, score, implied_overlap, doubt) = match result {
        Ok(r) => (
            r.status,
            r.a_from_b.map(|p| p.distance_to(&pair.a_from_b)),
            r.score,
            r.overlap,
            r.doubt,
        ),
        Err(_) => (Status::NoMatch, None, 0.0, 0.0, None),
    };
    let truth = consistency_at(&pa, &pb, &pair.a_from_b, params);
    let icp = refine(&pa, &pb, &Pose2::IDENTITY, &baseline_icp_params());
    Outcome {
        source: pair.source.clone(),
        overlap: pair.overlap,
        status,
        error,
        time_ms,
        icp_error: icp.a_from_b.distance_to(&pair.a_from_b),
        score,
        implied_overlap,
        truth_score: truth.support(),
        truth_violation: truth.violation_ratio(),
        truth_consistent: params.accepts_answer(&truth),
        doubt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;
    use crate::sim::{simulate_scan, SensorModel, WorldKind};

    /// The room's west and east sensors, B's scan taken with `moved_in` standing in the room
    /// (a cabinet A never saw), and its outcome.
    fn room_pair_outcome(moved_in: Option<(Point, Point)>) -> Outcome {
        let scenario = WorldKind::Room.scenario();
        let (world_from_a, world_from_b) = (scenario.sensors[0].1, scenario.sensors[2].1);
        let mut changed = scenario.world.clone();
        if let Some((min, max)) = moved_in {
            changed.add_rectangle(min, max);
        }
        let model = SensorModel::utm30lx();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let pair = EvalPair {
            source: "room".into(),
            a: simulate_scan(&scenario.world, &world_from_a, &model, &[], &mut rng),
            b: simulate_scan(&changed, &world_from_b, &model, &[], &mut rng),
            mounts: (Mount::LEVEL, Mount::LEVEL),
            a_from_b: world_from_a.inverse() * world_from_b,
            overlap: 0.5,
        };
        evaluate(&pair, &RegisterParams::default(), None)
    }

    #[test]
    fn the_truth_fails_the_free_space_test_where_the_scene_changed_between_the_scans() {
        let same = room_pair_outcome(None);
        assert!(same.truth_consistent, "{same:?}");
        assert!(same.truth_violation < 0.01, "{same:?}");
        let cabinet = Some((Point::new(4.0, 2.5), Point::new(6.0, 4.5)));
        let changed = room_pair_outcome(cabinet);
        let max = RegisterParams::default().consistency.max_violation_ratio;
        assert!(!changed.truth_consistent, "{changed:?}");
        assert!(changed.truth_violation > max, "{changed:?}");
        // Not for want of overlap: most of both scans still agrees at the truth.
        assert!(changed.truth_score > 0.5, "{changed:?}");
    }

    #[test]
    fn a_guess_is_exactly_as_far_off_as_asked_and_the_same_each_time() {
        let pair = EvalPair {
            source: "test".into(),
            a: Scan::uniform(0.0, 0.01, vec![1.0; 3], 0.1, 30.0).unwrap(),
            b: Scan::uniform(0.0, 0.01, vec![1.0; 3], 0.1, 30.0).unwrap(),
            mounts: (Mount::LEVEL, Mount::LEVEL),
            a_from_b: Pose2::new(2.0, -1.0, 0.5),
            overlap: 0.4,
        };
        let mut directions = Vec::new();
        for index in 0..20 {
            let g = guessed_region(&pair, index, 1, (0.5, 10.0), (1.0, 15.0));
            assert_eq!(g, guessed_region(&pair, index, 1, (0.5, 10.0), (1.0, 15.0)));
            let (dt, dr) = g.around.distance_to(&pair.a_from_b);
            assert!((dt - 0.5).abs() < 1e-12 && (dr.to_degrees() - 10.0).abs() < 1e-9);
            assert!(g.contains(&pair.a_from_b));
            assert_eq!((g.radius_m, g.turn_deg), (1.0, 15.0));
            directions.push((g.around.y - pair.a_from_b.y).atan2(g.around.x - pair.a_from_b.x));
        }
        // Different pairs, different directions.
        directions.sort_by(f64::total_cmp);
        directions.dedup();
        assert_eq!(directions.len(), 20);
    }
}
