//! Cycle check: which pairwise registrations agree with each other around the loops they close.
//!
//! Inputs: `n` sensors and pairwise [`Edge`]s (`from_to` = sensor `to`'s pose in sensor `from`'s
//! frame, covariance Σ of its (x, y, θ) in `from`'s frame, a confidence). Output: a
//! [`CycleReport`] that labels every edge [`EdgeUse::Tree`], [`EdgeUse::Loop`],
//! [`EdgeUse::Dropped`] (with the evidence) or [`EdgeUse::Invalid`], and the cycles it tested.
//!
//! Around a cycle u → v → … → u the composed transform C = u_from_v · v_from_w ⋯ must be I. Its
//! covariance follows to first order by compounding \[Smith 1990\]: for a_from_c = a_from_b ·
//! b_from_c with independent errors
//!
//!   Σ_ac = J₁ Σ_ab J₁ᵀ + J₂ Σ_bc J₂ᵀ,  J₁ = [I  ⊥(R_ab t_bc) ; 0  1],  J₂ = [R_ab  0 ; 0  1],
//!
//! with ⊥(x, y) = (−y, x) — the SE(2) adjoint written in (x, y, θ) components; an edge walked
//! backwards contributes from_to⁻¹ with Σ' = J Σ Jᵀ, J = [−Rᵀ  (y′, −x′)ᵀ ; 0  −1]. The cycle is
//! consistent when d² = eᵀ Σ_C⁻¹ e ≤ `chi2_threshold` for e = (x, y, wrap θ) of C, a χ² test with
//! 3 degrees of freedom. Every edge's Σ is first floored ([`floor_covariance`]) so that
//! over-confident registrations do not fail every loop.
//!
//! 1. Set malformed edges aside ([`Edge::check`]); floor every other covariance.
//! 2. The vote at every sensor ([`consensus`](super::consensus)): grown from the best seed, each
//!    sensor is placed where most of the confidence of its pairs to placed sensors agrees, and the
//!    pairs that disagree are set aside. Wrong pairs scatter; right ones agree. This is what
//!    keeps a cluster of wrong pairs that agree with each other from outvoting the right ones in
//!    step 4's count (seen on a simulated 50-sensor floor: 15 wrong pairs at one sensor against
//!    6 right ones, and 45 sensors misplaced without the vote).
//! 3. Build the maximum-confidence spanning forest of the remaining edges; each remaining edge
//!    outside it (a chord) closes one fundamental cycle: the chord, then the forest path back.
//! 4. If every cycle is consistent, stop. Otherwise drop the edge that lies on the most
//!    inconsistent cycles — ties: the larger share of its cycles inconsistent, then the lower
//!    confidence, then the higher index (the edge Kruskal trusted least) — and go to 3. With one
//!    wrong edge, every broken cycle contains it, so it has the most.
//! 5. Second chance: a dropped or outvoted edge whose cycle through the final forest is
//!    consistent is kept (a greedy drop can hit an innocent edge of a broken cycle).
//! 6. Exchange: a dropped edge replaces a less trusted kept edge on its broken cycle when the
//!    swap leaves every cycle consistent; then step 5 again, until nothing changes. Step 4's
//!    count of broken cycles is fooled where two wrong edges meet one sensor: both break the
//!    cycles of the one right edge there, which then lies on more broken cycles than either
//!    (seen on an earlier simulated floor: two false matches of 0.18 support outvoted a right
//!    one of 0.24). Each swap raises the kept edges' total confidence, so the step ends.
//! 7. Bridges: where the vote has cut the forest into trees that dropped edges still join, the
//!    dropped edges between two trees that agree on where one tree lies in the other (at least
//!    two, with more confidence than any edge across that disagrees) are kept again, and steps
//!    3–4 run on them; then again, until no such set is left ([`bridge`]).
//!
//! A single cycle cannot say which of its edges is wrong; then the lowest confidence decides.
//! Complexity: the vote O(n · Σᵥ deg(v)²); O(E·n) per round for E edges, one round per dropped
//! edge; step 6 tries each dropped edge against at most n edges of its cycle, O(E·n) each.
//!
//! \[Smith 1990\] R. Smith, M. Self, P. Cheeseman, "Estimating uncertain spatial relationships in
//! robotics", Autonomous Robot Vehicles, Springer, 1990.

