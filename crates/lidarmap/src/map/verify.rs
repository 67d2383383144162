//! Map-level free-space check: every pair of placed sensors, registered as a match or not, must be
//! consistent at the relative pose the map gives it; links that make two sensors contradict each
//! other are cut.
//!
//! Inputs: the prepared scans, the map's world_from_sensor (`None`: not placed), the kept edges
//! with their confidences. Outputs: the [`Conflict`]s, and the [`Cut`]s of kept edges that separate
//! them ([`cuts`]).
//!
//! The method rejects a hypothesis that puts one sensor's walls in space the other saw as empty
//! (§3.5), but only for the pair registered. A map composes pairs, and a wrong pair that the loop
//! check cannot refute (it closes no cycle, or the cycles it closes run through other wrong
//! pairs) places a sensor, or a whole group hung from it, where sensors it was never paired with
//! saw free space. So:
//!
//! 1. For every pair (a, b) of placed sensors, a_from_b = world_from_a⁻¹ · world_from_b, run the
//!    strict consistency test ([`consistency_at`]) in both directions. The pair conflicts when in
//!    one direction at least `min_violation_m` of surface lies in the other's free space and that
//!    is more than `min_violation_ratio` of what the other sensor could see. It confirms the map
//!    when it would pass as a registration's answer: at least `decision.min_agreeing_m` of
//!    surface agrees and no more lies in free space than `consistency.max_violation_ratio`. At the
//!    true poses of the simulated map sites (level, 1,225 pairs at most per site) the worst pair
//!    has 0.27 m in free space (a grazing wall); a misplaced group has dozens of pairs at 1–2 m
//!    and 20–100 %.
//! 2. Blame the links. Every tree edge (of the spanning tree the map was composed along, hung from
//!    the reference) splits the placed sensors into its subtree and the rest; count the conflicts
//!    and the confirmations it lies between (one sensor on each side). A wrong link hangs a group
//!    where it does not belong: every conflict of that group lies across it, and hardly a pair
//!    confirms it. A right link above a misplaced group lies between some of the same conflicts,
//!    but also between the pairs of right sensors that confirm each other across it, and the
//!    kept edges (matched pairs that passed the vote and the loops) that cross it. Cut the tree
//!    edge with the most conflicts per holder (conflicts / (confirmations + kept edges across,
//!    the tree edge among them); ties: more conflicts, then the least total confidence crossing)
//!    together with every kept loop edge across the same split, set its conflicts and
//!    confirmations aside, and repeat until no conflict is left. (Counting confirmations alone,
//!    conflicts / (confirmations + 1), the tilted utexas-gdc-2-50 site, seed 1, cut the
//!    reference's right link s01 — s31, held by 29 confirmations and 14 kept edges (6 / 30),
//!    rather than the wrong link s10 — s18, held by 35 confirmations but 3 kept edges (6 / 36; a
//!    row of alike offices: the misplaced group agrees with much of the rest), and placed 22
//!    sensors 7.8–29 m off. Counting both, that choice is 6 / 43 against 6 / 38, and the site
//!    places 21 sensors, none more than 5 cm off.) A link that at least
//!    `outvoting_confirmations` pairs per conflict confirm is never cut: so many scans agreeing
//!    with it outweigh a conflict a wall seen edge-on makes a centimetre from the truth (on
//!    utexas-gdc-3-50, s11 and s12 contradict nothing at their true relative pose but 0.7 m of
//!    s12's surface lies in s11's free space 1.5 cm from it; cutting for that conflict left 19
//!    right sensors unplaced). Such a conflict stays, with a warning. (Counting conflicts alone
//!    let a misplaced group that contradicts itself outvote its own wrong link: on
//!    utexas-gdc-2-50 it cut a split held by 13 confirming pairs and placed 43 sensors 15–50 m
//!    off. A minimum cut per conflict does worse still: it cuts a weakly joined group of right
//!    sensors off from the misplaced one that contradicts them.)
//!
//! The caller re-runs the loop check without the cut edges and checks again; results are cached
//! per pair and recomputed only where the relative pose moved.
//!
//! Complexity: n(n − 1)/2 consistency tests for n placed sensors (about 1 ms each on 1081-beam
//! scans; in parallel), then O(C·n + n·(n + E)) per cut for C conflicts and E kept edges.

