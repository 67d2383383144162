//! Integration tests: the pose graph. Hand-computed chains and triangles, the χ² of two-edge
//! cycles by hand, a wrong edge found in a dense random graph, least squares on a noisy ring,
//! disconnected graphs and malformed input.

use lidarmap::geometry::Pose2;
use lidarmap::map::pose_graph::{
    check_cycles, components, initial_poses, max_confidence_spanning_forest, optimize, CycleParams,
    Edge, EdgeDefect, EdgeUse, OptimizeParams, PoseGraphError, UncertainPose,
};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Seed of every randomised test.
const SEED: u64 = 20240611;
/// Exact-arithmetic tolerance [m, rad or -].
const EPS: f64 = 1e-9;
/// Declared edge std of the hand-built graphs [m] …
const SIGMA_M: f64 = 0.05;
/// … and [deg] (both above the default floors, so the floors do not touch them).
const SIGMA_DEG: f64 = 1.0;

/// diag(σ_m², σ_m², σ_θ²).
fn covariance(sigma_m: f64, sigma_deg: f64) -> Matrix3<f64> {
    let s_rad = sigma_deg.to_radians();
    Matrix3::from_diagonal(&Vector3::new(
        sigma_m.powi(2),
        sigma_m.powi(2),
        s_rad.powi(2),
    ))
}

fn edge(from: usize, to: usize, from_to: Pose2, confidence: f64) -> Edge {
    Edge {
        from,
        to,
        from_to,
        covariance: covariance(SIGMA_M, SIGMA_DEG),
        confidence,
    }
}

/// The exact edge between two poses of a world: `from_from_to = world_from_fromᵀ⁻¹·world_from_to`.
fn exact_edge(world: &[Pose2], from: usize, to: usize, confidence: f64) -> Edge {
    edge(from, to, world[from].inverse() * world[to], confidence)
}

/// `pose` with Gaussian noise on each component.
fn perturb(pose: Pose2, sigma_m: f64, sigma_deg: f64, rng: &mut ChaCha8Rng) -> Pose2 {
    let position = Normal::new(0.0, sigma_m).unwrap();
    let heading = Normal::new(0.0, sigma_deg.to_radians()).unwrap();
    Pose2::new(
        pose.x + position.sample(rng),
        pose.y + position.sample(rng),
        pose.theta + heading.sample(rng),
    )
}

fn assert_pose_eq(actual: Pose2, expected: Pose2, tol: f64, what: &str) {
    let (dt, dr) = actual.distance_to(&expected);
    assert!(dt < tol && dr < tol, "{what}: {actual:?} ≠ {expected:?}");
}

fn uses(report_uses: &[EdgeUse]) -> Vec<&'static str> {
    report_uses
        .iter()
        .map(|u| match u {
            EdgeUse::Tree => "tree",
            EdgeUse::Loop => "loop",
            EdgeUse::Dropped { .. } => "dropped",
            EdgeUse::Invalid { .. } => "invalid",
        })
        .collect()
}

/// A triangle: 0 at the origin, 1 two metres ahead turned 30°, 2 up and left turned −45°.
fn triangle_world() -> Vec<Pose2> {
    vec![
        Pose2::IDENTITY,
        Pose2::new(2.0, 0.0, 30f64.to_radians()),
        Pose2::new(1.0, 2.0, -45f64.to_radians()),
    ]
}

