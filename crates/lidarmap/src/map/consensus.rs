//! Consensus: which pairwise registrations agree on where each sensor is, decided by a vote at
//! every sensor before any cycle is tested.
//!
//! Inputs: `n` sensors, the pairwise [`Edge`]s with their floored covariances as
//! [`UncertainPose`]s (`None` for an edge not to use), and the χ² threshold of the cycle check.
//! Output: the edges the consensus rejects, each with the sensor where it lost the vote and how
//! far off it put that sensor.
//!
//! Why: a wrong registration that happens to agree with another wrong one (a small alcove that
//! looks like three places of a floor, say) breaks many cycles of the right edges around it, and a
//! greedy "drop the edge on the most broken cycles" then blames the right edges. Seen on a
//! simulated 50-sensor floor: 15 wrong pairs at one sensor, in clusters of 2–3 that agree with
//! each other, against 6 right pairs that agree on one pose; the cycle rounds dropped the right
//! ones and 45 sensors came out off. The right edges at a sensor agree on one pose; wrong ones
//! scatter. So let the edges vote, sensor by sensor.
//!
//! 1. Grow a placement from a seed sensor, pose I. Every edge from a placed sensor u to an
//!    unplaced v predicts v's pose, world_from_v = world_from_u · u_from_v, with covariance by
//!    compounding ([`UncertainPose::compose`]).
//! 2. Two predictions of v agree when their difference e = (Δx, Δy, wrap Δθ) has
//!    eᵀ(Σ₁ + Σ₂)⁻¹e ≤ the χ² threshold. The support of a prediction is the total confidence of
//!    the predictions that agree with it (itself included); the winning cluster is the agreeing
//!    set of the best-supported one, and its margin is its support minus the best support among
//!    the predictions outside it.
//! 3. Place next the sensor whose vote is safest: the largest margin minus the confidence of its
//!    edges to sensors not yet placed (which could still overturn the vote). Ties: the larger
//!    support, then the lower index. It goes to the confidence-weighted mean of its winning
//!    cluster (covariance: that of the cluster's most trusted member); the predictions outside
//!    the cluster are rejected.
//! 4. When no unplaced sensor has a prediction, the component is done.
//! 5. Every placed sensor but the seed is voted on again, with the predictions of all its
//!    placed neighbours, and moved to its winning cluster when that has more support (by 5 %)
//!    than the pose it was given, until none moves; then every edge is judged against the
//!    final poses at the later-placed of its sensors. A sensor placed on two wrong pairs that
//!    agree, before its right pairs' sensors were placed (their own votes undecided), moves (a
//!    simulated 50-sensor yujin-office site: one sensor 3.0 m and 178° off, its right pairs
//!    rejected at six of its neighbours).
//!
//! Every sensor of a component is tried as the seed; the growth that accepts the most total
//! confidence wins (ties: the lower seed), as a wrong seed edge would cost its growth the edges
//! that contradict it.
//!
//! Every edge is judged once, when its second sensor is placed (again after a move of step 5).
//! The accepted edges still go through the cycle rounds
//! ([`check_cycles`](super::cycles::check_cycles)): agreement of two predictions at one sensor
//! is weaker than a consistent cycle through the final forest, and a rejected edge gets its
//! second chance there.
//!
//! Complexity: per seed, every pair of predictions at a sensor is tested once, O(Σᵥ deg(v)²),
//! and each placement re-decides only the sensors that gained a prediction, O(deg(v)²) each; n
//! seeds in all, O(n · Σᵥ deg(v)²) ≈ 50 · 20,000 tests for a 50-sensor site. Each round of step
//! 5 tests them all again, O(Σᵥ deg(v)²) per seed and round, at most n rounds (in `bench map`
//! the part after the pairs takes 0.03–0.26 s on the 50-sensor sites, level and tilted; 0.04–0.24
//! s before it).

use super::cycles::{measured_from, UncertainPose};
use super::pose_graph::Edge;
use super::tree::components;
use crate::geometry::{angle_diff, Pose2};
use nalgebra::Vector3;
use std::cmp::Ordering;

/// An edge the consensus left out.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Rejection {
    /// The edge.
    pub edge: usize,
    /// The sensor whose vote it lost.
    pub sensor: usize,
    /// Where it put that sensor, relative to where the winners placed it: distance [m] and
    /// heading difference [rad].
    pub off: (f64, f64),
    /// Edges in the winning cluster [-].
    pub winners: usize,
    /// Their total confidence [-].
    pub support: f64,
}