use super::consensus::{consensus, Rejection};
use super::pose_graph::{
    floor_covariance, Edge, PoseGraphError, DEFAULT_MIN_SIGMA_DEG, DEFAULT_MIN_SIGMA_M,
    MIN_SIGMA_FLOOR,
};
use super::tree::{components, spanning_forest, RootedForest};
use crate::geometry::{perp, Pose2, Rotation};
use crate::params::{check_closed, check_range};
use crate::ParamError;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;

/// The 0.999 quantile of χ² with 3 degrees of freedom: a consistent cycle fails once in 1,000.
const CHI2_3DOF_P001: f64 = 16.27;

/// Parameters of [`check_cycles`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CycleParams {
    /// A cycle whose error has a squared Mahalanobis distance above this is inconsistent [-].
    /// Larger: fewer edges dropped, grosser errors kept.
    pub chi2_threshold: f64,
    /// Floor of every edge's position std [m]. Larger: more tolerant of over-confident edges.
    pub min_sigma_m: f64,
    /// Floor of every edge's heading std [deg].
    pub min_sigma_deg: f64,
}

impl Default for CycleParams {
    fn default() -> Self {
        Self {
            chi2_threshold: CHI2_3DOF_P001,
            min_sigma_m: DEFAULT_MIN_SIGMA_M,
            min_sigma_deg: DEFAULT_MIN_SIGMA_DEG,
        }
    }
}

impl CycleParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("cycles.chi2_threshold", self.chi2_threshold, 0.0, 1e9)?;
        check_closed(
            "cycles.min_sigma_m",
            self.min_sigma_m,
            MIN_SIGMA_FLOOR,
            10.0,
        )?;
        check_closed(
            "cycles.min_sigma_deg",
            self.min_sigma_deg,
            MIN_SIGMA_FLOOR,
            90.0,
        )
    }
}

/// What became of one edge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EdgeUse {
    /// In the final maximum-confidence spanning forest (of the edges that survived the rounds).
    Tree,
    /// Kept: closes a consistent cycle through the forest.
    Loop,
    /// Left out: it breaks the cycles it lies on.
    Dropped {
        /// The evidence, e.g. "breaks 3 of 3 cycles through it: worst 0.84 m / 12.1° off
        /// (χ² = 812.0 > 16.27)".
        reason: String,
    },
    /// Left out: malformed (self-loop, unknown sensor, non-finite numbers, bad covariance).
    Invalid {
        /// What is wrong with it.
        reason: String,
    },
}

/// One tested cycle: a chord and the forest path back to its start.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleCheck {
    /// The edge outside the forest that closes the cycle.
    pub chord: usize,
    /// The cycle's edges in walking order, the chord first.
    pub edges: Vec<usize>,
    /// The composed transform around the cycle, in the chord's `from` frame; ≈ I when consistent.
    pub error: UncertainPose,
    /// d² = eᵀΣ⁻¹e of the error [-].
    pub chi2: f64,
    /// d² ≤ `chi2_threshold`.
    pub consistent: bool,
}

/// The outcome of [`check_cycles`].
#[derive(Debug, Clone, PartialEq)]
pub struct CycleReport {
    /// What became of every edge, in input order.
    pub edge_use: Vec<EdgeUse>,
    /// The final spanning forest (ascending indices): the first guess composes along it.
    pub tree: Vec<usize>,
    /// The forest and the loops (ascending): the edges to optimise over.
    pub kept: Vec<usize>,
    /// The connected component of every sensor over `tree`.
    pub components: Vec<usize>,
    /// The cycles of the kept loops, each consistent.
    pub cycles: Vec<CycleCheck>,
    /// Dropped edges kept again by the second chance or the exchange (steps 5 and 6).
    pub readmitted: Vec<usize>,
    /// Forests built (one more than the edges dropped by the rounds) [-].
    pub rounds: usize,
}

/// A relative pose with the covariance of its (x [m], y [m], θ [rad]) components, both in the
/// target frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UncertainPose {
    /// The transform.
    pub target_from_source: Pose2,
    /// Covariance of its (x, y, θ).
    pub covariance: Matrix3<f64>,
}