#[test]
fn chain_of_three_composes_by_hand() {
    // 1 is 1 m ahead of 0 turned left 90°; 2 is 1 m ahead of 1, so at (1, 1) facing +y. The
    // second edge is given backwards: 1 is 1 m behind 2.
    let edges = [
        edge(0, 1, Pose2::new(1.0, 0.0, FRAC_PI_2), 0.9),
        edge(2, 1, Pose2::new(-1.0, 0.0, 0.0), 0.8),
    ];
    let tree = max_confidence_spanning_forest(3, &edges);
    assert_eq!(tree, vec![0, 1]);
    assert_eq!(components(3, &edges, &tree), vec![0, 0, 0]);
    let world_from = initial_poses(3, &edges, &tree, 0);
    assert_pose_eq(world_from[0].unwrap(), Pose2::IDENTITY, EPS, "root");
    assert_pose_eq(
        world_from[1].unwrap(),
        Pose2::new(1.0, 0.0, FRAC_PI_2),
        EPS,
        "1",
    );
    assert_pose_eq(
        world_from[2].unwrap(),
        Pose2::new(1.0, 1.0, FRAC_PI_2),
        EPS,
        "2",
    );
    // From 2: 0 is at R(−90°)·(−1, −1) = (−1, 1), turned −90°.
    let from_2 = initial_poses(3, &edges, &tree, 2);
    assert_pose_eq(
        from_2[0].unwrap(),
        Pose2::new(-1.0, 1.0, -FRAC_PI_2),
        EPS,
        "0 from 2",
    );
    assert_pose_eq(from_2[2].unwrap(), Pose2::IDENTITY, EPS, "root 2");
}

#[test]
fn forest_prefers_confidence_and_breaks_ties_by_index() {
    let world = triangle_world();
    let edges = [
        exact_edge(&world, 0, 1, 0.5),
        exact_edge(&world, 1, 2, 0.9),
        exact_edge(&world, 0, 2, 0.5),
    ];
    // 1–2 first; then 0–1 and 0–2 tie at 0.5 and the lower index wins.
    assert_eq!(max_confidence_spanning_forest(3, &edges), vec![0, 1]);
}

#[test]
fn consistent_triangle_keeps_every_edge() {
    let world = triangle_world();
    let edges = [
        exact_edge(&world, 0, 1, 0.9),
        exact_edge(&world, 1, 2, 0.8),
        exact_edge(&world, 0, 2, 0.7),
    ];
    let report = check_cycles(3, &edges, &CycleParams::default()).unwrap();
    assert_eq!(uses(&report.edge_use), ["tree", "tree", "loop"]);
    assert_eq!(report.tree, vec![0, 1]);
    assert_eq!(report.kept, vec![0, 1, 2]);
    assert_eq!(report.cycles.len(), 1);
    assert_eq!(report.cycles[0].edges, vec![2, 1, 0]);
    assert!(report.cycles[0].chi2 < EPS && report.cycles[0].consistent);
}

#[test]
fn triangle_edge_one_metre_off_is_dropped_with_its_error() {
    let world = triangle_world();
    let mut wrong = exact_edge(&world, 0, 2, 0.7);
    wrong.from_to.x += 1.0;
    let edges = [
        exact_edge(&world, 0, 1, 0.9),
        exact_edge(&world, 1, 2, 0.8),
        wrong,
    ];
    let report = check_cycles(3, &edges, &CycleParams::default()).unwrap();
    assert_eq!(uses(&report.edge_use), ["tree", "tree", "dropped"]);
    assert_eq!(report.kept, vec![0, 1]);
    let EdgeUse::Dropped { reason } = &report.edge_use[2] else {
        unreachable!()
    };
    // At sensor 2 the two predictions differ by exactly the 1 m shift, no rotation, and so
    // does the cycle through the kept pairs.
    assert!(
        reason.starts_with("outvoted at its second sensor: 1 other pair (confidence 0.80)"),
        "{reason}"
    );
    assert!(
        reason.contains("agree on a pose 1.00 m / 0.0° from the one it gives"),
        "{reason}"
    );
    assert!(
        reason.contains("its cycle through the kept pairs is 1.00 m / 0.0° off"),
        "{reason}"
    );
    // One cycle cannot tell which edge is wrong: the least trusted one goes.
    let mut trusted = edges;
    trusted[2].confidence = 0.95;
    let report = check_cycles(3, &trusted, &CycleParams::default()).unwrap();
    assert_eq!(uses(&report.edge_use), ["tree", "dropped", "tree"]);
}