use super::pose_graph::Edge;
use super::tree::RootedForest;
use crate::geometry::Pose2;
use crate::params::{check_closed, check_range};
use crate::register::{consistency_at, PreparedScan, RegisterParams};
use crate::ParamError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Parameters of the map-level free-space check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerifyParams {
    /// Test every pair of placed sensors at its map pose and cut the links that contradict
    /// free space.
    pub enabled: bool,
    /// Least surface of one sensor in the other's free space for a conflict [m]. Larger: more
    /// tolerant of people and moved objects between scans; misplaced sensors go unnoticed. (At
    /// the simulated sites' true poses no pair has more than 0.27 m; at 1.0 m a sensor of
    /// intel-lab-50 placed 17.7 m off and one of yujin-office-50 placed 6.5 m off went unnoticed,
    /// with 0.9 m each.)
    pub min_violation_m: f64,
    /// …and least share of what the other sensor could see [-].
    pub min_violation_ratio: f64,
    /// A link is not cut when at least this many pairs confirm it per conflict across it [-]:
    /// that many sensors' scans agreeing with where the link puts them outweigh a conflict that
    /// a wall seen edge-on can make a centimetre from the truth (utexas-gdc-3-50: 32 pairs
    /// confirm the link across one such conflict; a wrong link in yujin-office-50's repeated
    /// rooms had 11 across its one). The conflict stays, with a warning.
    pub outvoting_confirmations: usize,
    /// Rounds of cutting and re-checking at most [-]; when they run out with conflicts left, the
    /// sensors beyond the last cuts are not placed.
    pub max_rounds: usize,
    /// A pair is tested again when its relative pose moved this much since its last test [m].
    pub retest_m: f64,
    /// …or this much [deg].
    pub retest_deg: f64,
}

impl Default for VerifyParams {
    fn default() -> Self {
        Self {
            enabled: true,
            min_violation_m: 0.6,
            min_violation_ratio: 0.12,
            outvoting_confirmations: 20,
            max_rounds: 12,
            retest_m: 0.02,
            retest_deg: 0.2,
        }
    }
}

impl VerifyParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("verify.min_violation_m", self.min_violation_m, 0.0, 1e3)?;
        check_closed(
            "verify.min_violation_ratio",
            self.min_violation_ratio,
            0.0,
            1.0,
        )?;
        check_closed(
            "verify.outvoting_confirmations",
            self.outvoting_confirmations as f64,
            1.0,
            1e9,
        )?;
        check_closed("verify.max_rounds", self.max_rounds as f64, 0.0, 1e4)?;
        check_range("verify.retest_m", self.retest_m, 0.0, 10.0)?;
        check_range("verify.retest_deg", self.retest_deg, 0.0, 90.0)
    }
}

/// Two placed sensors whose scans contradict each other at their map poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Conflict {
    /// The sensors, a < b.
    pub a: usize,
    pub b: usize,
    /// The sensor whose free space the other's surface lies in.
    pub seer: usize,
    /// That surface [m] …
    pub violate_m: f64,
    /// … as a share of what the seer could see of the other's surface [-].
    pub ratio: f64,
}

/// What one pair's test found.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Verdict {
    /// One's surface in the other's free space.
    Conflict(Conflict),
    /// The map pose would pass as the pair's registered answer: enough surface agrees and no
    /// more lies in free space than a registration allows.
    Confirms,
    /// Neither: little in common, or a few violations under the conflict limits.
    Neutral,
}

/// A pair's last test: the a_from_b tested and its verdict.
type Tested = (Pose2, Verdict);