impl UncertainPose {
    /// a_from_c = a_from_b · b_from_c (self = a_from_b) with independent errors, to first order.
    pub fn compose(&self, b_from_c: &UncertainPose) -> UncertainPose {
        let a_from_b = self.target_from_source;
        let lever = a_from_b.transform_vector(&b_from_c.target_from_source.translation());
        let swing = perp(&lever);
        let r = a_from_b.rotation();
        let j1 = Matrix3::new(1.0, 0.0, swing.x, 0.0, 1.0, swing.y, 0.0, 0.0, 1.0);
        let j2 = Matrix3::new(r.cos, -r.sin, 0.0, r.sin, r.cos, 0.0, 0.0, 0.0, 1.0);
        UncertainPose {
            target_from_source: a_from_b * b_from_c.target_from_source,
            covariance: j1 * self.covariance * j1.transpose()
                + j2 * b_from_c.covariance * j2.transpose(),
        }
    }

    /// source_from_target, to first order.
    pub fn inverse(&self) -> UncertainPose {
        let inverse = self.target_from_source.inverse();
        let Rotation { cos: c, sin: s } = self.target_from_source.rotation();
        let j = Matrix3::new(-c, -s, inverse.y, s, -c, -inverse.x, 0.0, 0.0, -1.0);
        UncertainPose {
            target_from_source: inverse,
            covariance: j * self.covariance * j.transpose(),
        }
    }

    /// d² = eᵀΣ⁻¹e for e = (x, y, wrapped θ): how far from I in standard deviations, squared;
    /// `None` when Σ is not positive definite.
    pub fn chi2_from_identity(&self) -> Option<f64> {
        let p = self.target_from_source;
        let e = Vector3::new(p.x, p.y, p.theta);
        let solved = self.covariance.cholesky()?.solve(&e);
        Some(e.dot(&solved))
    }
}

/// Labels every edge by whether it agrees with the loops it closes (see the module docs).
pub fn check_cycles(
    n: usize,
    edges: &[Edge],
    params: &CycleParams,
) -> Result<CycleReport, PoseGraphError> {
    check_cycles_excluding(n, edges, &[], params)
}