#[test]
fn two_edge_cycle_covariance_and_chi2_by_hand() {
    // 0 → 1 is (1, 0, 0), 1 → 0 is (−1 + ε, 0, 0): the cycle is off by ε along x.
    let (a, b, c) = (0.05f64.powi(2), 0.04f64.powi(2), 1f64.to_radians().powi(2));
    let sigma = Matrix3::from_diagonal(&Vector3::new(a, b, c));
    let k = 3.0;
    let eps = k * (2.0 * a).sqrt();
    let z1 = UncertainPose {
        target_from_source: Pose2::new(1.0, 0.0, 0.0),
        covariance: sigma,
    };
    let z2 = UncertainPose {
        target_from_source: Pose2::new(-1.0 + eps, 0.0, 0.0),
        covariance: sigma,
    };
    // z1's heading error swings z2's end by −(1 − ε) along y: J₁ = [I (0, −(1 − ε))ᵀ; 0 1].
    let cycle = z1.compose(&z2);
    let l = 1.0 - eps;
    let expected = Matrix3::new(
        2.0 * a,
        0.0,
        0.0,
        0.0,
        2.0 * b + l * l * c,
        -l * c,
        0.0,
        -l * c,
        2.0 * c,
    );
    assert!((cycle.covariance - expected).amax() < 1e-15, "{cycle:?}");
    assert_pose_eq(
        cycle.target_from_source,
        Pose2::new(eps, 0.0, 0.0),
        EPS,
        "cycle",
    );
    // x is uncorrelated with y, θ, so d² = ε² / 2a = k².
    assert!((cycle.chi2_from_identity().unwrap() - k * k).abs() < EPS);
    // A pure heading error of k·√(2c) with no lever arm: d² = k² too.
    let turn = |theta: f64| UncertainPose {
        target_from_source: Pose2::new(0.0, 0.0, theta),
        covariance: sigma,
    };
    let spun = turn(0.0).compose(&turn(k * (2.0 * c).sqrt()));
    assert!((spun.chi2_from_identity().unwrap() - k * k).abs() < EPS);
    // Inverting twice gives the covariance back.
    let twice = z2.inverse().inverse();
    assert!((twice.covariance - sigma).amax() < 1e-15);
}

#[test]
fn two_edge_cycle_passes_at_three_sigma_and_fails_at_five() {
    let a = SIGMA_M * SIGMA_M;
    for (k, expected) in [(3.0, ["tree", "loop"]), (5.0, ["tree", "dropped"])] {
        let eps = k * (2.0 * a).sqrt();
        let edges = [
            edge(0, 1, Pose2::new(1.0, 0.0, 0.0), 0.9),
            edge(1, 0, Pose2::new(-1.0 + eps, 0.0, 0.0), 0.5),
        ];
        let report = check_cycles(2, &edges, &CycleParams::default()).unwrap();
        assert_eq!(uses(&report.edge_use), expected, "k = {k}");
        if k == 3.0 {
            assert!((report.cycles[0].chi2 - k * k).abs() < EPS);
        } else {
            let EdgeUse::Dropped { reason } = &report.edge_use[1] else {
                unreachable!()
            };
            assert!(reason.contains("χ² = 25.0"), "{reason}");
        }
    }
}

#[test]
fn wrong_leaf_edge_is_told_from_its_neighbour_by_the_share_of_broken_cycles() {
    // Forest: 0 —w— 1 —e— 2, and 2 — 3, 2 — 4. The wrong w and the innocent e both lie on the
    // three broken cycles of the chords 0–2, 0–3, 0–4, and e is trusted less; but e also lies on
    // the consistent cycles of 1–3 and 1–4. A count of broken cycles alone cannot tell them
    // apart; the vote at sensor 1 does: its three other pairs agree on one pose and w does not.
    let world = [
        Pose2::IDENTITY,
        Pose2::new(3.0, 0.0, 0.5),
        Pose2::new(3.0, 3.0, 1.0),
        Pose2::new(6.0, 3.0, -0.5),
        Pose2::new(6.0, 0.0, 2.0),
    ];
    let mut w = exact_edge(&world, 1, 0, 0.95);
    w.from_to.x += 1.0;
    let mut edges = vec![w];
    for (from, to) in [(1, 2), (2, 3), (2, 4)] {
        edges.push(exact_edge(&world, from, to, 0.9));
    }
    for (from, to) in [(0, 2), (0, 3), (0, 4), (1, 3), (1, 4)] {
        edges.push(exact_edge(&world, from, to, 0.5));
    }
    let report = check_cycles(5, &edges, &CycleParams::default()).unwrap();
    let EdgeUse::Dropped { reason } = &report.edge_use[0] else {
        panic!("{:?}", report.edge_use)
    };
    assert!(
        reason.starts_with("outvoted at its first sensor: 3 other pairs (confidence 1.90)"),
        "{reason}"
    );
    assert_eq!(report.kept, (1..edges.len()).collect::<Vec<_>>());
    // The vote left nothing for the cycle rounds to drop or take back.
    assert_eq!((report.rounds, report.readmitted.len()), (1, 0));
}