/// The pair tests with their cache.
pub(super) struct Verifier<'a> {
    prepared: &'a [PreparedScan],
    register: &'a RegisterParams,
    params: &'a VerifyParams,
    /// (a, b) → the a_from_b last tested and its conflict.
    tested: HashMap<(usize, usize), Tested>,
}

impl<'a> Verifier<'a> {
    pub fn new(
        prepared: &'a [PreparedScan],
        register: &'a RegisterParams,
        params: &'a VerifyParams,
    ) -> Self {
        Verifier {
            prepared,
            register,
            params,
            tested: HashMap::new(),
        }
    }

    /// Step 1: every conflict among the placed sensors, the worst (most surface) first, and the
    /// pairs that confirm their map pose (a < b).
    pub fn test_all(
        &mut self,
        world_from_sensor: &[Option<Pose2>],
    ) -> (Vec<Conflict>, Vec<(usize, usize)>) {
        let placed: Vec<(usize, Pose2)> = world_from_sensor
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((i, (*p)?)))
            .collect();
        let retest_rad = self.params.retest_deg.to_radians();
        let mut due = Vec::new();
        for (x, &(a, world_from_a)) in placed.iter().enumerate() {
            for &(b, world_from_b) in &placed[x + 1..] {
                let a_from_b = world_from_a.inverse() * world_from_b;
                let fresh = self.tested.get(&(a, b)).is_some_and(|(seen, _)| {
                    let (dt, dr) = seen.distance_to(&a_from_b);
                    dt <= self.params.retest_m && dr <= retest_rad
                });
                if !fresh {
                    due.push((a, b, a_from_b));
                }
            }
        }
        let results: Vec<((usize, usize), Tested)> = due
            .into_par_iter()
            .map(|(a, b, a_from_b)| ((a, b), (a_from_b, self.test(a, b, &a_from_b))))
            .collect();
        self.tested.extend(results);
        let mut conflicts = Vec::new();
        let mut confirms = Vec::new();
        for (x, &(a, _)) in placed.iter().enumerate() {
            for &(b, _) in &placed[x + 1..] {
                match self.tested.get(&(a, b)).map(|(_, v)| *v) {
                    Some(Verdict::Conflict(c)) => conflicts.push(c),
                    Some(Verdict::Confirms) => confirms.push((a, b)),
                    _ => {}
                }
            }
        }
        conflicts.sort_by(|p, q| {
            q.violate_m
                .total_cmp(&p.violate_m)
                .then((p.a, p.b).cmp(&(q.a, q.b)))
        });
        (conflicts, confirms)
    }

    /// [`Verifier::test_all`]'s conflicts alone.
    #[cfg(test)]
    pub fn conflicts(&mut self, world_from_sensor: &[Option<Pose2>]) -> Vec<Conflict> {
        self.test_all(world_from_sensor).0
    }

    /// One pair's test.
    fn test(&self, a: usize, b: usize, a_from_b: &Pose2) -> Verdict {
        let c = consistency_at(
            &self.prepared[a],
            &self.prepared[b],
            a_from_b,
            self.register,
        );
        // b's surface in a's free space, and a's in b's.
        let conflict = [(a, c.b_in_a), (b, c.a_in_b)]
            .into_iter()
            .filter(|(_, t)| {
                t.violate_m >= self.params.min_violation_m
                    && t.violation_ratio() > self.params.min_violation_ratio
            })
            .max_by(|x, y| x.1.violate_m.total_cmp(&y.1.violate_m))
            .map(|(seer, t)| Conflict {
                a,
                b,
                seer,
                violate_m: t.violate_m,
                ratio: t.violation_ratio(),
            });
        if let Some(conflict) = conflict {
            Verdict::Conflict(conflict)
        } else if c.agreeing_m() >= self.register.decision.min_agreeing_m
            && c.violation_ratio() <= self.register.consistency.max_violation_ratio
        {
            Verdict::Confirms
        } else {
            Verdict::Neutral
        }
    }
}