/// [`check_cycles`] with some edges left out from the start: each `(edge, reason)` comes out
/// [`EdgeUse::Dropped`] with that reason and takes no part in any step (the map's free-space
/// check cuts edges this way).
pub fn check_cycles_excluding(
    n: usize,
    edges: &[Edge],
    excluded: &[(usize, String)],
    params: &CycleParams,
) -> Result<CycleReport, PoseGraphError> {
    params.validate()?;
    // 1. Set malformed and excluded edges aside; floor every other covariance.
    let mut edge_use: Vec<Option<EdgeUse>> = edges
        .iter()
        .map(|e| {
            let defect = e.check(n).err();
            defect.map(|d| EdgeUse::Invalid {
                reason: d.to_string(),
            })
        })
        .collect();
    let unmarked: Vec<(usize, String)> = excluded
        .iter()
        .filter(|(k, _)| edge_use.get(*k).is_some_and(Option::is_none))
        .cloned()
        .collect();
    mark_dropped(&mut edge_use, &unmarked);
    let measured = floored(edges, &edge_use, params);
    // 2. The vote at every sensor: set aside the edges that lose it.
    let outvoted: Vec<(usize, String)> = consensus(n, edges, &measured, params.chi2_threshold)
        .iter()
        .map(|r| (r.edge, outvoted_reason(r, &edges[r.edge])))
        .collect();
    mark_dropped(&mut edge_use, &outvoted);
    // 3.–4. Forest, fundamental cycles, drop the edge most to blame, until all are consistent.
    let mut rounds = Rounds::run(n, edges, &measured, &edge_use, params);
    mark_dropped(&mut edge_use, &rounds.dropped);
    let voted = outvoted.len();
    rounds.dropped.splice(0..0, outvoted);
    // 5. Second chance for the dropped edges against the final forest.
    let mut readmitted = Vec::new();
    for (slot, (k, reason)) in rounds.dropped.iter_mut().enumerate() {
        let Some(cycle) = close_cycle(*k, edges, &measured, &rounds.forest, params) else {
            continue;
        };
        if cycle.consistent {
            edge_use[*k] = None;
            readmitted.push(*k);
            rounds.cycles.push(cycle);
        } else if slot < voted {
            // The vote's evidence, and the cycle's.
            let off = cycle.error.target_from_source;
            *reason = format!(
                "{reason}; its cycle through the kept pairs is {:.2} m / {:.1}° off (χ² = {:.1} > {})",
                off.translation().norm(),
                off.theta.abs().to_degrees(),
                cycle.chi2,
                params.chi2_threshold,
            );
            edge_use[*k] = Some(EdgeUse::Dropped {
                reason: reason.clone(),
            });
        }
    }
    // 6. Exchange a dropped edge for a less trusted one it contradicts, while that helps.
    if let Some(exchanged) = exchange(n, edges, &measured, &edge_use, &rounds, params) {
        for (k, reason) in exchanged.dropped {
            edge_use[k] = Some(EdgeUse::Dropped { reason });
        }
        for &k in &exchanged.restored {
            edge_use[k] = None;
        }
        readmitted.retain(|&k| edge_use[k].is_none());
        readmitted.extend(exchanged.restored);
        readmitted.sort_unstable();
        readmitted.dedup();
        rounds.tree = exchanged.tree;
        rounds.cycles = exchanged.cycles;
    }
    // 7. Bridges between the trees of the forest that the vote cut apart.
    let mut forest = RootedForest::new(n, edges, &rounds.tree, 0);
    let mut tried: Vec<usize> = Vec::new();
    while let Some(bridge) = bridge(edges, &measured, &edge_use, &forest, &tried, params) {
        tried.extend(&bridge);
        for &k in &bridge {
            edge_use[k] = None;
        }
        let again = Rounds::run(n, edges, &measured, &edge_use, params);
        mark_dropped(&mut edge_use, &again.dropped);
        readmitted.extend(&bridge);
        readmitted.retain(|&k| edge_use[k].is_none());
        readmitted.sort_unstable();
        readmitted.dedup();
        rounds.tree = again.tree;
        rounds.cycles = again.cycles;
        rounds.count += again.count;
        forest = again.forest;
    }
    let edge_use = label(edge_use, &rounds.tree);
    let kept = (0..edges.len())
        .filter(|&k| matches!(edge_use[k], EdgeUse::Tree | EdgeUse::Loop))
        .collect();
    Ok(CycleReport {
        components: components(n, edges, &rounds.tree),
        edge_use,
        tree: rounds.tree,
        kept,
        cycles: rounds.cycles,
        readmitted,
        rounds: rounds.count,
    })
}

/// Fewest dropped edges that must agree on where one tree of the forest lies in another for
/// step 7 to join them [-].
const MIN_BRIDGE_EDGES: usize = 2;