/// A dense random graph: `n` sensors in a 20 m square, every pair measured with noise half the
/// declared std (the floors), as honest registrations are.
fn random_graph(n: usize, rng: &mut ChaCha8Rng) -> (Vec<Pose2>, Vec<Edge>) {
    let world: Vec<Pose2> = (0..n)
        .map(|_| {
            Pose2::new(
                rng.random_range(0.0..20.0),
                rng.random_range(0.0..20.0),
                rng.random_range(-PI..PI),
            )
        })
        .collect();
    let mut edges = Vec::new();
    for from in 0..n {
        for to in from + 1..n {
            let mut e = exact_edge(&world, from, to, rng.random_range(0.3..0.9));
            e.from_to = perturb(e.from_to, 0.01, 0.15, rng);
            e.covariance = covariance(0.02, 0.3);
            edges.push(e);
        }
    }
    (world, edges)
}

#[test]
fn wrong_edge_in_dense_random_graph_is_the_one_dropped() {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    for round in 0..6 {
        let (_, mut edges) = random_graph(20, &mut rng);
        let wrong = rng.random_range(0..edges.len());
        edges[wrong].from_to = edges[wrong].from_to * Pose2::new(0.8, 0.0, 10f64.to_radians());
        // Most trusted (so in the first forest) or least trusted (a chord).
        edges[wrong].confidence = if round % 2 == 0 { 1.0 } else { 0.0 };
        let report = check_cycles(20, &edges, &CycleParams::default()).unwrap();
        let dropped: Vec<usize> = (0..edges.len())
            .filter(|&k| matches!(report.edge_use[k], EdgeUse::Dropped { .. }))
            .collect();
        assert_eq!(
            dropped,
            vec![wrong],
            "round {round}: {:?}",
            report.edge_use[wrong]
        );
        assert_eq!(report.tree.len(), 19);
        assert_eq!(report.kept.len(), edges.len() - 1);
        assert!(report.cycles.iter().all(|c| c.consistent));
    }
}

#[test]
fn several_trusted_wrong_edges_are_all_dropped_and_only_they() {
    // Ten wrong edges, all most trusted so the first forest holds them: a greedy count of broken
    // cycles drops innocent edges on the way (the second chance used to take those back); the
    // vote at each sensor sets exactly the wrong ones aside.
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 1);
    let (_, mut edges) = random_graph(20, &mut rng);
    let mut wrong: Vec<usize> = (0..10).map(|_| rng.random_range(0..edges.len())).collect();
    wrong.sort_unstable();
    wrong.dedup();
    for &k in &wrong {
        edges[k].from_to = edges[k].from_to * Pose2::new(0.5, -0.3, 6f64.to_radians());
        edges[k].confidence = 1.0;
    }
    let report = check_cycles(20, &edges, &CycleParams::default()).unwrap();
    let dropped: Vec<usize> = (0..edges.len())
        .filter(|&k| matches!(report.edge_use[k], EdgeUse::Dropped { .. }))
        .collect();
    assert_eq!(dropped, wrong, "readmitted {:?}", report.readmitted);
    for &k in &wrong {
        let EdgeUse::Dropped { reason } = &report.edge_use[k] else {
            unreachable!()
        };
        assert!(reason.starts_with("outvoted at its"), "{k}: {reason}");
    }
    assert_eq!((report.rounds, report.readmitted.len()), (1, 0));
    assert!(report.cycles.iter().all(|c| c.consistent));
}