/// The edges that lose the vote at their sensor in the best growth of each component (see the
/// module docs), in edge order.
pub(super) fn consensus(
    n: usize,
    edges: &[Edge],
    measured: &[Option<UncertainPose>],
    chi2_threshold: f64,
) -> Vec<Rejection> {
    let mut incident = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate() {
        if measured[k].is_some() {
            incident[e.from].push(k);
            incident[e.to].push(k);
        }
    }
    let sites = Sites {
        edges,
        measured,
        incident: &incident,
        chi2_threshold,
    };
    let usable: Vec<usize> = (0..edges.len())
        .filter(|&k| measured[k].is_some())
        .collect();
    let mut members = vec![Vec::new(); n];
    for (v, id) in components(n, edges, &usable).into_iter().enumerate() {
        if !incident[v].is_empty() {
            members[id].push(v);
        }
    }
    let mut rejected = Vec::new();
    for component in members.iter().filter(|m| !m.is_empty()) {
        let best = component
            .iter()
            .map(|&seed| sites.grow(seed))
            .reduce(|best, g| if g.accepted > best.accepted { g } else { best });
        rejected.extend(best.map(|g| g.rejected).unwrap_or_default());
    }
    rejected.sort_by_key(|r| r.edge);
    rejected
}

/// The graph the growths walk.
struct Sites<'a> {
    edges: &'a [Edge],
    measured: &'a [Option<UncertainPose>],
    /// The usable edges at every sensor.
    incident: &'a [Vec<usize>],
    chi2_threshold: f64,
}

/// The outcome of one growth.
struct Growth {
    /// Total confidence of the accepted edges [-].
    accepted: f64,
    rejected: Vec<Rejection>,
}

/// The predictions of one unplaced sensor's pose.
#[derive(Default)]
struct Votes {
    /// (edge, predicted world_from_sensor) in arrival order.
    predictions: Vec<(usize, UncertainPose)>,
    /// `agree[i * stride + j]`: predictions i and j agree; `stride` = the sensor's degree.
    agree: Vec<bool>,
    stride: usize,
    /// The current decision, `None` until recomputed after a new prediction.
    decision: Option<Decision>,
}

/// The vote's outcome at one sensor.
#[derive(Clone, Copy)]
struct Decision {
    /// The best-supported prediction.
    leader: usize,
    support: f64,
    margin: f64,
}