/// Step 7: the dropped edges between two trees of the final forest, not in `tried`, that agree
/// on where one tree's root lies in the other's (each edge composed with the tree paths to its
/// ends; two agree when their difference passes the χ² test), the agreeing set with the most
/// confidence of all the tree pairs; `None` when no set has [`MIN_BRIDGE_EDGES`] edges and more
/// confidence than every edge of its pair that disagrees with it.
///
/// Why: the vote at each sensor (step 2) weighs pairs one sensor at a time. Where one wrong pair
/// links two groups of sensors, each group consistent within itself, and places the second
/// group off, the right pairs across the groups lose the vote at every sensor to the pairs
/// within its own group: a tilted 50-sensor yujin-office site with the point pairs on (seed 2)
/// had all ten right pairs to one group outvoted this way ("16 other pairs agree on a pose
/// 14.73 m from the one it gives"), then lost the wrong link too, and placed 19 sensors of 50.
/// Across the two trees no cycle tests them, so step 5 cannot give them their second chance;
/// here they agree with each other, and a wrong pair across rarely has company.
fn bridge(
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    edge_use: &[Option<EdgeUse>],
    forest: &RootedForest,
    tried: &[usize],
    params: &CycleParams,
) -> Option<Vec<usize>> {
    // root_from_node of every node, down each tree in breadth-first order.
    let mut from_root: Vec<Option<UncertainPose>> = vec![None; forest.parent.len()];
    for &node in &forest.order {
        from_root[node] = match forest.parent[node] {
            None => Some(UncertainPose {
                target_from_source: Pose2::IDENTITY,
                covariance: Matrix3::zeros(),
            }),
            Some((up, k)) => from_root[up]
                .zip(measured_from(edges, measured, k, up))
                .map(|(root_from_up, up_from_node)| root_from_up.compose(&up_from_node)),
        };
    }
    // Each candidate: (lower root, higher root, edge, lower root_from_higher root).
    type Across = (usize, usize, usize, UncertainPose);
    let mut across: Vec<Across> = Vec::new();
    for (k, e) in edges.iter().enumerate() {
        let dropped = matches!(edge_use[k], Some(EdgeUse::Dropped { .. }));
        if !dropped || tried.contains(&k) || forest.connected(e.from, e.to) {
            continue;
        }
        let (Some(m), Some(rf), Some(rt)) = (measured[k], from_root[e.from], from_root[e.to])
        else {
            continue;
        };
        // root(from)_from_root(to) = root(from)_from_from · from_from_to · to_from_root(to).
        let implied = rf.compose(&m).compose(&rt.inverse());
        let (a, b) = (forest.root(e.from), forest.root(e.to));
        if a < b {
            across.push((a, b, k, implied));
        } else {
            across.push((b, a, k, implied.inverse()));
        }
    }
    let agree = |p: &UncertainPose, q: &UncertainPose| {
        p.inverse()
            .compose(q)
            .chi2_from_identity()
            .is_some_and(|d2| d2 <= params.chi2_threshold)
    };
    let mut best: Option<(f64, Vec<usize>)> = None;
    for (a, b, _, implied) in &across {
        let (with, against): (Vec<&Across>, Vec<&Across>) = across
            .iter()
            .filter(|(x, y, _, _)| (x, y) == (a, b))
            .partition(|c| agree(implied, &c.3));
        let support: f64 = with.iter().map(|c| edges[c.2].confidence).sum();
        let rival = against
            .iter()
            .map(|c| edges[c.2].confidence)
            .fold(0.0, f64::max);
        if with.len() >= MIN_BRIDGE_EDGES
            && support > rival
            && best.as_ref().is_none_or(|(s, _)| support > *s)
        {
            let mut set: Vec<usize> = with.iter().map(|c| c.2).collect();
            set.sort_unstable();
            best = Some((support, set));
        }
    }
    best.map(|(_, set)| set)
}

/// Labels each `(edge, reason)` dropped with its reason.
fn mark_dropped(edge_use: &mut [Option<EdgeUse>], dropped: &[(usize, String)]) {
    for (k, reason) in dropped {
        edge_use[*k] = Some(EdgeUse::Dropped {
            reason: reason.clone(),
        });
    }
}

/// Why an edge lost the vote (step 2).
fn outvoted_reason(r: &Rejection, edge: &Edge) -> String {
    format!(
        "outvoted at its {} sensor: {} other pair{} (confidence {:.2}) agree on a pose {:.2} m / {:.1}° \
         from the one it gives",
        if r.sensor == edge.from { "first" } else { "second" },
        r.winners,
        if r.winners == 1 { "" } else { "s" },
        r.support,
        r.off.0,
        r.off.1.to_degrees(),
    )
}

/// Every usable edge's measurement with its floored covariance (`None` for malformed edges).
fn floored(
    edges: &[Edge],
    edge_use: &[Option<EdgeUse>],
    params: &CycleParams,
) -> Vec<Option<UncertainPose>> {
    let min_sigma_rad = params.min_sigma_deg.to_radians();
    edges
        .iter()
        .zip(edge_use)
        .map(|(e, used)| {
            used.is_none().then(|| UncertainPose {
                target_from_source: e.from_to,
                covariance: floor_covariance(&e.covariance, params.min_sigma_m, min_sigma_rad).0,
            })
        })
        .collect()
}