#[test]
fn scattered_wrong_edges_that_outweigh_the_right_ones_in_sum_lose_the_vote() {
    // Issue #3, as seen on the simulated 50-sensor floor: sensor 0 (a small alcove) has six
    // right pairs and fifteen wrong ones. The wrong ones are weaker each but heavier in sum
    // (15 × 0.25 > 6 × 0.45), and they come in five clusters of three that agree with each
    // other (three sensors that see the same corner fit the alcove the same wrong way). Every
    // cycle through a cluster and a right pair breaks; counting broken cycles blamed the right
    // pairs and misplaced everything around sensor 0.
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 2);
    let (world, mut edges) = random_graph(22, &mut rng);
    // Keep the pairs among the other sensors only where they are near each other (a floor, not
    // a clique), and rebuild sensor 0's pairs from scratch.
    edges.retain(|e| {
        e.from != 0 && (world[e.from].translation() - world[e.to].translation()).norm() < 12.0
    });
    let mut right = Vec::new();
    for to in 1..=6 {
        let mut e = exact_edge(&world, 0, to, 0.45);
        e.from_to = perturb(e.from_to, 0.01, 0.15, &mut rng);
        e.covariance = covariance(0.02, 0.3);
        right.push(edges.len());
        edges.push(e);
    }
    let mut wrong = Vec::new();
    for cluster in 0..5 {
        // Where this cluster puts sensor 0: metres away and turned by a right angle or two.
        let turn = if cluster % 2 == 0 { 90.0 } else { 180.0 };
        let misplaced = world[0]
            * Pose2::new(
                4.0 + 2.0 * cluster as f64,
                -3.0 + cluster as f64,
                f64::to_radians(turn),
            );
        for j in 0..3 {
            let to = 7 + 3 * cluster + j;
            let mut e = edge(0, to, misplaced.inverse() * world[to], 0.25);
            e.from_to = perturb(e.from_to, 0.01, 0.15, &mut rng);
            e.covariance = covariance(0.02, 0.3);
            wrong.push(edges.len());
            edges.push(e);
        }
    }
    let report = check_cycles(22, &edges, &CycleParams::default()).unwrap();
    let dropped: Vec<usize> = (0..edges.len())
        .filter(|&k| matches!(report.edge_use[k], EdgeUse::Dropped { .. }))
        .collect();
    assert_eq!(dropped, wrong, "{:?}", &report.edge_use[right[0]..]);
    assert!(right.iter().all(|k| report.kept.contains(k)));
    // And so the first guess along the forest puts sensor 0 where it is.
    let poses = initial_poses(22, &edges, &report.tree, 1);
    let world_from_1 = world[1];
    let guess = world_from_1 * poses[0].unwrap();
    assert_pose_eq(guess, world[0], 0.1, "sensor 0");
}

#[test]
fn each_component_votes_on_its_own() {
    // Two separate rooms of six sensors, every pair in each measured, one wrong pair in each:
    // the vote runs per component, from its own best seed.
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 3);
    let (_, first) = random_graph(6, &mut rng);
    let (_, second) = random_graph(6, &mut rng);
    let mut edges = first;
    let offset = edges.len();
    edges.extend(second.into_iter().map(|e| Edge {
        from: e.from + 6,
        to: e.to + 6,
        ..e
    }));
    let wrong = [2, offset + 7];
    for &k in &wrong {
        edges[k].from_to = edges[k].from_to * Pose2::new(1.5, 0.5, 30f64.to_radians());
    }
    let report = check_cycles(12, &edges, &CycleParams::default()).unwrap();
    let dropped: Vec<usize> = (0..edges.len())
        .filter(|&k| matches!(report.edge_use[k], EdgeUse::Dropped { .. }))
        .collect();
    assert_eq!(dropped, wrong, "{:?}", report.edge_use);
    // Dropped by each component's own vote, not left to the cycle rounds.
    for &k in &wrong {
        let EdgeUse::Dropped { reason } = &report.edge_use[k] else {
            unreachable!()
        };
        assert!(reason.starts_with("outvoted at its"), "{k}: {reason}");
    }
    assert_eq!(report.tree.len(), 10);
    assert_eq!(report.components, [vec![0; 6], vec![1; 6]].concat());
}

