//! Simulate-and-recover tests of `register`, with fixed seeds.

use lidarmap::geometry::Pose2;
use lidarmap::register::{
    prepare, register, Doubt, PreparedScan, RegisterParams, Registration, Status,
};
use lidarmap::scan::{Mount, Scan};
use lidarmap::sim::{simulate_scan, SensorModel, World, WorldKind};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A simulated pair must come back within this [m] …
const POSITION_TOL_M: f64 = 0.02;
/// … and this [deg].
const HEADING_TOL_DEG: f64 = 0.5;
/// Two runs that should reach the same optimum by different paths agree within this [m] …
const CONVERGENCE_M: f64 = 0.005;
/// … and this [deg].
const CONVERGENCE_DEG: f64 = 0.05;

fn scan(world: &World, world_from_sensor: &Pose2, seed: u64) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate_scan(
        world,
        world_from_sensor,
        &SensorModel::utm30lx(),
        &[],
        &mut rng,
    )
}

fn run(a: &Scan, b: &Scan) -> Registration {
    run_with(a, b, &RegisterParams::default())
}

/// Two level scans prepared and registered with `params`.
fn run_with(a: &Scan, b: &Scan, params: &RegisterParams) -> Registration {
    let pa: PreparedScan = prepare(a, &Mount::LEVEL, params);
    let pb = prepare(b, &Mount::LEVEL, params);
    register(&pa, &pb, params).expect("valid parameters")
}

fn assert_recovers(kind: WorldKind, i: usize, j: usize, seed: u64) {
    let scenario = kind.scenario();
    let (_, world_from_a) = scenario.sensors[i].clone();
    let (_, world_from_b) = scenario.sensors[j].clone();
    let a = scan(&scenario.world, &world_from_a, seed);
    let b = scan(&scenario.world, &world_from_b, seed + 1);
    let result = run(&a, &b);
    let truth = world_from_a.inverse() * world_from_b;
    assert_eq!(
        result.status,
        Status::Matched,
        "{kind:?} {i}→{j}: {result:?}"
    );
    let (dt, dr) = result.a_from_b.unwrap().distance_to(&truth);
    assert!(
        dt < POSITION_TOL_M && dr.to_degrees() < HEADING_TOL_DEG,
        "{kind:?} {i}→{j}: off by {dt:.3} m, {:.2}°: {result:?}",
        dr.to_degrees()
    );
}

#[test]
fn room_pairs_recover_within_two_centimetres() {
    assert_recovers(WorldKind::Room, 0, 1, 11);
    assert_recovers(WorldKind::Room, 1, 2, 13);
    assert_recovers(WorldKind::Room, 0, 2, 17);
}

#[test]
fn office_and_l_corridor_pairs_recover() {
    assert_recovers(WorldKind::Office, 0, 1, 21);
    assert_recovers(WorldKind::Office, 2, 3, 23);
    assert_recovers(WorldKind::LCorridor, 0, 1, 31);
}

#[test]
fn floor_neighbours_recover() {
    assert_recovers(WorldKind::Floor, 0, 1, 41);
    assert_recovers(WorldKind::Floor, 5, 4, 43);
}

/// Issue #2: a long periodic corridor must never give a confident wrong pose.
#[test]
fn symmetric_corridor_is_never_confidently_wrong() {
    let scenario = WorldKind::SymmetricCorridor.scenario();
    for (i, j) in [(0, 1), (1, 2), (0, 2)] {
        let (_, wa) = scenario.sensors[i].clone();
        let (_, wb) = scenario.sensors[j].clone();
        let result = run(
            &scan(&scenario.world, &wa, 50 + i as u64),
            &scan(&scenario.world, &wb, 60 + j as u64),
        );
        if result.status == Status::Matched {
            let (dt, dr) = result.a_from_b.unwrap().distance_to(&(wa.inverse() * wb));
            assert!(
                dt < 0.3 && dr.to_degrees() < 3.0,
                "{i}→{j}: confident and wrong: {result:?}"
            );
        }
    }
}