/// Steps 3–4: the state once every fundamental cycle is consistent.
struct Rounds {
    /// The final spanning forest (ascending edge indices) …
    tree: Vec<usize>,
    /// … hung from its roots.
    forest: RootedForest,
    /// The fundamental cycles of the final forest, all consistent.
    cycles: Vec<CycleCheck>,
    /// The edges dropped, in order, with the evidence.
    dropped: Vec<(usize, String)>,
    /// Forests built [-].
    count: usize,
}

impl Rounds {
    /// Builds the forest of the usable, not yet dropped edges, tests the cycle of every chord and
    /// drops the edge most to blame, until no cycle is broken.
    fn run(
        n: usize,
        edges: &[Edge],
        measured: &[Option<UncertainPose>],
        edge_use: &[Option<EdgeUse>],
        params: &CycleParams,
    ) -> Rounds {
        let mut active: Vec<usize> = (0..edges.len())
            .filter(|&k| edge_use[k].is_none())
            .collect();
        let mut dropped = Vec::new();
        let mut count = 0;
        loop {
            count += 1;
            let (tree, forest, cycles) = fundamental_cycles(n, edges, measured, &active, params);
            let Some((culprit, reason)) = blame(&cycles, edges, params.chi2_threshold) else {
                return Rounds {
                    tree,
                    forest,
                    cycles,
                    dropped,
                    count,
                };
            };
            active.retain(|&k| k != culprit);
            dropped.push((culprit, reason));
        }
    }
}

/// What step 6 changed: the final forest and its cycles, the edges it dropped (with why) and the
/// dropped edges it kept again.
struct Exchanged {
    tree: Vec<usize>,
    cycles: Vec<CycleCheck>,
    dropped: Vec<(usize, String)>,
    restored: Vec<usize>,
}

/// Step 6: swaps of a dropped edge for a less trusted kept edge on its broken cycle that leave
/// every cycle consistent, and readmissions after them; `None` when nothing changes.
fn exchange(
    n: usize,
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    edge_use: &[Option<EdgeUse>],
    rounds: &Rounds,
    params: &CycleParams,
) -> Option<Exchanged> {
    let mut active: Vec<usize> = (0..edges.len())
        .filter(|&k| edge_use[k].is_none())
        .collect();
    let mut dropped: Vec<(usize, String)> = rounds
        .dropped
        .iter()
        .filter(|(k, _)| edge_use[*k].is_some())
        .cloned()
        .collect();
    // Most trusted first.
    dropped.sort_by(|a, b| edges[b.0].confidence.total_cmp(&edges[a.0].confidence));
    let mut restored = Vec::new();
    let mut changed = false;
    let mut progress = true;
    while progress {
        progress = false;
        let forest = forest_of(n, edges, &active);
        for slot in 0..dropped.len() {
            let d = dropped[slot].0;
            let Some(cycle) = close_cycle(d, edges, measured, &forest, params) else {
                continue;
            };
            let with_d: Vec<usize> = active.iter().copied().chain([d]).collect();
            if cycle.consistent && all_consistent(n, edges, measured, &with_d, d, params) {
                active = with_d;
                restored.push(d);
                dropped.remove(slot);
                (progress, changed) = (true, true);
                break;
            }
            let mut suspects: Vec<usize> = cycle.edges[1..]
                .iter()
                .copied()
                .filter(|&k| edges[k].confidence < edges[d].confidence)
                .collect();
            suspects.sort_by(|&a, &b| edges[a].confidence.total_cmp(&edges[b].confidence));
            let swap = suspects.into_iter().find(|&k| {
                let trial: Vec<usize> = with_d.iter().copied().filter(|&j| j != k).collect();
                all_consistent(n, edges, measured, &trial, d, params)
            });
            if let Some(k) = swap {
                let off = cycle.error.target_from_source;
                let reason = format!(
                    "contradicts a more trusted edge (confidence {:.2} > {:.2}) that keeps every \
                     cycle consistent without it: {:.2} m / {:.1}° off (χ² = {:.1} > {})",
                    edges[d].confidence,
                    edges[k].confidence,
                    off.translation().norm(),
                    off.theta.abs().to_degrees(),
                    cycle.chi2,
                    params.chi2_threshold,
                );
                active = with_d.into_iter().filter(|&j| j != k).collect();
                restored.push(d);
                restored.retain(|&j| j != k);
                dropped[slot] = (k, reason);
                (progress, changed) = (true, true);
                break;
            }
        }
    }
    if !changed {
        return None;
    }
    active.sort_unstable();
    let (tree, _, cycles) = fundamental_cycles(n, edges, measured, &active, params);
    Some(Exchanged {
        tree,
        cycles,
        dropped,
        restored,
    })
}