/// Eight poses on a circle of radius 5 m, each facing along it.
fn ring_world() -> Vec<Pose2> {
    (0..8)
        .map(|i| {
            let phi = TAU * i as f64 / 8.0;
            Pose2::new(5.0 * phi.cos(), 5.0 * phi.sin(), phi + FRAC_PI_2)
        })
        .collect()
}

/// Each ring pose to its next and next-but-one neighbour, 16 edges with random confidences.
fn ring_edges(world: &[Pose2], sigma_m: f64, sigma_deg: f64, rng: &mut ChaCha8Rng) -> Vec<Edge> {
    let n = world.len();
    let mut edges = Vec::new();
    for from in 0..n {
        for hop in [1, 2] {
            let mut e = exact_edge(world, from, (from + hop) % n, rng.random_range(0.5..1.0));
            if sigma_m > 0.0 {
                e.from_to = perturb(e.from_to, sigma_m, sigma_deg, rng);
            }
            edges.push(e);
        }
    }
    edges
}

/// Σ‖t − t_true‖² over the nodes, the truth re-expressed in node 0's frame.
fn squared_position_error(world_from: &[Option<Pose2>], world: &[Pose2]) -> f64 {
    let root_from_world = world[0].inverse();
    world_from
        .iter()
        .zip(world)
        .map(|(estimate, truth)| {
            let truth = root_from_world * *truth;
            (estimate.unwrap().translation() - truth.translation()).norm_squared()
        })
        .sum()
}

#[test]
fn ring_optimisation_beats_tree_composition() {
    /// Noisy rings averaged, so the comparison does not hinge on one draw.
    const TRIALS: usize = 10;
    let world = ring_world();
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let (mut tree_sq, mut optimized_sq) = (0.0, 0.0);
    for _ in 0..TRIALS {
        let edges = ring_edges(&world, SIGMA_M, SIGMA_DEG, &mut rng);
        let tree = max_confidence_spanning_forest(8, &edges);
        let initial = initial_poses(8, &edges, &tree, 0);
        let all: Vec<usize> = (0..edges.len()).collect();
        let result = optimize(8, &edges, &all, &initial, 0, &OptimizeParams::default()).unwrap();
        assert!(result.converged && result.final_chi2 <= result.initial_chi2);
        assert_eq!(result.edges_used, 16);
        tree_sq += squared_position_error(&initial, &world);
        optimized_sq += squared_position_error(&result.world_from_sensor, &world);
        assert_eq!(result.covariance[0], Some(Matrix3::zeros()));
        for (i, cov) in result.covariance.iter().enumerate().skip(1) {
            let cov = cov.unwrap();
            assert!((cov - cov.transpose()).amax() < 1e-12, "node {i}");
            assert!(cov.cholesky().is_some(), "node {i}: {cov}");
        }
    }
    let ratio = (optimized_sq / tree_sq).sqrt();
    assert!(
        ratio < 0.7,
        "RMS position error optimised / tree = {ratio:.3}"
    );
}

#[test]
fn noise_free_ring_is_recovered_exactly_from_a_bad_start() {
    let world = ring_world();
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let edges = ring_edges(&world, 0.0, 0.0, &mut rng);
    let initial: Vec<Option<Pose2>> = world
        .iter()
        .enumerate()
        .map(|(i, p)| {
            Some(if i == 0 {
                *p
            } else {
                perturb(*p, 0.3, 5.0, &mut rng)
            })
        })
        .collect();
    let all: Vec<usize> = (0..edges.len()).collect();
    let result = optimize(8, &edges, &all, &initial, 0, &OptimizeParams::default()).unwrap();
    assert!(result.converged);
    assert!(result.final_chi2 < 1e-20, "{}", result.final_chi2);
    for (i, truth) in world.iter().enumerate() {
        let truth = world[0].inverse() * *truth;
        assert_pose_eq(result.world_from_sensor[i].unwrap(), truth, EPS, "ring");
    }
}