/// Two scans of different worlds share nothing: never `matched`.
#[test]
fn scans_of_different_worlds_do_not_match() {
    let room = WorldKind::Room.scenario();
    let corridor = WorldKind::LCorridor.scenario();
    let a = scan(&room.world, &room.sensors[0].1, 70);
    let b = scan(&corridor.world, &corridor.sensors[0].1, 71);
    let result = run(&a, &b);
    assert_ne!(result.status, Status::Matched, "{result:?}");
}

/// Turning B's frame by δ (every bearing + δ) turns the answer: a_from_b' = a_from_b · R(−δ), up
/// to the refinement's convergence (the hypotheses, hence the path to the optimum, differ).
#[test]
fn turning_b_turns_the_answer() {
    let scenario = WorldKind::Room.scenario();
    let (wa, wb) = (scenario.sensors[0].1, scenario.sensors[1].1);
    let (a, b) = (
        scan(&scenario.world, &wa, 80),
        scan(&scenario.world, &wb, 81),
    );
    let base = run(&a, &b).a_from_b.expect("a pose");
    for delta_deg in [-120.0f64, 35.0, 170.0] {
        let delta = delta_deg.to_radians();
        let turned = run(&a, &b.rotated(delta)).a_from_b.expect("a pose");
        let expected = base * Pose2::new(0.0, 0.0, -delta);
        let (dt, dr) = turned.distance_to(&expected);
        assert!(
            dt < CONVERGENCE_M && dr < CONVERGENCE_DEG.to_radians(),
            "δ = {delta_deg}°: {turned:?} vs {expected:?}"
        );
    }
}

/// Moving sensor B by a rigid motion T moves the answer by T: a_from_b' = a_from_b · T.
#[test]
fn moving_b_moves_the_answer() {
    let scenario = WorldKind::Office.scenario();
    let (wa, wb) = (scenario.sensors[0].1, scenario.sensors[1].1);
    let a = scan(&scenario.world, &wa, 90);
    for (k, motion) in [Pose2::new(0.3, -0.2, 0.1), Pose2::new(0.6, 0.4, -0.3)]
        .iter()
        .enumerate()
    {
        let moved = wb * *motion;
        let result = run(&a, &scan(&scenario.world, &moved, 91 + k as u64));
        assert_eq!(result.status, Status::Matched, "{result:?}");
        let (dt, dr) = result
            .a_from_b
            .unwrap()
            .distance_to(&(wa.inverse() * moved));
        assert!(
            dt < POSITION_TOL_M && dr.to_degrees() < HEADING_TOL_DEG,
            "{k}: {result:?}"
        );
    }
}