/// One cut of step 2: the kept edges between a subtree and the rest of the map.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Cut {
    /// The kept edges crossing it, ascending.
    pub edges: Vec<usize>,
    /// The conflicts it separates [-] …
    pub conflicts: usize,
    /// … the worst of them.
    pub worst: Conflict,
}

/// Step 2: the cuts that separate every conflict, most conflicts first, but none of a link that
/// `outvoting` pairs per conflict confirm. `tree` (edge indices) must be a spanning tree of the
/// placed sensors, `forest` it hung from the reference, `keep` the kept edges.
pub(super) fn cuts(
    edges: &[Edge],
    forest: &RootedForest,
    tree: &[usize],
    keep: &[usize],
    conflicts: &[Conflict],
    confirms: &[(usize, usize)],
    outvoting: usize,
) -> Vec<Cut> {
    // The sensor below each tree edge (its end farther from the root).
    let child = |k: usize| {
        let e = &edges[k];
        if forest.parent[e.to] == Some((e.from, k)) {
            e.to
        } else {
            e.from
        }
    };
    let mut keep = keep.to_vec();
    // Every open conflict with the tree edges between its two sensors.
    // The tree edges between two sensors; `None` when they are not on one tree.
    let between = |a: usize, b: usize| -> Option<Vec<usize>> {
        Some(forest.path(a, b)?.into_iter().map(|(_, k)| k).collect())
    };
    let mut open: Vec<(Conflict, Vec<usize>)> = conflicts
        .iter()
        .filter_map(|c| Some((*c, between(c.a, c.b)?)))
        .collect();
    // Every pair that confirms its map pose with the tree edges between its two sensors.
    let mut held: Vec<Vec<usize>> = confirms
        .iter()
        .filter_map(|&(a, b)| between(a, b))
        .collect();
    let mut cuts = Vec::new();
    loop {
        let mut count = vec![0usize; edges.len()];
        for (_, path) in &open {
            for &k in path {
                count[k] += 1;
            }
        }
        let mut support = vec![0usize; edges.len()];
        for path in &held {
            for &k in path {
                support[k] += 1;
            }
        }
        // Conflicts per pair holding the split: those that confirm it, and the kept edges across
        // it (the tree edge among them), each a registration that matched at that relative pose
        // and passed the vote and the loops. A wrong link is held by itself and little else.
        let blame = |k: usize, kept_across: usize| {
            count[k] as f64 / (support[k] as f64 + kept_across as f64)
        };
        // Each tree edge between open conflicts: the kept edges across its split and their
        // total confidence. The most blame wins, then the most conflicts, then the least
        // confidence, then the lower child sensor.
        let best = tree
            .iter()
            .copied()
            .filter(|&k| count[k] > 0 && support[k] < outvoting.saturating_mul(count[k]))
            .map(|k| {
                let below = subtree(forest, child(k));
                let mut across: Vec<usize> = keep
                    .iter()
                    .copied()
                    .filter(|&j| below[edges[j].from] != below[edges[j].to])
                    .collect();
                across.sort_unstable();
                let confidence: f64 = across.iter().map(|&j| edges[j].confidence).sum();
                (k, across, confidence)
            })
            .max_by(|(a, across_a, conf_a), (b, across_b, conf_b)| {
                blame(*a, across_a.len())
                    .total_cmp(&blame(*b, across_b.len()))
                    .then(count[*a].cmp(&count[*b]))
                    .then(conf_b.total_cmp(conf_a))
                    .then(child(*b).cmp(&child(*a)))
            });
        let Some((k, across, _)) = best else {
            break;
        };
        let Some(&(worst, _)) = open.iter().find(|(_, path)| path.contains(&k)) else {
            break;
        };
        keep.retain(|j| across.binary_search(j).is_err());
        cuts.push(Cut {
            edges: across,
            conflicts: count[k],
            worst,
        });
        open.retain(|(_, path)| !path.contains(&k));
        held.retain(|path| !path.contains(&k));
    }
    cuts
}