#[test]
fn disconnected_sensors_stay_unplaced() {
    // {0, 1, 2} a triangle, {3, 4} one edge, 5 alone.
    let world = [
        triangle_world(),
        vec![Pose2::new(10.0, 0.0, 0.0), Pose2::new(11.0, 0.0, 0.0)],
        vec![Pose2::new(20.0, 0.0, 0.0)],
    ]
    .concat();
    let edges = [
        exact_edge(&world, 0, 1, 0.9),
        exact_edge(&world, 4, 3, 0.9),
        exact_edge(&world, 1, 2, 0.8),
        exact_edge(&world, 2, 0, 0.7),
    ];
    let tree = max_confidence_spanning_forest(6, &edges);
    assert_eq!(tree, vec![0, 1, 2]);
    assert_eq!(components(6, &edges, &tree), vec![0, 0, 0, 1, 1, 2]);
    let report = check_cycles(6, &edges, &CycleParams::default()).unwrap();
    assert_eq!(report.components, vec![0, 0, 0, 1, 1, 2]);
    assert_eq!(report.kept, vec![0, 1, 2, 3]);
    let initial = initial_poses(6, &edges, &report.tree, 0);
    let placed: Vec<bool> = initial.iter().map(Option::is_some).collect();
    assert_eq!(placed, [true, true, true, false, false, false]);
    let result = optimize(
        6,
        &edges,
        &report.kept,
        &initial,
        0,
        &OptimizeParams::default(),
    )
    .unwrap();
    let placed: Vec<bool> = result
        .world_from_sensor
        .iter()
        .map(Option::is_some)
        .collect();
    assert_eq!(placed, [true, true, true, false, false, false]);
    let with_cov: Vec<bool> = result.covariance.iter().map(Option::is_some).collect();
    assert_eq!(with_cov, placed);
    assert_eq!(result.edges_used, 3);
    // Rooted in the other component, only 3 and 4 are placed.
    let initial = initial_poses(6, &edges, &report.tree, 4);
    let result = optimize(
        6,
        &edges,
        &report.kept,
        &initial,
        4,
        &OptimizeParams::default(),
    )
    .unwrap();
    let placed: Vec<bool> = result
        .world_from_sensor
        .iter()
        .map(Option::is_some)
        .collect();
    assert_eq!(placed, [false, false, false, true, true, false]);
    assert_pose_eq(
        result.world_from_sensor[3].unwrap(),
        Pose2::new(-1.0, 0.0, 0.0),
        EPS,
        "3 from 4",
    );
}

#[test]
fn empty_graph_is_an_answer_or_a_clear_error() {
    assert!(max_confidence_spanning_forest(0, &[]).is_empty());
    assert!(components(0, &[], &[]).is_empty());
    assert!(initial_poses(0, &[], &[], 0).is_empty());
    let report = check_cycles(0, &[], &CycleParams::default()).unwrap();
    assert!(report.edge_use.is_empty() && report.kept.is_empty());
    let err = optimize(0, &[], &[], &[], 0, &OptimizeParams::default()).unwrap_err();
    assert_eq!(err, PoseGraphError::RootOutOfRange { root: 0, n: 0 });
    // One sensor, no edges: it is the world.
    let result = optimize(1, &[], &[], &[None], 0, &OptimizeParams::default()).unwrap();
    assert_eq!(result.world_from_sensor, vec![Some(Pose2::IDENTITY)]);
    assert_eq!(result.iterations, 0);
}