/// register(A, B) ≈ inverse(register(B, A)), over random sensor pairs of the bundled worlds.
#[test]
fn swapping_the_scans_inverts_the_pose() {
    let mut runner = TestRunner::new_with_rng(
        Config {
            cases: 12,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    );
    let kinds = [WorldKind::Room, WorldKind::Office, WorldKind::Floor];
    runner
        .run(
            &(0usize..3, 0usize..8, 0usize..8, 0u64..1000),
            |(k, i, j, seed)| {
                let scenario = kinds[k].scenario();
                let n = scenario.sensors.len();
                let (i, j) = (i % n, j % n);
                prop_assume!(i != j);
                let a = scan(&scenario.world, &scenario.sensors[i].1, seed);
                let b = scan(&scenario.world, &scenario.sensors[j].1, seed + 1);
                let ab = run(&a, &b);
                let ba = run(&b, &a);
                if ab.status == Status::Matched && ba.status == Status::Matched {
                    let (dt, dr) = ab
                        .a_from_b
                        .unwrap()
                        .distance_to(&ba.a_from_b.unwrap().inverse());
                    prop_assert!(
                        dt < CONVERGENCE_M && dr < CONVERGENCE_DEG.to_radians(),
                        "{ab:?} vs {ba:?}"
                    );
                }
                Ok(())
            },
        )
        .unwrap();
}

/// Twenty scans of each of two office sensors with five people walking about (a new crowd each
/// scan), fused by the per-beam median: the fused scans keep the walls and lose the people, and
/// the pair registers as the clean pair does.
#[test]
fn fused_scans_with_walking_people_recover_the_pose() {
    use lidarmap::scan::fuse_median;
    use lidarmap::sim::People;
    let scenario = WorldKind::Office.scenario();
    let model = SensorModel::utm30lx();
    let people = People::new(5, 0.2);
    let mut rng = ChaCha8Rng::seed_from_u64(51);
    let fused: Vec<Scan> = [0, 1]
        .iter()
        .map(|&i| {
            let pose = scenario.sensors[i].1;
            let clean = simulate_scan(&scenario.world, &pose, &model.noiseless(), &[], &mut rng);
            let recorded: Vec<Scan> = (0..20)
                .map(|_| {
                    let crowd = people.sample(&scenario.world, &mut rng);
                    simulate_scan(&scenario.world, &pose, &model, &crowd, &mut rng)
                })
                .collect();
            // A single scan has people in it: beams well short of the wall.
            let short = |s: &Scan| {
                (0..s.len())
                    .filter(|&k| matches!((s.range(k), clean.range(k)), (Some(r), Some(c)) if r < c - 0.1))
                    .count()
            };
            let (scan, report) = fuse_median(&recorded).unwrap();
            assert!(short(&recorded[0]) > 20, "sensor {i}: too few people in a scan");
            assert!(short(&scan) <= 2, "sensor {i}: {} beams on people after fusion", short(&scan));
            assert_eq!(report.scans, 20);
            assert!(report.valid_beams > scan.len() * 9 / 10, "{report:?}");
            scan
        })
        .collect();
    let result = run(&fused[0], &fused[1]);
    let truth = scenario.sensors[0].1.inverse() * scenario.sensors[1].1;
    assert_eq!(result.status, Status::Matched, "{result:?}");
    let (dt, dr) = result.a_from_b.unwrap().distance_to(&truth);
    assert!(
        dt < POSITION_TOL_M && dr.to_degrees() < HEADING_TOL_DEG,
        "off by {dt:.3} m, {:.2}°",
        dr.to_degrees()
    );
}

#[test]
fn the_slide_search_and_the_evidence_scan_find_the_truth_a_corridor_pulled_the_refinement_from() {
    // Sensors 4 and 23 of the simulated 50-sensor site in the real yujin-office map (the map
    // bench's, seed 1): without the searches along the answer's weak axis the refinement settles
    // 0.27 m along their corridor; the slide search alone ends 0.29 m along, the evidence scan
    // alone 0.23 m; the scan from where the slide ends finds the truth. (Since the refinement's
    // face test of the eleventh session no pair of the map bench's sites needs the slide search
    // alone: sensors 4 and 5 of the 20-sensor site, 0.21 m along without it, did until then.)
    use lidarmap::eval::{map_sites, MapSiteParams};
    let Some(data) = crate::data_dir() else {
        return;
    };
    let p = MapSiteParams {
        worlds: vec!["yujin-office".into()],
        sizes: vec![50],
        ..MapSiteParams::default()
    };
    let Some(site) = map_sites(Some(&data), &p).into_iter().next() else {
        eprintln!("skipped: no yujin-office map in {}", data.display());
        return;
    };
    let sim = &site.sim;
    // With the 32 refined candidates of the thirteenth session the pair comes out `ambiguous`;
    // with 16, as when the searches were built, it is `matched`, and what the searches do
    // shows.
    let mut params = RegisterParams::default();
    params.decision.refined = 16;
    let scan = |i: usize| prepare(&sim.scans[i], &sim.site.sensors[i].mount(), &params);
    let (a, b) = (scan(4), scan(23));
    let truth = sim.world_from_sensor[4].inverse() * sim.world_from_sensor[23];
    let error = |params: &RegisterParams| {
        let r = register(&a, &b, params).unwrap();
        assert_eq!(r.status, Status::Matched);
        r.a_from_b.unwrap().distance_to(&truth).0
    };
    let mut slide_only = params.clone();
    slide_only.decision.scan_reach_m = 0.0;
    let mut without = slide_only.clone();
    without.decision.slide_steps = 0;
    let mut scan_only = params.clone();
    scan_only.decision.slide_steps = 0;
    let pulled = error(&without);
    assert!(pulled > 0.15, "{pulled}");
    let slid = error(&slide_only);
    assert!(slid > 0.15, "{slid}");
    let scanned = error(&scan_only);
    assert!(scanned > 0.15, "{scanned}");
    let found = error(&params);
    assert!(found < POSITION_TOL_M, "{found}");
}

/// Scans `i` and `j` of a CARMEN log under the shared data, registered with `params`, and the
/// truth from the log's corrected poses; `None` (skipped) without the data.
fn carmen_pair(
    log: &str,
    i: usize,
    j: usize,
    params: &RegisterParams,
) -> Option<(Registration, Pose2)> {
    let path = super::data_dir()?.join(log);
    let scans = lidarmap::io::read_carmen(&path, &lidarmap::io::ReadOptions::default())
        .expect("the log reads");
    let (a, b) = (&scans[i], &scans[j]);
    let found = run_with(&a.scan, &b.scan, params);
    Some((found, a.world_from_laser.inverse() * b.world_from_laser))
}

/// A real pair registered with the defaults and again with `change` made to them: (with the
/// defaults, with the change, the truth); `None` without the shared data.
fn carmen_pair_and_variant(
    log: &str,
    i: usize,
    j: usize,
    change: impl FnOnce(&mut RegisterParams),
) -> Option<(Registration, Registration, Pose2)> {
    let defaults = RegisterParams::default();
    let (found, truth) = carmen_pair(log, i, j, &defaults)?;
    let mut changed = defaults;
    change(&mut changed);
    let (variant, _) = carmen_pair(log, i, j, &changed)?;
    Some((found, variant, truth))
}

/// Asserts a match within the corrected poses' few centimetres (10 cm, 1°).
fn assert_matched_near(found: &Registration, truth: &Pose2) {
    assert_eq!(found.status, Status::Matched, "{found:?}");
    let (dt, dr) = found.a_from_b.unwrap().distance_to(truth);
    assert!(
        dt < 0.1 && dr.to_degrees() < 1.0,
        "off by {dt:.3} m, {:.2}°",
        dr.to_degrees()
    );
}

/// A real pair the point-pair family alone finds: scans 77 and 9 of the Örebro log (the
/// `bench carmen` pair at 55 % overlap; shared data, skipped without it). The two scans share a
/// corridor's walls, split into segments at different places, and no line pair or edge point
/// votes for the truth; point pairs do.
#[test]
fn a_real_corridor_pair_only_point_pairs_find_is_found() {
    const LOG: &str = "carmen-orebro/orebro-corrected.log.gz";
    let no_scan = |p: &mut RegisterParams| p.decision.rival_reach_m = 0.0;
    let Some((found, without_scan, truth)) = carmen_pair_and_variant(LOG, 77, 9, no_scan) else {
        return;
    };
    // With every default the answer is the truth, but `ambiguous`: the rival scan finds the
    // pose 0.75 m along the corridor explaining 92 % as much, contradicting nothing. Off here,
    // to test the point pairs alone.
    assert_eq!(found.status, Status::Ambiguous, "{found:?}");
    let (dt, _) = found.a_from_b.unwrap().distance_to(&truth);
    assert!(dt < 0.1, "{dt:.3} m off");
    // Without the rival scan the point pairs' pose is the answer, 7 cm from the reference; the
    // corridor pins it only to 8 cm along (its covariance), so it is `ambiguous` as
    // undetermined. (Until the refinement's face test of the eleventh session the covariance
    // said 5 cm, and the answer was `matched`.)
    assert_eq!(
        without_scan.doubt,
        Some(Doubt::Undetermined),
        "{without_scan:?}"
    );
    let (dt, dr) = without_scan.a_from_b.unwrap().distance_to(&truth);
    assert!(dt < 0.1 && dr.to_degrees() < 1.0, "off by {dt:.3} m");
    let mut without = RegisterParams::default();
    no_scan(&mut without);
    without.decision.full_rotation_point_peaks = 0;
    // Without them the corridor search (sixteenth session) finds it too, from the line pairs'
    // poses across the corridor; off as well, to test the point pairs alone.
    let (along, _) = carmen_pair(LOG, 77, 9, &without).unwrap();
    assert_eq!(along.status, Status::Ambiguous, "{along:?}");
    let (dt, dr) = along.a_from_b.unwrap().distance_to(&truth);
    assert!(
        dt < 0.1 && dr.to_degrees() < 1.0,
        "off by {dt:.3} m, {:.2}°",
        dr.to_degrees()
    );
    without.decision.corridor_reach_m = 0.0;
    let (missed, _) = carmen_pair(LOG, 77, 9, &without).unwrap();
    assert_eq!(missed.status, Status::NoMatch, "{missed:?}");
}

/// Scans 155 and 467 of the Intel lab log (`bench carmen` #6, 36 % overlap: shared clutter more
/// than walls): the point pairs find it at the 12 strongest rotations, not at the 8 strongest.
#[test]
fn a_real_cluttered_pair_needs_the_point_pairs_at_twelve_rotations() {
    let fewer = |p: &mut RegisterParams| p.decision.point_rotations = 8;
    let Some((found, missed, truth)) =
        carmen_pair_and_variant("carmen-intel/intel-corrected.log.gz", 155, 467, fewer)
    else {
        return;
    };
    assert_matched_near(&found, &truth);
    assert_ne!(missed.status, Status::Matched, "{missed:?}");
}

/// Scans 3 and 59 of the Edmonton log (`bench carmen` #274, 34 % overlap): a hall's two long
/// parallel walls with a few small bumps. The refinement's covariance calls the pose pinned,
/// and without the rival scan a pose 1.1 m along the walls from the corrected one is
/// `matched`; the scan finds a pose 0.5 m along that explains 87 % as much and contradicts
/// nothing, and the answer is `ambiguous`.
#[test]
fn a_real_hall_pair_pinned_only_by_small_bumps_is_ambiguous() {
    let no_scan = |p: &mut RegisterParams| p.decision.rival_reach_m = 0.0;
    let Some((found, plain, truth)) =
        carmen_pair_and_variant("carmen-edmonton/edmonton-corrected.log.gz", 3, 59, no_scan)
    else {
        return;
    };
    assert_eq!(found.status, Status::Ambiguous, "{found:?}");
    assert_eq!(found.doubt, Some(Doubt::Rival));
    let answer = found.a_from_b.unwrap();
    let rival = found.alternatives[0].a_from_b;
    assert_eq!(
        rival.theta, answer.theta,
        "the rival is at the answer's heading"
    );
    assert_eq!(plain.status, Status::Matched, "{plain:?}");
    let (dt, _) = plain.a_from_b.unwrap().distance_to(&truth);
    assert!(dt > 0.3, "a wrong match without the scan: {dt:.3} m off");
}

#[test]
fn the_slide_search_also_runs_across_a_position_as_certain_every_way() {
    // A fused pair of the Yujin R&D office at 15 % overlap (tests/data/yujin-office-fused).
    // The refinement settles 0.33 m from the truth with a position about as certain along
    // every direction (1σ 3.4 and 3.0 mm), its major axis at 63° from the way to the truth.
    let dir = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/yujin-office-fused"
    ));
    let read = |name: &str| {
        lidarmap::io::read_scan(&dir.join(name), &lidarmap::io::ReadOptions::default()).unwrap()
    };
    let (a, b) = (read("a.csv"), read("b.csv"));
    // B's true pose in A's frame, as the first comment line of a.csv gives it.
    let truth = Pose2::new(
        0.509188621754177,
        -7.616648801533432,
        32.612168064308655f64.to_radians(),
    );
    let found = run(&a, &b);
    assert_eq!(found.status, Status::Matched, "{found:?}");
    let (dt, dr) = found.a_from_b.unwrap().distance_to(&truth);
    assert!(dt < 0.05 && dr.to_degrees() < 0.5, "{dt} m, {dr} rad");
    let mut along_only = RegisterParams::default();
    along_only.decision.slide_across_anisotropy = 1.0;
    let off = run_with(&a, &b, &along_only);
    let (dt, _) = off.a_from_b.unwrap().distance_to(&truth);
    assert!(dt > 0.3, "{off:?}");
}