impl Sites<'_> {
    fn other(&self, k: usize, u: usize) -> usize {
        let e = &self.edges[k];
        if e.from == u {
            e.to
        } else {
            e.from
        }
    }

    /// Steps 1–3 from `seed`.
    fn grow(&self, seed: usize) -> Growth {
        let n = self.incident.len();
        let mut placed = vec![false; n];
        let mut votes: Vec<Votes> = (0..n).map(|_| Votes::default()).collect();
        // The confidence of each sensor's edges to sensors not yet placed.
        let mut pending: Vec<f64> = (0..n)
            .map(|v| {
                self.incident[v]
                    .iter()
                    .map(|&k| self.edges[k].confidence)
                    .sum()
            })
            .collect();
        let mut growth = Growth {
            accepted: 0.0,
            rejected: Vec::new(),
        };
        let mut next = Some((
            seed,
            UncertainPose {
                target_from_source: Pose2::IDENTITY,
                covariance: nalgebra::Matrix3::zeros(),
            },
        ));
        let mut world: Vec<Option<UncertainPose>> = vec![None; n];
        let mut order = Vec::with_capacity(n);
        while let Some((u, world_from_u)) = next {
            placed[u] = true;
            world[u] = Some(world_from_u);
            order.push(u);
            for &k in &self.incident[u] {
                let v = self.other(k, u);
                if placed[v] {
                    continue;
                }
                pending[v] -= self.edges[k].confidence;
                if let Some(predicted) = self.predicted(k, u, &world_from_u) {
                    self.add_vote(&mut votes[v], v, k, predicted);
                }
            }
            next = self.choose(&mut votes, &placed, &pending).map(|v| {
                let world_from_v = self.settle(&votes[v], v, &mut growth);
                (v, world_from_v)
            });
        }
        if self.revote(&mut world, seed) {
            growth = self.judged(&world, &order);
        }
        growth
    }

    /// The pose edge `k` predicts for its other end, from its end `u` placed at `world_from_u`;
    /// `None` for an edge not to use.
    fn predicted(&self, k: usize, u: usize, world_from_u: &UncertainPose) -> Option<UncertainPose> {
        let u_from_other = measured_from(self.edges, self.measured, k, u)?;
        Some(world_from_u.compose(&u_from_other))
    }

    /// The predictions of `v` from its edges to the sensors placed in `world` (those `keep`
    /// accepts).
    fn predictions(
        &self,
        world: &[Option<UncertainPose>],
        v: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Votes {
        let mut votes = Votes::default();
        for &k in &self.incident[v] {
            let u = self.other(k, v);
            let Some(world_from_u) = world[u].filter(|_| keep(u)) else {
                continue;
            };
            if let Some(predicted) = self.predicted(k, u, &world_from_u) {
                self.add_vote(&mut votes, v, k, predicted);
            }
        }
        votes
    }

    /// Step 5: every placed sensor but the seed voted on again, with the predictions of all its
    /// placed neighbours, until none moves; true when one did. A sensor placed early on the
    /// predictions of a few neighbours (two wrong pairs that agree, its right ones still to
    /// sensors not placed) moves to the pose its edges agree on most once they are all in. Each
    /// move raises the total confidence of the edges that agree with the placement, so it ends.
    fn revote(&self, world: &mut [Option<UncertainPose>], seed: usize) -> bool {
        let mut moved_any = false;
        for _ in 0..world.len() {
            let mut moved = false;
            for v in 0..world.len() {
                let Some(world_from_v) = world[v].filter(|_| v != seed) else {
                    continue;
                };
                let votes = self.predictions(world, v, |_| true);
                if votes.predictions.is_empty() {
                    continue;
                }
                let current = self.support_of(&votes, &world_from_v);
                let decision = self.decide(&votes);
                if decision.support < REVOTE_FACTOR * current {
                    continue;
                }
                let moved_to = self.cluster_pose(&votes, &decision);
                // Judged at the pose it would take, as every edge is in the end.
                if self.support_of(&votes, &moved_to)
                    >= REVOTE_FACTOR * current.max(f64::MIN_POSITIVE)
                {
                    world[v] = Some(moved_to);
                    moved = true;
                }
            }
            moved_any |= moved;
            if !moved {
                break;
            }
        }
        moved_any
    }

    /// The total confidence of the predictions in `votes` that agree with `pose`.
    fn support_of(&self, votes: &Votes, pose: &UncertainPose) -> f64 {
        votes
            .predictions
            .iter()
            .filter(|(_, p)| agree(p, pose, self.chi2_threshold))
            .map(|(k, _)| self.edges[*k].confidence)
            .sum()
    }

    /// The growth's verdicts on its final placement: each edge judged at the later-placed of its
    /// sensors (in `order`), accepted when its prediction agrees with where that sensor is.
    fn judged(&self, world: &[Option<UncertainPose>], order: &[usize]) -> Growth {
        let mut rank = vec![usize::MAX; world.len()];
        for (i, &v) in order.iter().enumerate() {
            rank[v] = i;
        }
        let mut growth = Growth {
            accepted: 0.0,
            rejected: Vec::new(),
        };
        for &v in order {
            let Some(world_from_v) = world[v] else {
                continue;
            };
            let votes = self.predictions(world, v, |u| rank[u] < rank[v]);
            let agreeing: Vec<bool> = votes
                .predictions
                .iter()
                .map(|(_, p)| agree(p, &world_from_v, self.chi2_threshold))
                .collect();
            let winners = agreeing.iter().filter(|&&a| a).count();
            let support: f64 = votes
                .predictions
                .iter()
                .zip(&agreeing)
                .filter(|(_, &a)| a)
                .map(|((k, _), _)| self.edges[*k].confidence)
                .sum();
            growth.accepted += support;
            for ((k, predicted), _) in votes.predictions.iter().zip(&agreeing).filter(|(_, &a)| !a)
            {
                growth.rejected.push(Rejection {
                    edge: *k,
                    sensor: v,
                    off: predicted
                        .target_from_source
                        .distance_to(&world_from_v.target_from_source),
                    winners,
                    support,
                });
            }
        }
        growth
    }

    /// Adds a prediction and its agreement with the earlier ones; the decision must be redone.
    fn add_vote(&self, votes: &mut Votes, v: usize, edge: usize, predicted: UncertainPose) {
        let degree = self.incident[v].len();
        if votes.stride == 0 {
            votes.stride = degree;
            votes.agree = vec![false; degree * degree];
        }
        let j = votes.predictions.len();
        for i in 0..j {
            let agree = agree(&votes.predictions[i].1, &predicted, self.chi2_threshold);
            votes.agree[i * votes.stride + j] = agree;
            votes.agree[j * votes.stride + i] = agree;
        }
        votes.agree[j * votes.stride + j] = true;
        votes.predictions.push((edge, predicted));
        votes.decision = None;
    }

    /// Step 3: the unplaced sensor with the safest vote; `None` when none has a prediction.
    fn choose(&self, votes: &mut [Votes], placed: &[bool], pending: &[f64]) -> Option<usize> {
        let mut best: Option<(usize, f64, f64)> = None;
        for v in 0..votes.len() {
            if placed[v] || votes[v].predictions.is_empty() {
                continue;
            }
            let decision = match votes[v].decision {
                Some(d) => d,
                None => {
                    let d = self.decide(&votes[v]);
                    votes[v].decision = Some(d);
                    d
                }
            };
            let safety = decision.margin - pending[v];
            let better = best.is_none_or(|(_, s, support)| match safety.total_cmp(&s) {
                Ordering::Equal => decision.support > support,
                order => order == Ordering::Greater,
            });
            if better {
                best = Some((v, safety, decision.support));
            }
        }
        best.map(|(v, _, _)| v)
    }

    /// Step 2 at one sensor.
    fn decide(&self, votes: &Votes) -> Decision {
        let p = votes.predictions.len();
        let confidence = |i: usize| self.edges[votes.predictions[i].0].confidence;
        let agrees = |i: usize, j: usize| votes.agree[i * votes.stride + j];
        let support_among = |i: usize, keep: &dyn Fn(usize) -> bool| -> f64 {
            (0..p)
                .filter(|&j| keep(j) && agrees(i, j))
                .map(confidence)
                .sum()
        };
        let mut leader = 0;
        let mut support = f64::NEG_INFINITY;
        for i in 0..p {
            let s = support_among(i, &|_| true);
            if s > support {
                (leader, support) = (i, s);
            }
        }
        let outside = |j: usize| !agrees(leader, j);
        let rival = (0..p)
            .filter(|&i| outside(i))
            .map(|i| support_among(i, &outside))
            .fold(0.0, f64::max);
        Decision {
            leader,
            support,
            margin: support - rival,
        }
    }

    /// Places sensor `v` at its winning cluster's weighted mean, accepting the cluster and
    /// rejecting the rest; returns world_from_v.
    fn settle(&self, votes: &Votes, v: usize, growth: &mut Growth) -> UncertainPose {
        let decision = votes.decision.unwrap_or_else(|| self.decide(votes));
        let in_cluster = |j: usize| votes.agree[decision.leader * votes.stride + j];
        let world_from_v = self.cluster_pose(votes, &decision);
        let mut winners = 0;
        for (j, (k, _)) in votes.predictions.iter().enumerate() {
            if in_cluster(j) {
                winners += 1;
                growth.accepted += self.edges[*k].confidence;
            }
        }
        for (j, (k, predicted)) in votes.predictions.iter().enumerate() {
            if in_cluster(j) {
                continue;
            }
            let off = predicted
                .target_from_source
                .distance_to(&world_from_v.target_from_source);
            growth.rejected.push(Rejection {
                edge: *k,
                sensor: v,
                off,
                winners,
                support: decision.support,
            });
        }
        world_from_v
    }

    /// The confidence-weighted mean of `decision`'s winning cluster, with the covariance of its
    /// most trusted member.
    fn cluster_pose(&self, votes: &Votes, decision: &Decision) -> UncertainPose {
        let leader = decision.leader;
        let reference = votes.predictions[leader].1.target_from_source;
        let (mut sum_w, mut x, mut y, mut dtheta) = (0.0, 0.0, 0.0, 0.0);
        let mut trusted: Option<usize> = None;
        for (j, (k, predicted)) in votes.predictions.iter().enumerate() {
            if !votes.agree[leader * votes.stride + j] {
                continue;
            }
            let w = self.edges[*k].confidence.max(f64::MIN_POSITIVE);
            let p = predicted.target_from_source;
            sum_w += w;
            x += w * p.x;
            y += w * p.y;
            dtheta += w * angle_diff(p.theta, reference.theta);
            let confidence = |j: usize| self.edges[votes.predictions[j].0].confidence;
            if trusted.is_none_or(|t| confidence(j) > confidence(t)) {
                trusted = Some(j);
            }
        }
        // The leader agrees with itself: the cluster is never empty.
        let trusted = trusted.unwrap_or(leader);
        UncertainPose {
            target_from_source: Pose2::new(x / sum_w, y / sum_w, reference.theta + dtheta / sum_w),
            covariance: votes.predictions[trusted].1.covariance,
        }
    }
}