#[test]
fn malformed_edges_are_reported_and_refused() {
    let world = triangle_world();
    let good = exact_edge(&world, 0, 1, 0.9);
    let mut nan_pose = exact_edge(&world, 1, 2, 0.9);
    nan_pose.from_to.theta = f64::NAN;
    let mut nan_cov = exact_edge(&world, 1, 2, 0.9);
    nan_cov.covariance[(0, 0)] = f64::NAN;
    let mut nan_confidence = exact_edge(&world, 0, 2, 0.9);
    nan_confidence.confidence = f64::NAN;
    let edges = [
        good,
        edge(1, 1, Pose2::IDENTITY, 1.0),
        edge(0, 9, Pose2::IDENTITY, 1.0),
        nan_pose,
        nan_cov,
        nan_confidence,
        good,
    ];
    let report = check_cycles(3, &edges, &CycleParams::default()).unwrap();
    assert_eq!(
        uses(&report.edge_use),
        ["tree", "invalid", "invalid", "invalid", "invalid", "invalid", "loop"]
    );
    let EdgeUse::Invalid { reason } = &report.edge_use[1] else {
        unreachable!()
    };
    assert_eq!(reason, "self-loop on sensor 1");
    assert_eq!(max_confidence_spanning_forest(3, &edges), vec![0]);
    // optimize refuses malformed or missing kept edges and bad initial guesses.
    let initial = initial_poses(3, &edges, &[0], 0);
    let params = OptimizeParams::default();
    let err = optimize(3, &edges, &[0, 3], &initial, 0, &params).unwrap_err();
    assert_eq!(
        err,
        PoseGraphError::InvalidEdge {
            index: 3,
            defect: EdgeDefect::NonFinitePose
        }
    );
    let err = optimize(3, &edges, &[0, 7], &initial, 0, &params).unwrap_err();
    assert_eq!(
        err,
        PoseGraphError::EdgeIndexOutOfRange { index: 7, count: 7 }
    );
    let err = optimize(3, &edges, &[0], &initial[..2], 0, &params).unwrap_err();
    assert_eq!(err, PoseGraphError::InitialCount { n: 3, found: 2 });
    let mut bad_initial = initial.clone();
    bad_initial[2] = Some(Pose2::new(f64::INFINITY, 0.0, 0.0));
    let err = optimize(3, &edges, &[0], &bad_initial, 0, &params).unwrap_err();
    assert_eq!(err, PoseGraphError::NonFiniteInitial { node: 2 });
    // Duplicate edges agree with each other; duplicate kept indices count once.
    let once = optimize(3, &edges, &[0, 6], &initial, 0, &params).unwrap();
    let twice = optimize(3, &edges, &[0, 6, 6, 0], &initial, 0, &params).unwrap();
    assert_eq!(once, twice);
    assert_eq!(once.edges_used, 2);
}

#[test]
fn absurd_numbers_neither_hang_nor_panic() {
    let mut absurd_cov = edge(0, 1, Pose2::new(1.0, 0.0, 0.0), 0.9);
    absurd_cov.covariance[(2, 2)] = 1e300;
    let far = edge(1, 0, Pose2::new(1e300, 0.0, 0.0), 0.5);
    let edges = [absurd_cov, edge(0, 1, Pose2::new(1.0, 0.0, 0.0), 0.7), far];
    let report = check_cycles(2, &edges, &CycleParams::default()).unwrap();
    assert_eq!(uses(&report.edge_use), ["invalid", "tree", "dropped"]);
    let initial = initial_poses(2, &edges, &[1, 2], 0);
    // Whatever the verdict, it is an answer.
    let _ = optimize(2, &edges, &[1, 2], &initial, 0, &OptimizeParams::default());
}

#[test]
fn out_of_range_parameters_are_errors() {
    let params = CycleParams {
        min_sigma_m: 0.0,
        ..CycleParams::default()
    };
    assert!(matches!(
        check_cycles(1, &[], &params),
        Err(PoseGraphError::Param(_))
    ));
    let params = OptimizeParams {
        step_tolerance: f64::NAN,
        ..OptimizeParams::default()
    };
    let err = optimize(1, &[], &[], &[None], 0, &params).unwrap_err();
    assert!(matches!(err, PoseGraphError::Param(_)));
}

#[test]
fn initial_guesses_are_re_expressed_in_the_root_frame() {
    // Initial poses in some other world frame, one missing: the result is still root = I.
    let world = triangle_world();
    let edges = [
        exact_edge(&world, 0, 1, 0.9),
        exact_edge(&world, 1, 2, 0.8),
        exact_edge(&world, 0, 2, 0.7),
    ];
    let elsewhere = Pose2::new(5.0, -3.0, 2.0);
    let initial: Vec<Option<Pose2>> =
        vec![Some(elsewhere * world[0]), None, Some(elsewhere * world[2])];
    let result = optimize(
        3,
        &edges,
        &[0, 1, 2],
        &initial,
        2,
        &OptimizeParams::default(),
    )
    .unwrap();
    for (i, truth) in world.iter().enumerate() {
        let expected = world[2].inverse() * *truth;
        assert_pose_eq(
            result.world_from_sensor[i].unwrap(),
            expected,
            EPS,
            "re-expressed",
        );
    }
}