/// The maximum-confidence forest of the `active` edges, hung from its roots.
fn forest_of(n: usize, edges: &[Edge], active: &[usize]) -> RootedForest {
    let tree = spanning_forest(n, edges, active.to_vec());
    RootedForest::new(n, edges, &tree, 0)
}

/// Whether every fundamental cycle of the `active` edges is consistent; the cycle of `first`
/// (when it is a chord) is tested first, then the others until one breaks.
fn all_consistent(
    n: usize,
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    active: &[usize],
    first: usize,
    params: &CycleParams,
) -> bool {
    let tree = spanning_forest(n, edges, active.to_vec());
    let forest = RootedForest::new(n, edges, &tree, 0);
    let chords = active
        .iter()
        .copied()
        .filter(|k| tree.binary_search(k).is_err());
    let mut order: Vec<usize> = chords.collect();
    order.sort_by_key(|&k| k != first);
    order.into_iter().all(|chord| {
        close_cycle(chord, edges, measured, &forest, params).is_none_or(|c| c.consistent)
    })
}

/// The maximum-confidence forest of the `active` edges, hung from its roots, and the cycle of
/// every chord through it.
fn fundamental_cycles(
    n: usize,
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    active: &[usize],
    params: &CycleParams,
) -> (Vec<usize>, RootedForest, Vec<CycleCheck>) {
    let tree = spanning_forest(n, edges, active.to_vec());
    let forest = RootedForest::new(n, edges, &tree, 0);
    let cycles = active
        .iter()
        .filter(|k| tree.binary_search(k).is_err())
        .filter_map(|&chord| close_cycle(chord, edges, measured, &forest, params))
        .collect();
    (tree, forest, cycles)
}

/// The final label of every edge: those not yet labelled are `Tree` in the forest, else `Loop`.
fn label(edge_use: Vec<Option<EdgeUse>>, tree: &[usize]) -> Vec<EdgeUse> {
    edge_use
        .into_iter()
        .enumerate()
        .map(|(k, used)| match used {
            Some(used) => used,
            None if tree.binary_search(&k).is_ok() => EdgeUse::Tree,
            None => EdgeUse::Loop,
        })
        .collect()
}

/// The cycle of `chord` through the forest, composed and tested; `None` when the forest does
/// not connect its ends.
fn close_cycle(
    chord: usize,
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    forest: &RootedForest,
    params: &CycleParams,
) -> Option<CycleCheck> {
    let path = forest.path(edges[chord].to, edges[chord].from)?;
    let mut error = measured[chord]?;
    let mut cycle_edges = Vec::with_capacity(path.len() + 1);
    cycle_edges.push(chord);
    for (node, k) in path {
        error = error.compose(&measured_from(edges, measured, k, node)?);
        cycle_edges.push(k);
    }
    let chi2 = error.chi2_from_identity().unwrap_or(f64::INFINITY);
    Some(CycleCheck {
        chord,
        edges: cycle_edges,
        error,
        chi2,
        consistent: chi2 <= params.chi2_threshold,
    })
}

/// Edge `k`'s measurement from its end `at`: `at`'s pose of the other end, walked backwards
/// when `at` is the edge's `to`; `None` for an edge not to use.
pub(super) fn measured_from(
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    k: usize,
    at: usize,
) -> Option<UncertainPose> {
    let m = measured[k]?;
    Some(if edges[k].from == at { m } else { m.inverse() })
}

/// How often an edge lies on a tested cycle, and on a broken one.
#[derive(Clone, Copy, Default)]
struct Tally {
    broken: usize,
    total: usize,
    /// The broken cycle with the largest d².
    worst: Option<usize>,
}