/// Which sensors lie in the subtree of `top` (`top` included).
fn subtree(forest: &RootedForest, top: usize) -> Vec<bool> {
    let mut below = vec![false; forest.parent.len()];
    below[top] = true;
    // Breadth-first order: every parent comes before its children.
    for &v in &forest.order {
        if let Some((parent, _)) = forest.parent[v] {
            below[v] |= below[parent];
        }
    }
    below
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::tree::tests::edge;

    /// [`cuts`] of a tree hung from 0 over `n` sensors, at the default outvoting.
    fn cuts_from_0(
        n: usize,
        edges: &[Edge],
        tree: &[usize],
        keep: &[usize],
        conflicts: &[Conflict],
        confirms: &[(usize, usize)],
    ) -> Vec<Cut> {
        let forest = RootedForest::new(n, edges, tree, 0);
        let outvoting = VerifyParams::default().outvoting_confirmations;
        cuts(edges, &forest, tree, keep, conflicts, confirms, outvoting)
    }

    fn conflict(a: usize, b: usize) -> Conflict {
        Conflict {
            a,
            b,
            seer: a,
            violate_m: 1.5,
            ratio: 0.5,
        }
    }

    /// 0 — 1 — 2, 1 — 3 — 4 — 5 as the tree; 2 — 4 a kept loop; 0 the root.
    fn graph() -> (Vec<Edge>, Vec<usize>, Vec<usize>) {
        let edges = vec![
            edge(0, 1, 0.9), // 0
            edge(1, 2, 0.8), // 1
            edge(1, 3, 0.7), // 2
            edge(3, 4, 0.3), // 3: the wrong link
            edge(4, 5, 0.8), // 4
            edge(2, 4, 0.2), // 5: a loop through the wrong group
        ];
        (edges, vec![0, 1, 2, 3, 4], vec![0, 1, 2, 3, 4, 5])
    }

    #[test]
    fn the_link_between_most_conflicts_is_cut_with_its_loops() {
        let (edges, tree, keep) = graph();
        // The group {4, 5} contradicts 0, 1 and 2; 3 is its neighbour and agrees.
        let conflicts = [
            conflict(0, 4),
            conflict(1, 5),
            conflict(2, 4),
            conflict(0, 5),
        ];
        let cuts = cuts_from_0(6, &edges, &tree, &keep, &conflicts, &[]);
        assert_eq!(cuts.len(), 1, "{cuts:?}");
        // Both 1 — 3 and 3 — 4 lie between all four; the tie goes to the split with less
        // confidence across it: 3 — 4 and the loop 2 — 4 (0.5) rather than 1 — 3 and 2 — 4 (0.9).
        assert_eq!(cuts[0].edges, vec![3, 5]);
        assert_eq!(cuts[0].conflicts, 4);
    }

    #[test]
    fn separate_conflicts_get_separate_cuts_and_unplaced_sensors_none() {
        let (edges, tree, keep) = graph();
        // 5 against 3 (across 4 — 5 or 3 — 4) and 2 against 0 (across 0 — 1 or 1 — 2); 0 sees 3
        // and 4 where the map puts them.
        let conflicts = [conflict(3, 5), conflict(0, 2), conflict(0, 6)];
        let confirms = [(0, 3), (0, 4)];
        let mut edges = edges;
        edges.push(edge(6, 7, 0.5)); // 6 is not on the tree: its conflict is skipped
        let cuts = cuts_from_0(8, &edges, &tree, &keep, &conflicts, &confirms);
        let cut: Vec<Vec<usize>> = cuts.iter().map(|c| c.edges.clone()).collect();
        // Each the split fewer pairs hold: 4 — 5 alone holds 5 (1 / 1), while 3 — 4's split is
        // held by it, the loop 2 — 4 and 0's confirmation of 4 (1 / 3); then 1 — 2 and the loop
        // 2 — 4 hold 2 (1 / 2), while 0 — 1's split is held by it and both confirmations (1 / 3).
        assert_eq!(cut, vec![vec![4], vec![1, 5]]);
        assert!(cuts.iter().all(|c| c.conflicts == 1));
        // Without the confirmations the reference's lone link is the weaker: 0 — 1 alone holds
        // everything else to 0, against the two pairs holding 2. It is cut, and nothing but the
        // reference stays placed (the map then says the reference has no reliable pair).
        let bare = cuts_from_0(8, &edges, &tree, &keep, &conflicts, &[]);
        let cut: Vec<Vec<usize>> = bare.iter().map(|c| c.edges.clone()).collect();
        assert_eq!(cut, vec![vec![4], vec![0]]);
    }

    #[test]
    fn true_poses_have_no_conflict_and_a_misplaced_sensor_has() {
        use crate::map::{prepare_scans, simulate_site, SimulateOptions};
        use crate::sim::WorldKind;
        let sim = simulate_site(&WorldKind::Floor.scenario(), &SimulateOptions::default());
        let register = RegisterParams::default();
        let prepared = prepare_scans(&sim.site, &sim.scans, &register);
        let params = VerifyParams::default();
        let mut verifier = Verifier::new(&prepared, &register, &params);
        let mut world: Vec<Option<Pose2>> =
            sim.world_from_sensor.iter().copied().map(Some).collect();
        assert_eq!(verifier.conflicts(&world), Vec::new());
        // Sensor 3 two metres along its own x axis and turned a right angle.
        world[3] = world[3].map(|p| p * Pose2::new(2.0, 0.0, 90f64.to_radians()));
        let conflicts = verifier.conflicts(&world);
        assert!(!conflicts.is_empty());
        assert!(
            conflicts.iter().all(|c| c.a == 3 || c.b == 3),
            "{conflicts:?}"
        );
        assert!(
            conflicts
                .iter()
                .all(|c| c.violate_m >= params.min_violation_m
                    && c.ratio > params.min_violation_ratio)
        );
        // Worst first.
        assert!(conflicts
            .windows(2)
            .all(|w| w[0].violate_m >= w[1].violate_m));
        // Back at the truth, the cache answers for the pairs that did not move.
        world[3] = Some(sim.world_from_sensor[3]);
        assert_eq!(verifier.conflicts(&world), Vec::new());
    }

    #[test]
    fn a_link_enough_pairs_confirm_outvotes_one_conflict() {
        // 0 — 1 — 2, and 3…22 hung from 0, each confirming 2 where the map puts it: 20 pairs
        // confirm both links between 0 and 2 against their one conflict.
        let mut edges = vec![edge(0, 1, 0.9), edge(1, 2, 0.8)];
        edges.extend((3..23).map(|k| edge(0, k, 0.5)));
        let tree: Vec<usize> = (0..edges.len()).collect();
        let forest = RootedForest::new(23, &edges, &tree, 0);
        let conflicts = [conflict(0, 2)];
        let confirms: Vec<(usize, usize)> = (3..23).map(|k| (2, k)).collect();
        let cut = |confirms: &[(usize, usize)], outvoting| {
            cuts(
                &edges, &forest, &tree, &tree, &conflicts, confirms, outvoting,
            )
        };
        assert_eq!(cut(&confirms, 20), Vec::new());
        // One pair fewer, or a higher bar, and the less trusted link goes.
        for c in [cut(&confirms[1..], 20), cut(&confirms, 21)] {
            assert_eq!(c.len(), 1, "{c:?}");
            assert_eq!((c[0].edges.clone(), c[0].conflicts), (vec![1], 1));
        }
    }

    #[test]
    fn a_split_that_matched_pairs_cross_is_not_cut_for_the_wrong_link_beside_it() {
        // 0 — 1 — 2 — 3 and 0 — 4 — {5, 6} as the tree, 0 the root, 1 — 2 the wrong link: {2, 3}
        // is misplaced and contradicts {5, 6}. Three pairs confirm the wrong link (the misplaced
        // group agrees with 0 and 1 here and there: a row of alike offices), two the right link
        // 0 — 4; but three kept loops (1 — 5, 1 — 6, 0 — 5) cross 0 — 4's split, none the wrong
        // link's.
        let edges = vec![
            edge(0, 1, 0.9), // 0
            edge(1, 2, 0.3), // 1: the wrong link
            edge(2, 3, 0.8), // 2
            edge(0, 4, 0.8), // 3
            edge(4, 5, 0.8), // 4
            edge(4, 6, 0.8), // 5
            edge(1, 5, 0.5), // 6: loops
            edge(1, 6, 0.5), // 7
            edge(0, 5, 0.5), // 8
        ];
        let tree = vec![0, 1, 2, 3, 4, 5];
        let keep: Vec<usize> = (0..edges.len()).collect();
        let conflicts = [conflict(3, 5), conflict(3, 6), conflict(2, 5)];
        let confirms = [(2, 0), (3, 0), (3, 1), (5, 0), (6, 0)];
        // Per holder: 3 / (3 + 1) across the wrong link, 3 / (2 + 4) across 0 — 4, 3 / (2 + 3)
        // across 0 — 1.
        let held = cuts_from_0(7, &edges, &tree, &keep, &conflicts, &confirms);
        assert_eq!(held[0].edges, vec![1], "{held:?}");
        assert_eq!(held[0].conflicts, 3);
        // Without the loops every split is held by its tree edge alone, and a right link goes
        // first (3 / (2 + 1) across 0 — 1 and 0 — 4, against 3 / (3 + 1)).
        let bare = cuts_from_0(7, &edges, &tree, &tree, &conflicts, &confirms);
        assert_ne!(bare[0].edges, vec![1], "{bare:?}");
    }

    #[test]
    fn a_split_that_pairs_confirm_is_not_cut_for_the_wrong_link_above_it() {
        // 0 — 1 — 2 — 3 — 4 — 5 as the tree, 0 the root, 1 — 2 the wrong link: {2, 3, 4, 5} is
        // misplaced as a whole. {4, 5} contradict 0 and 1; two pairs inside the group
        // contradict each other a little (a passer-by, a slide), so 3 — 4 lies between six
        // conflicts and the wrong link between four. But 3 — 4 is held by pairs that confirm
        // it (3 — 4, 2 — 5), the wrong link by none.
        let edges = vec![
            edge(0, 1, 0.9), // 0
            edge(1, 2, 0.3), // 1: the wrong link
            edge(2, 3, 0.8), // 2
            edge(3, 4, 0.8), // 3
            edge(4, 5, 0.8), // 4
        ];
        let tree = vec![0, 1, 2, 3, 4];
        let conflicts = [
            conflict(0, 4),
            conflict(1, 4),
            conflict(0, 5),
            conflict(1, 5),
            conflict(2, 4),
            conflict(3, 5),
        ];
        let confirms = [(2, 3), (3, 4), (2, 5), (4, 5)];
        // By conflicts alone the right link goes.
        let by_count = cuts_from_0(6, &edges, &tree, &tree, &conflicts, &[]);
        assert_eq!(by_count[0].edges, vec![3], "{by_count:?}");
        assert_eq!(by_count[0].conflicts, 6);
        // Per confirmation: 6 / (2 + 1) across 3 — 4, 4 / (0 + 1) across the wrong link.
        let by_blame = cuts_from_0(6, &edges, &tree, &tree, &conflicts, &confirms);
        assert_eq!(by_blame[0].edges, vec![1], "{by_blame:?}");
        assert_eq!(by_blame[0].conflicts, 4);
    }
}