/// A sensor moves in the re-vote only when the pose it moves to has at least this many times the
/// support of the one it has [-]. Any factor above 1 makes each move raise the total confidence
/// of the edges that agree with the placement, so the re-vote ends; 5 % keeps rounding from
/// moving a sensor between two poses its pairs support alike. (The eleventh session's factor
/// of 2 kept a tilted sensor of `bench map --seed 3`'s floor-50 18.2 m off, turned 180°, on 7
/// wrong pairs of support 3.13 against 9 right ones of 3.40. The eleventh session's first
/// version, moving on any gain, oscillated; the pose a sensor would take is judged before it
/// moves, and the rounds are at most one per sensor.)
const REVOTE_FACTOR: f64 = 1.05;

/// Whether two predictions of one pose agree within the χ² threshold (step 2).
fn agree(a: &UncertainPose, b: &UncertainPose, chi2_threshold: f64) -> bool {
    let (pa, pb) = (a.target_from_source, b.target_from_source);
    let e = Vector3::new(pb.x - pa.x, pb.y - pa.y, angle_diff(pb.theta, pa.theta));
    (a.covariance + b.covariance)
        .cholesky()
        .is_some_and(|c| e.dot(&c.solve(&e)) <= chi2_threshold)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn a_sensor_placed_early_on_two_wrong_pairs_moves_once_its_right_pairs_are_in() {
        // The twin pairs of 3 and the wrong pairs of 1 lose; every right pair stands.
        assert_eq!(placed_on_a_twin(1.0), vec![2, 3, 7, 8, 9]);
    }

    #[test]
    fn a_sensor_moves_to_the_pose_its_pairs_support_more_even_by_a_little() {
        // Twin pairs of 1.4 each, 2.8 in all, against 3.0 for the right ones (7 % more): 3
        // still moves. (Moving only for twice the support, tilted floor-50 of `bench map --seed
        // 3` kept a sensor 18.2 m off, turned 180°, on 7 wrong pairs of 3.13 against 9 right of
        // 3.40.)
        assert_eq!(placed_on_a_twin(1.4), vec![2, 3, 7, 8, 9]);
        // More support for the twin: 3 stays on it, and its right pairs lose.
        assert_eq!(placed_on_a_twin(1.6), vec![7, 8, 9, 10, 11, 12]);
    }

    /// Sensor 3 placed on a twin by two pairs of `twin_confidence` each, against three right
    /// pairs of confidence 1.
    fn placed_on_a_twin(twin_confidence: f64) -> Vec<usize> {
        // The rejected edges. Sensors 0–6 on a 5 m grid. Sensor 3's pairs with 1 and 2 are a
        // twin turned 180°, and agree with each other; its pairs with 4, 5 and 6 are right, but
        // each of those has a wrong pair with 1 too, so their own votes are tied and 3 is placed
        // before them, on the twin. Voted again with every neighbour placed, 3 moves to where 4,
        // 5 and 6 say when they support that more than the twin pairs support the twin.
        let truth = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(5.0, 0.0, 0.0),
            Pose2::new(0.0, 5.0, 0.0),
            Pose2::new(5.0, 5.0, 0.0),
            Pose2::new(10.0, 5.0, 0.0),
            Pose2::new(5.0, 10.0, 0.0),
            Pose2::new(10.0, 10.0, 0.0),
        ];
        let twin_of_3 = Pose2::new(5.0, 5.5, std::f64::consts::PI);
        let edge = |from: usize, to: usize, world_from_to: Pose2, confidence: f64| Edge {
            from,
            to,
            from_to: truth[from].inverse() * world_from_to,
            covariance: Matrix3::from_diagonal_element(1e-4),
            confidence,
        };
        let edges = vec![
            edge(0, 1, truth[1], 2.0),
            edge(0, 2, truth[2], 2.0),
            edge(1, 3, twin_of_3, twin_confidence),
            edge(2, 3, twin_of_3, twin_confidence),
            edge(0, 4, truth[4], 1.0),
            edge(0, 5, truth[5], 1.0),
            edge(0, 6, truth[6], 1.0),
            edge(1, 4, Pose2::new(13.0, 2.0, 0.4), 1.0),
            edge(1, 5, Pose2::new(2.0, 13.0, -0.4), 1.0),
            edge(1, 6, Pose2::new(14.0, 6.0, 0.8), 1.0),
            edge(3, 4, truth[4], 1.0),
            edge(3, 5, truth[5], 1.0),
            edge(3, 6, truth[6], 1.0),
        ];
        let measured: Vec<Option<UncertainPose>> = edges
            .iter()
            .map(|e| {
                Some(UncertainPose {
                    target_from_source: e.from_to,
                    covariance: e.covariance,
                })
            })
            .collect();
        consensus(truth.len(), &edges, &measured, 16.27)
            .iter()
            .map(|r| r.edge)
            .collect()
    }
}