/// The edge to drop and why; `None` when every cycle is consistent.
fn blame(cycles: &[CycleCheck], edges: &[Edge], chi2_threshold: f64) -> Option<(usize, String)> {
    let mut tally = vec![Tally::default(); edges.len()];
    for (c, cycle) in cycles.iter().enumerate() {
        for &k in &cycle.edges {
            let t = &mut tally[k];
            t.total += 1;
            if !cycle.consistent {
                t.broken += 1;
                if t.worst.is_none_or(|w| cycles[w].chi2 < cycle.chi2) {
                    t.worst = Some(c);
                }
            }
        }
    }
    let more_to_blame = |&a: &usize, &b: &usize| -> Ordering {
        let (ta, tb) = (tally[a], tally[b]);
        ta.broken
            .cmp(&tb.broken)
            .then((ta.broken * tb.total).cmp(&(tb.broken * ta.total)))
            .then(edges[b].confidence.total_cmp(&edges[a].confidence))
            .then(a.cmp(&b))
    };
    let culprit = (0..edges.len())
        .filter(|&k| tally[k].broken > 0)
        .max_by(more_to_blame)?;
    let t = tally[culprit];
    let worst = &cycles[t.worst?];
    let off = worst.error.target_from_source;
    Some((
        culprit,
        format!(
            "breaks {} of {} cycles through it: worst {:.2} m / {:.1}° off (χ² = {:.1} > {})",
            t.broken,
            t.total,
            off.translation().norm(),
            off.theta.abs().to_degrees(),
            worst.chi2,
            chi2_threshold,
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Edge `from` → `to` of the world, moved `off_m` along x, with 5 cm and 1° std.
    fn edge(world: &[Pose2], from: usize, to: usize, off_m: f64, confidence: f64) -> Edge {
        let exact = world[from].inverse() * world[to];
        Edge {
            from,
            to,
            from_to: Pose2::new(exact.x + off_m, exact.y, exact.theta),
            covariance: Matrix3::from_diagonal(&Vector3::new(
                0.05f64.powi(2),
                0.05f64.powi(2),
                1f64.to_radians().powi(2),
            )),
            confidence,
        }
    }

    #[test]
    fn dropped_edges_that_agree_across_two_trees_bridge_them_and_a_lone_one_does_not() {
        let world = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(3.0, 0.0, 0.5),
            Pose2::new(8.0, 2.0, -1.0),
            Pose2::new(9.0, 5.0, 2.0),
        ];
        let params = CycleParams::default();
        // Trees {0, 1} and {2, 3}; across them two right edges and a wrong one 10 m off.
        let with_wrong = |wrong_confidence: f64| {
            vec![
                edge(&world, 0, 1, 0.0, 0.5),
                edge(&world, 2, 3, 0.0, 0.5),
                edge(&world, 0, 2, 0.0, 0.4),
                edge(&world, 1, 3, 0.0, 0.4),
                edge(&world, 0, 3, 10.0, wrong_confidence),
            ]
        };
        let edges = with_wrong(0.6);
        let measured = floored(&edges, &[None, None, None, None, None], &params);
        let dropped = || {
            Some(EdgeUse::Dropped {
                reason: "outvoted".into(),
            })
        };
        let edge_use = [None, None, dropped(), dropped(), dropped()];
        let forest = RootedForest::new(4, &edges, &[0, 1], 0);
        assert_eq!(
            bridge(&edges, &measured, &edge_use, &forest, &[], &params),
            Some(vec![2, 3])
        );
        // One right edge alone does not bridge, nor does the wrong one.
        assert_eq!(
            bridge(&edges, &measured, &edge_use, &forest, &[3], &params),
            None
        );
        // Nor two that a more trusted edge across contradicts.
        let edges = with_wrong(0.9);
        let measured = floored(&edges, &[None, None, None, None, None], &params);
        assert_eq!(
            bridge(&edges, &measured, &edge_use, &forest, &[], &params),
            None
        );
        // Only dropped edges are candidates.
        let kept = [None, None, None, None, dropped()];
        assert_eq!(
            bridge(&edges, &measured, &kept, &forest, &[], &params),
            None
        );
    }
}
