//! Building the map: every sensor of a site placed in the reference sensor's frame from one scan
//! each, or reported not placed with the reason.
//!
//! Inputs: a [`Site`] (sensors, mountings, optional explicit tree), one [`Scan`] per sensor in
//! site order, [`SiteParams`]. Output: a [`MapResult`]: the [`MergedMap`] (placements
//! `world_from_sensor` with the world frame = the reference sensor's horizontal frame, and the
//! clouds), one [`PairReport`] per pair tried and the warnings.
//!
//! 1. Prepare every scan once: project with its mounting (eq. 16), drop floor hits (§4.1),
//!    extract features (§3.3). n scans, not n² preparations.
//! 2. Register every pair (i < j) in parallel ([`register_pairs`]), i_from_j. No pair is skipped:
//!    without poses the only cheap bound would be on scan content, and a 1,225-pair site (50
//!    sensors) stays tractable without one (see BENCHMARKS.md).
//! 3. Every `matched` pair with support ≥ `min_score` becomes an [`Edge`]: from = i, to = j,
//!    confidence = its support, covariance = the registration's (x, y, θ) covariance in i's frame.
//! 4. Check every loop ([`check_cycles`](super::cycles::check_cycles)): the pairs at each sensor
//!    vote on where it is, and an edge that loses the vote or breaks the cycles it lies on is
//!    dropped with the evidence; dropped edges that agree on how to join two groups of sensors
//!    the vote left apart are kept again.
//! 5. The tree. Without `[[pair]]`: the maximum-confidence spanning forest of the kept edges,
//!    hung from the reference. With `[[pair]]` (the method's explicit tree): exactly those pairs,
//!    in order; a pair that did not match or that the loop check dropped leaves its `to` — and
//!    everything placed through it — not placed, with the reason. The other kept edges are loops.
//! 6. Optimise every pose reached from the reference jointly over the kept edges ([`optimize`],
//!    SE(2) least squares), starting from the poses composed along the tree.
//! 7. The free-space check of the map ([`verify`](super::verify)): every pair of placed sensors,
//!    matched or not, at the relative pose the map gives it. Where some sensors' walls land in
//!    space others saw as empty, the tree link with the most such conflicts per pair that
//!    holds it (confirms the map across it, or matched across it) is cut, with the kept loops
//!    across the same split, and steps 4–7 run again
//!    without them (at most `map.verify.max_rounds` times; when the rounds run out with
//!    conflicts left, the sensors beyond the last cuts are not placed). A wrong pair that no
//!    loop can refute is caught here. A link that many pairs per conflict confirm is not cut;
//!    its conflict is warned about.
//! 8. A leaf its own pairs contradict is not placed (automatic tree only): a sensor held by one
//!    kept pair, with no loop through it, while another matched pair of it was dropped for
//!    placing it elsewhere, or while `leaf_witnesses` of its pairs that are no edge (ambiguous
//!    ones, by their answers) agree on one place elsewhere, more than give it its place. When
//!    that leaf is the reference, which cannot be left out, steps 4–8
//!    run again with its kept pair set aside, and the map that more pairs of placed sensors
//!    confirm is kept; when that is the first and no sensor but the kept pair's partner confirms
//!    the reference where it is, nothing else is placed in the reference's frame.
//! 9. Placements with their covariance and note; a sensor the kept edges do not connect to the
//!    reference is not placed, and its note says why (no pair matched, every pair dropped, or
//!    linked only to sensors that are themselves cut off). Each placed sensor's cloud: its
//!    points in the world frame at their true height z = h − d·cos θ·sin φ.
//!
//! A sensor is never placed at a guess: an unverified placement (one pair only, no loop through
//! it, nothing against it) is kept but warned about; one its other pairs contradict is not
//! placed.
//!
//! Complexity: n preparations + n(n−1)/2 registrations (the cost), then per round of step 7:
//! O(E·n) per cycle-check round, O((3n)³) per optimisation iteration, and the consistency tests
//! of the pairs whose relative pose moved (all n(n−1)/2 the first time, about 1 ms each).

use super::cycles::check_cycles_excluding;
use super::pose_graph::{
    initial_poses, optimize, CycleParams, CycleReport, Edge, EdgeUse, OptimizeParams, Optimized,
    PoseGraphError,
};
use super::site::{Site, SiteParams};
use super::tree::RootedForest;
use super::verify::{cuts, Conflict, Verifier, VerifyParams};
use super::{MergedMap, Placement, SensorCloud};
use crate::geometry::{Point, Pose2};
use crate::io::occupancy::OccupancyParams;
use crate::params::check_closed;
use crate::register::{
    prepare, register, register_near, PreparedScan, Region, RegisterParams, Registration, Status,
};
use crate::render::PngParams;
use crate::scan::{Scan, View};
use crate::ParamError;
use nalgebra::Matrix3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::atomic::{AtomicUsize, Ordering};
use thiserror::Error;

/// Parameters of the map beyond the pairwise registration: the `[map]` table of a site file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// Least support of a `matched` pair for it to enter the graph [-]. Larger: fewer, surer
    /// edges; more sensors left unplaced.
    pub min_score: f64,
    /// The loop check.
    pub cycles: CycleParams,
    /// The pose-graph optimisation.
    pub optimize: OptimizeParams,
    /// The free-space check of every pair of placed sensors at its map pose.
    pub verify: VerifyParams,
    /// The occupancy grid written as map.pgm + map.yaml.
    pub occupancy: OccupancyParams,
    /// The map.png picture.
    pub png: PngParams,
    /// The world frame's name in the ROS outputs (tf frame id and URDF link).
    pub world_frame: String,
    /// A sensor held by one kept pair, with no loop through it, is not placed when at least this
    /// many of its other pairs agree on one place for it elsewhere: pairs with a placed sensor,
    /// `ambiguous` ones too, each by its answer, none of them giving the sensor's place as its
    /// answer or an alternative, and more of them than give it that place (its kept pair
    /// counted) [-]. 0: off. An ambiguous pair alone says little, but three that agree on one
    /// place, from three sensors, outweigh one matched pair no loop confirms.
    pub leaf_witnesses: usize,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            min_score: 0.0,
            cycles: CycleParams::default(),
            optimize: OptimizeParams::default(),
            verify: VerifyParams::default(),
            occupancy: OccupancyParams::default(),
            png: PngParams::default(),
            world_frame: "map".into(),
            leaf_witnesses: 3,
        }
    }
}

impl MapParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_closed("min_score", self.min_score, 0.0, 1.0)?;
        self.cycles.validate()?;
        self.optimize.validate()?;
        self.verify.validate()?;
        self.occupancy.validate()?;
        self.png.validate()?;
        if self.world_frame.trim().is_empty() {
            return Err(ParamError {
                name: "world_frame",
                value: format!("{:?}", self.world_frame),
                reason: "must name a frame",
            });
        }
        Ok(())
    }
}

/// Why no map was built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BuildError {
    /// A parameter out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Not one scan per sensor.
    #[error("{scans} scans given for {sensors} sensors")]
    ScanCount {
        /// Sensors of the site.
        sensors: usize,
        /// Scans given.
        scans: usize,
    },
    /// The pose graph refused its input (only from non-finite registrations).
    #[error("pose graph: {0}")]
    PoseGraph(#[from] PoseGraphError),
}

/// How the map used a pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PairUse {
    /// An edge of the tree the first guess was composed along.
    Tree,
    /// A kept edge closing a consistent loop.
    Loop,
    /// Left out by the loop check (or malformed), with the evidence.
    Dropped(String),
    /// Not an edge: not matched, below `min_score`, or touching a sensor not placed (the reason,
    /// empty when the status says it).
    Unused(String),
}

impl fmt::Display for PairUse {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PairUse::Tree => f.write_str("tree"),
            PairUse::Loop => f.write_str("loop"),
            PairUse::Dropped(why) => write!(f, "dropped: {why}"),
            PairUse::Unused(why) if why.is_empty() => f.write_str("unused"),
            PairUse::Unused(why) => write!(f, "unused: {why}"),
        }
    }
}

/// One registered pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairReport {
    /// The first sensor's name (the frame the pose is in).
    pub a: String,
    /// The second sensor's name.
    pub b: String,
    /// The registration's verdict.
    pub status: Status,
    /// Its support [-].
    pub score: f64,
    /// Its overlap [-].
    pub overlap: f64,
    /// B's pose in A's frame, when the registration gave one.
    pub a_from_b: Option<Pose2>,
    /// How the map used it.
    pub use_: PairUse,
    /// Time the registration took [ms].
    pub time_ms: f64,
    /// The region it was searched in, from the sensors' rough poses; `None`: everywhere.
    pub near: Option<Region>,
}

/// The map and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct MapResult {
    /// Placements and clouds.
    pub map: MergedMap,
    /// The reference sensor (index into the placements).
    pub reference: usize,
    /// Every pair tried, (0, 1), (0, 2), …, (n − 2, n − 1).
    pub pairs: Vec<PairReport>,
    /// What a user should look at: unplaced or unverified sensors, dropped pairs.
    pub warnings: Vec<String>,
    /// χ² of the optimisation at the solution and the degrees of freedom 3·(edges − placed + 1).
    pub chi2: (f64, usize),
}

/// The registration of one pair of sensors (indices into the site's sensors, a < b).
#[derive(Debug, Clone, PartialEq)]
pub struct PairRegistration {
    /// The sensor whose frame the pose is in.
    pub a: usize,
    /// The other sensor.
    pub b: usize,
    /// The result, `a_from_b`.
    pub registration: Registration,
    /// The region it was searched in (both sensors had rough poses), or `None`: everywhere.
    pub near: Option<Region>,
}

/// Builds the map of a site from one scan per sensor (see the module docs); `progress(done,
/// total)` is called as pairs finish, from any thread.
pub fn build_map(
    site: &Site,
    scans: &[Scan],
    params: &SiteParams,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MapResult, BuildError> {
    params.validate()?;
    if scans.len() != site.sensors.len() {
        return Err(BuildError::ScanCount {
            sensors: site.sensors.len(),
            scans: scans.len(),
        });
    }
    // 1. Prepare every scan once, with its mounting.
    let prepared = prepare_scans(site, scans, &params.register);
    // 2. Register every pair in parallel.
    let near: Vec<Option<Region>> = site.sensors.iter().map(|s| s.near).collect();
    let registrations = register_pairs(&prepared, &params.register, &near, progress)?;
    // 3.–7. The graph, the loop check, the tree, the optimisation, the placements.
    assemble(site, scans, &prepared, &registrations, params)
}

/// Step 1: every scan (in site order) prepared once with its sensor's mounting (eq. 16, floor
/// removal §4.1, features §3.3), in parallel.
pub fn prepare_scans(site: &Site, scans: &[Scan], params: &RegisterParams) -> Vec<PreparedScan> {
    site.sensors
        .par_iter()
        .zip(scans)
        .map(|(s, scan)| prepare(scan, &s.mount(), params))
        .collect()
}

/// Registers every pair (a < b) of prepared scans in parallel, in the order (0, 1), (0, 2), …;
/// a pair whose sensors both have a rough pose in `near` (per sensor, or empty for none) only
/// within the region they allow ([`pair_region`](super::site::pair_region),
/// [`register_near`]).
pub fn register_pairs(
    prepared: &[PreparedScan],
    params: &RegisterParams,
    near: &[Option<Region>],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<PairRegistration>, ParamError> {
    params.validate()?;
    let n = prepared.len();
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect();
    let done = AtomicUsize::new(0);
    progress(0, pairs.len());
    pairs
        .par_iter()
        .map(|&(a, b)| {
            let rough = |i: usize| near.get(i).copied().flatten();
            let region = super::site::pair_region(rough(a), rough(b));
            let registration = match &region {
                Some(region) => register_near(&prepared[a], &prepared[b], params, region)?,
                None => register(&prepared[a], &prepared[b], params)?,
            };
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, pairs.len());
            Ok(PairRegistration {
                a,
                b,
                registration,
                near: region,
            })
        })
        .collect()
}

/// Steps 3–8 of the module docs from the pairs' registrations (any subset of the pairs, each at
/// most once, a < b).
pub fn assemble(
    site: &Site,
    scans: &[Scan],
    prepared: &[PreparedScan],
    registrations: &[PairRegistration],
    params: &SiteParams,
) -> Result<MapResult, BuildError> {
    params.validate()?;
    let n = site.sensors.len();
    if scans.len() != n || prepared.len() != n {
        return Err(BuildError::ScanCount {
            sensors: n,
            scans: if scans.len() != n {
                scans.len()
            } else {
                prepared.len()
            },
        });
    }
    // 3. Edges from the matched pairs, weighted by their support.
    let graph = Graph::new(n, registrations, params.map.min_score);
    let mut verifier = Verifier::new(prepared, &params.register, &params.map.verify);
    // 4.–8., and again the other way when the reference's pairs disagree.
    let outcome = place(
        site,
        &graph,
        registrations,
        &mut verifier,
        params,
        Vec::new(),
    )?;
    let (outcome, reference_note) =
        reconsider_reference(site, &graph, registrations, &mut verifier, params, outcome)?;
    let Outcome {
        report,
        plan,
        optimized,
        ..
    } = outcome;
    // 9. Placements, pair uses, clouds and warnings.
    let mut warnings: Vec<String> = reference_note
        .into_iter()
        .chain(isolated_reference(site, &graph, &report, &plan))
        .collect();
    if params.map.verify.enabled {
        let name = |i: usize| site.sensors[i].name.as_str();
        for c in verifier.test_all(&optimized.world_from_sensor).0 {
            warnings.push(format!(
                "{} and {} contradict each other where the map puts them: {}; but at least {} \
                 pairs per conflict confirm every link between them, so both stay placed: check \
                 what lies between them (a wall one of them sees edge-on, or something moved \
                 between the scans)",
                name(c.a),
                name(c.b),
                conflict_text(site, &c),
                params.map.verify.outvoting_confirmations,
            ));
        }
    }
    let placements = placements(
        site,
        registrations,
        &graph,
        &report,
        &plan,
        &optimized,
        &mut warnings,
    );
    let pairs = pair_reports(site, registrations, &graph, &report, &plan, &placements);
    let clouds = clouds(site, scans, &placements, &params.register);
    warn_about(&pairs, &optimized, params, &mut warnings);
    let placed = placements
        .iter()
        .filter(|p| p.world_from_sensor.is_some())
        .count();
    Ok(MapResult {
        map: MergedMap { placements, clouds },
        reference: site.reference,
        pairs,
        warnings,
        chi2: (
            optimized.final_chi2,
            3 * (optimized.edges_used + 1).saturating_sub(placed),
        ),
    })
}

/// Steps 4–8 for one set of edges excluded from the start.
struct Outcome {
    report: CycleReport,
    plan: Plan,
    optimized: Optimized,
    /// When the reference's only kept pair is contested by another matched pair of it: that
    /// kept edge and the warning.
    reference_doubt: Option<(usize, String)>,
}

/// Steps 4–8 of the module docs, with `cut` excluded from the start.
fn place(
    site: &Site,
    graph: &Graph,
    registrations: &[PairRegistration],
    verifier: &mut Verifier,
    params: &SiteParams,
    mut cut: Vec<(usize, String)>,
) -> Result<Outcome, BuildError> {
    let n = site.sensors.len();
    let root = site.reference;
    let set_aside: Vec<usize> = cut.iter().map(|(k, _)| *k).collect();
    let mut round = 0;
    let (mut report, mut plan, mut optimized) = loop {
        // 4. Check every loop (the vote at each sensor, then the cycles); drop what breaks them.
        let report = check_cycles_excluding(n, &graph.edges, &cut, &params.map.cycles)?;
        // 5. The tree: the given pairs, or the maximum-confidence forest.
        let plan = if site.pairs.is_empty() {
            Plan::automatic(&report)
        } else {
            Plan::explicit(site, graph, registrations, &report)
        };
        // 6. Optimise every pose reached from the reference over the kept edges.
        let initial = initial_poses(n, &graph.edges, &plan.tree, root);
        let optimized = optimize(
            n,
            &graph.edges,
            &plan.keep,
            &initial,
            root,
            &params.map.optimize,
        )?;
        // 7. Every pair of placed sensors at its map pose: cut the links that contradict free
        //    space, and go again.
        if !params.map.verify.enabled {
            break (report, plan, optimized);
        }
        let cuts = cuts_for_conflicts(
            site,
            graph,
            &plan,
            verifier,
            &optimized,
            params.map.verify.outvoting_confirmations,
        );
        if cuts.is_empty() {
            break (report, plan, optimized);
        }
        if round == params.map.verify.max_rounds {
            // Out of rounds with sensors still contradicting each other: what lies beyond the
            // cuts is not placed rather than placed against the evidence.
            let (mut report, mut plan, mut optimized) = (report, plan, optimized);
            unplace_beyond(
                site,
                &cuts,
                &mut report,
                &mut plan,
                &mut optimized,
                graph,
                round,
            );
            break (report, plan, optimized);
        }
        round += 1;
        cut.extend(cuts);
    };
    // 8. No leaf placed against its own evidence (automatic tree only: a given tree is followed).
    //    A leaf's lone edge bears on no other pose, so taking it out changes nothing else.
    //    The reference is the world frame and stays; the warning says what rests on its pair.
    let mut reference_doubt = None;
    if site.pairs.is_empty() {
        let contested = contested_leaves(
            site,
            graph,
            registrations,
            &report,
            &optimized,
            &set_aside,
            params,
        );
        for (leaf, k, why) in contested {
            let other = &site.sensors[graph.other(k, leaf)].name;
            if leaf == root {
                reference_doubt = Some((
                    k,
                    format!(
                        "the reference {}'s only kept pair ({other}) is {why}: every other \
                         sensor's place rests on that one pair; check it, or make another sensor \
                         the reference",
                        site.sensors[root].name
                    ),
                ));
                continue;
            }
            optimized.world_from_sensor[leaf] = None;
            optimized.covariance[leaf] = None;
            // Its edge had no residual (a leaf is free to sit where its one pair puts it), so the
            // χ² stands; its degrees of freedom go with it.
            optimized.edges_used = optimized.edges_used.saturating_sub(1);
            plan.keep.retain(|&j| j != k);
            plan.tree.retain(|&j| j != k);
            plan.unreached[leaf] = Some(format!("its only kept pair ({other}) is {why}"));
            report.edge_use[k] = EdgeUse::Dropped {
                reason: format!("{} not placed: {why}", site.sensors[leaf].name),
            };
        }
    }
    Ok(Outcome {
        report,
        plan,
        optimized,
        reference_doubt,
    })
}

/// When the reference's only kept pair is contested by another matched pair of it, which of the
/// two the map follows decides where every other sensor is, and nothing in the pairs says which
/// is right (no loop goes through the reference). So the map is built the other way too, that
/// pair set aside, and the one more pairs of placed sensors confirm at their map poses is kept,
/// provided it places as many sensors. Returns the outcome kept and the warning about the
/// reference. (On the demo's floor with tilted sensors, seed 9, the more trusted of the
/// reference's two pairs was 90° off and every other sensor came out 2.7–24 m off.)
fn reconsider_reference(
    site: &Site,
    graph: &Graph,
    registrations: &[PairRegistration],
    verifier: &mut Verifier,
    params: &SiteParams,
    outcome: Outcome,
) -> Result<(Outcome, Option<String>), BuildError> {
    let Some((k, note)) = outcome.reference_doubt.clone() else {
        return Ok((outcome, None));
    };
    if !params.map.verify.enabled {
        return Ok((outcome, Some(note)));
    }
    let root = site.reference;
    let name = |i: usize| site.sensors[i].name.as_str();
    let why = format!(
        "the reference {}'s pairs disagree, and the map without this one is confirmed by more \
         pairs of placed sensors",
        name(root)
    );
    // Taken before the other way is built: its tests replace the cached ones of pairs it moves.
    let confirms = verifier.test_all(&outcome.optimized.world_from_sensor).1;
    let this = confirms.len();
    let other = place(site, graph, registrations, verifier, params, vec![(k, why)])?;
    let that = verifier
        .test_all(&other.optimized.world_from_sensor)
        .1
        .len();
    let placed = |o: &Outcome| o.optimized.world_from_sensor.iter().flatten().count();
    if placed(&other) < placed(&outcome) || that <= this {
        return Ok(hold_or_detach(site, graph, &confirms, outcome, k, note));
    }
    let followed = graph
        .edges_at(root)
        .find(|j| other.plan.keep.contains(j))
        .map_or("its other pairs", |j| name(graph.other(j, root)));
    let note = format!(
        "the reference {}'s matched pairs disagree on where the rest is: the map follows {followed} \
         ({that} pairs of placed sensors confirm their map poses) rather than {} ({this}); check \
         it, or make another sensor the reference",
        name(root),
        name(graph.other(k, root)),
    );
    Ok((other, Some(note)))
}

/// The reference's kept pair `k` stands, its other way having lost. When some other sensor's scan
/// confirms the reference where that pair puts it (among `confirms`, the pairs of placed sensors
/// that would pass as a registration at their map poses), the map is kept with the warning
/// `note`. When none does, the reference is
/// held to the rest by that one pair's word against another's: it stays, as the world frame, and
/// nothing else is placed in its frame, the same as a leaf its own pairs contradict (step 8).
/// The pairs among the others are left as they were, so the warning about an isolated reference
/// names the sensor whose frame would place them. (On the demo's floor with tilted sensors, seed
/// 12, every pair of the reference was wrong and the 5 others placed came out up to 16.4 m off;
/// seed 5's reference, confirmed by a sensor it did not match, keeps its map.)
fn hold_or_detach(
    site: &Site,
    graph: &Graph,
    confirms: &[(usize, usize)],
    mut outcome: Outcome,
    k: usize,
    note: String,
) -> (Outcome, Option<String>) {
    let root = site.reference;
    let partner = graph.other(k, root);
    let confirmed = confirms
        .iter()
        .any(|&(a, b)| (a == root || b == root) && a != partner && b != partner);
    if confirmed {
        return (outcome, Some(note));
    }
    let name = |i: usize| site.sensors[i].name.as_str();
    let against: Vec<&str> = graph
        .edges_at(root)
        .filter(|&j| matches!(outcome.report.edge_use[j], EdgeUse::Dropped { .. }))
        .map(|j| name(graph.other(j, root)))
        .collect();
    let Outcome {
        report,
        plan,
        optimized,
        ..
    } = &mut outcome;
    report.edge_use[k] = EdgeUse::Dropped {
        reason: format!(
            "the reference {}'s only kept pair, contradicted by its other matched pairs ({}) and \
             confirmed by no other sensor's scan",
            name(root),
            name_list(&against)
        ),
    };
    report.kept.retain(|&j| j != k);
    // The reference's only kept edge: without it nothing else is reached. The kept edges among
    // the others stay, for the warning that names who would place them.
    let (_, beyond) = detach(site, graph, plan, optimized, &[k]);
    for i in beyond {
        plan.unreached[i] = Some(format!(
            "it would be placed in the reference's frame only through the reference's pair with \
             {}, which the reference's other matched pairs ({}) contradict and no other sensor's \
             scan confirms",
            name(partner),
            name_list(&against)
        ));
    }
    optimized.edges_used = 0;
    optimized.final_chi2 = 0.0;
    optimized.initial_chi2 = 0.0;
    let note = format!(
        "the reference {}'s matched pairs disagree on where the rest is ({} against {}), and no \
         other sensor's scan confirms the reference where its kept pair puts it: nothing else \
         is placed in its frame",
        name(root),
        name(partner),
        name_list(&against)
    );
    (outcome, Some(note))
}

/// The last round of step 7: the cut edges are dropped and every sensor they separate from the
/// reference is not placed (no re-attachment through other edges: that would need another round).
fn unplace_beyond(
    site: &Site,
    cuts: &[(usize, String)],
    report: &mut CycleReport,
    plan: &mut Plan,
    optimized: &mut Optimized,
    graph: &Graph,
    rounds: usize,
) {
    let edges: Vec<usize> = cuts.iter().map(|(k, _)| *k).collect();
    let (reached, beyond) = detach(site, graph, plan, optimized, &edges);
    for (k, why) in cuts {
        report.edge_use[*k] = EdgeUse::Dropped {
            reason: format!("{why} (the last round of the check: not re-tried)"),
        };
    }
    for i in beyond {
        plan.unreached[i] = Some(format!(
            "the free-space check cut its link to the reference in its last round ({rounds} \
             rounds of cutting ran out), and its place was not re-tried"
        ));
    }
    plan.keep
        .retain(|&k| reached[graph.edges[k].from] && reached[graph.edges[k].to]);
    optimized.edges_used = plan.keep.len();
}

/// `edges` taken out of the tree and the kept edges, and every sensor they leave unconnected to
/// the reference not placed. Returns which sensors the tree still reaches and those unplaced;
/// the reasons are the caller's.
fn detach(
    site: &Site,
    graph: &Graph,
    plan: &mut Plan,
    optimized: &mut Optimized,
    edges: &[usize],
) -> (Vec<bool>, Vec<usize>) {
    let n = site.sensors.len();
    plan.keep.retain(|k| !edges.contains(k));
    plan.tree.retain(|k| !edges.contains(k));
    let forest = RootedForest::new(n, &graph.edges, &plan.tree, site.reference);
    let reached: Vec<bool> = (0..n)
        .map(|i| forest.connected(site.reference, i))
        .collect();
    let beyond: Vec<usize> = (0..n)
        .filter(|&i| !reached[i] && optimized.world_from_sensor[i].is_some())
        .collect();
    for &i in &beyond {
        optimized.world_from_sensor[i] = None;
        optimized.covariance[i] = None;
    }
    (reached, beyond)
}

/// Step 8: the placed leaves whose own pairs contradict their place, as (leaf, its lone kept
/// edge, why). A sensor held by one kept pair, with no loop to confirm it, while other matched
/// pairs of it were dropped for giving it a different place, is placed on one word against
/// others: nothing says that word is the right one. (On the simulated yujin-office site of 8
/// sensors, one sensor's strongest pair put it 19.7 m off, its other pair disagreed, and no other
/// sensor's scan contradicted that place.) Such a sensor is not placed; the reference, which is
/// the world frame, is only warned about. Nor is one whose other pairs, ambiguous ones included,
/// agree on a place elsewhere ([`outvoted_elsewhere`]).
fn contested_leaves(
    site: &Site,
    graph: &Graph,
    registrations: &[PairRegistration],
    report: &CycleReport,
    optimized: &Optimized,
    set_aside: &[usize],
    params: &SiteParams,
) -> Vec<(usize, usize, String)> {
    let name = |i: usize| site.sensors[i].name.as_str();
    let kept = |k: &usize| report.kept.contains(k);
    // A pair set aside from the start (the reference's other way, see `reconsider_reference`)
    // is the alternative being tried, not evidence against it. A pair the free-space check cut
    // still counts: the cut takes every kept pair across a split, right ones too.
    let dropped = |k: &usize| {
        matches!(report.edge_use[*k], EdgeUse::Dropped { .. }) && !set_aside.contains(k)
    };
    (0..site.sensors.len())
        .filter(|&i| optimized.world_from_sensor[i].is_some())
        .filter_map(|i| {
            let links: Vec<usize> = graph.edges_at(i).filter(kept).collect();
            let [lone] = links[..] else {
                return None;
            };
            let against: Vec<&str> = graph
                .edges_at(i)
                .filter(dropped)
                .map(|k| name(graph.other(k, i)))
                .collect();
            if !against.is_empty() {
                let plural = against.len() > 1;
                let why = format!(
                    "confirmed by no loop, and its other matched pair{} ({}) place{} it elsewhere",
                    if plural { "s" } else { "" },
                    name_list(&against),
                    if plural { "" } else { "s" },
                );
                return Some((i, lone, why));
            }
            if i == site.reference {
                return None;
            }
            let (witnesses, off_m) = outvoted_elsewhere(
                i,
                graph,
                registrations,
                &optimized.world_from_sensor,
                params,
            )?;
            let names: Vec<&str> = witnesses.iter().map(|&j| name(j)).collect();
            let why = format!(
                "confirmed by no loop, and its pairs with {}, none of them kept, agree on one \
                 place {off_m:.1} m away, more than agree with the one it gives",
                name_list(&names)
            );
            Some((i, lone, why))
        })
        .collect()
}

/// Step 8's second test, for sensor `i` held by one kept edge: its pairs that are no edge
/// (`ambiguous`, or below `min_score`) with a placed sensor j each give i a place, j's placement
/// composed with the answer. A pair whose answer or one of its alternatives is within
/// `decision.distinct_m` and `distinct_deg` of i's placement vouches for it (so does the kept
/// edge); the others vote for their answer. Returns the largest group of those answers that
/// agree with one of them (the partners, and how far that one is from i's placement [m]) when it
/// has at least `map.leaf_witnesses` members and more than vouch for i. (On the simulated tilted
/// yujin-office site of 20 sensors, seed 3, two leaves were placed 15.5 m and 23.3 m off by
/// their one matched pair, while three ambiguous pairs of each agreed on the truth within 1 cm.)
fn outvoted_elsewhere(
    i: usize,
    graph: &Graph,
    registrations: &[PairRegistration],
    world_from_sensor: &[Option<Pose2>],
    params: &SiteParams,
) -> Option<(Vec<usize>, f64)> {
    let min = params.map.leaf_witnesses;
    let decision = &params.register.decision;
    let place = world_from_sensor[i]?;
    if min == 0 {
        return None;
    }
    let mut vouching = 1;
    let mut elsewhere: Vec<(usize, Pose2)> = Vec::new();
    for (r, pair) in registrations.iter().enumerate() {
        if graph.edge_of[r].is_some() || (pair.a != i && pair.b != i) {
            continue;
        }
        let reg = &pair.registration;
        let j = if pair.a == i { pair.b } else { pair.a };
        let (Some(world_from_j), Some(answer)) = (world_from_sensor[j], reg.a_from_b) else {
            continue;
        };
        let place_of_i = |a_from_b: Pose2| {
            if pair.b == i {
                world_from_j * a_from_b
            } else {
                world_from_j * a_from_b.inverse()
            }
        };
        let given = place_of_i(answer);
        let vouches = !decision.distinct(&given, &place)
            || reg
                .alternatives
                .iter()
                .any(|alt| !decision.distinct(&place_of_i(alt.a_from_b), &place));
        if vouches {
            vouching += 1;
        } else {
            elsewhere.push((j, given));
        }
    }
    // The answer most others agree with (the first of equals), and those others.
    let agreeing = |q: Pose2| {
        elsewhere
            .iter()
            .filter(move |(_, p)| !decision.distinct(p, &q))
    };
    let &(_, q) = elsewhere
        .iter()
        .rev()
        .max_by_key(|(_, q)| agreeing(*q).count())?;
    let group: Vec<usize> = agreeing(q).map(|&(j, _)| j).collect();
    (group.len() >= min && group.len() > vouching).then(|| (group, q.distance_to(&place).0))
}

/// When no kept pair links the reference to anything while other sensors are linked among
/// themselves: the warning that names the best-linked of the largest such group, whose frame
/// would place them (the world frame is the reference's, and nothing else can be placed in it).
fn isolated_reference(
    site: &Site,
    graph: &Graph,
    report: &CycleReport,
    plan: &Plan,
) -> Option<String> {
    let root = site.reference;
    let kept = |k: &usize| plan.keep.contains(k);
    if graph.edges_at(root).any(|k| kept(&k)) {
        return None;
    }
    let n = site.sensors.len();
    let mut size = vec![0usize; n];
    for i in (0..n).filter(|&i| i != root) {
        size[report.components[i]] += 1;
    }
    let (component, members) = size
        .iter()
        .enumerate()
        .max_by(|(a, x), (b, y)| x.cmp(y).then(b.cmp(a)))?;
    if *members < 2 {
        return None;
    }
    let best = (0..n)
        .filter(|&i| i != root && report.components[i] == component)
        .max_by(|&a, &b| {
            let links = |i: usize| graph.edges_at(i).filter(kept).count();
            links(a).cmp(&links(b)).then(b.cmp(&a))
        })?;
    Some(format!(
        "the reference {} has no reliable pair, so nothing else can be placed in its frame; {} \
         sensors are linked among themselves: `reference = \"{}\"` in the site file (the \
         best-linked of them) would place them",
        site.sensors[root].name, members, site.sensors[best].name
    ))
}

/// Step 7: the kept edges to cut, with why, so that no two placed sensors contradict each other;
/// empty when none do.
fn cuts_for_conflicts(
    site: &Site,
    graph: &Graph,
    plan: &Plan,
    verifier: &mut Verifier,
    optimized: &Optimized,
    outvoting: usize,
) -> Vec<(usize, String)> {
    let (conflicts, confirms) = verifier.test_all(&optimized.world_from_sensor);
    let n = site.sensors.len();
    let mut cut = Vec::new();
    let forest = RootedForest::new(n, &graph.edges, &plan.tree, site.reference);
    for c in cuts(
        &graph.edges,
        &forest,
        &plan.tree,
        &plan.keep,
        &conflicts,
        &confirms,
        outvoting,
    ) {
        let why = format!(
            "cut by the free-space check: it lies between {} pair{} of sensors that contradict \
             each other, the worst {}",
            c.conflicts,
            if c.conflicts == 1 { "" } else { "s" },
            conflict_text(site, &c.worst),
        );
        cut.extend(c.edges.into_iter().map(|k| (k, why.clone())));
    }
    cut
}

/// "s12 with 0.7 m of its surface where s11 saw free space (13 % of what s11 could see of it)".
fn conflict_text(site: &Site, c: &Conflict) -> String {
    let name = |i: usize| site.sensors[i].name.as_str();
    let other = if c.seer == c.a { c.b } else { c.a };
    format!(
        "{} with {:.1} m of its surface where {} saw free space ({:.0} % of what {} could see \
         of it)",
        name(other),
        c.violate_m,
        name(c.seer),
        100.0 * c.ratio,
        name(c.seer),
    )
}

/// The matched pairs as pose-graph edges.
struct Graph {
    edges: Vec<Edge>,
    /// The edge of each registration, if it became one.
    edge_of: Vec<Option<usize>>,
}

impl Graph {
    fn new(n: usize, registrations: &[PairRegistration], min_score: f64) -> Graph {
        let mut graph = Graph {
            edges: Vec::new(),
            edge_of: vec![None; registrations.len()],
        };
        for (r, pair) in registrations.iter().enumerate() {
            let reg = &pair.registration;
            let Some(a_from_b) = reg.a_from_b else {
                continue;
            };
            if reg.status != Status::Matched || reg.score < min_score {
                continue;
            }
            let edge = Edge {
                from: pair.a,
                to: pair.b,
                from_to: a_from_b,
                covariance: Matrix3::from_fn(|i, j| reg.covariance[i][j]),
                confidence: reg.score,
            };
            if edge.check(n).is_err() {
                continue;
            }
            graph.edge_of[r] = Some(graph.edges.len());
            graph.edges.push(edge);
        }
        graph
    }

    /// Every edge touching sensor `i`.
    fn edges_at(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.edges.len()).filter(move |&k| self.edges[k].from == i || self.edges[k].to == i)
    }

    fn other(&self, k: usize, i: usize) -> usize {
        let e = &self.edges[k];
        if e.from == i {
            e.to
        } else {
            e.from
        }
    }
}

/// Which edges build the first guess and which are optimised over.
struct Plan {
    /// Edges the first guess is composed along.
    tree: Vec<usize>,
    /// Edges optimised over.
    keep: Vec<usize>,
    /// With an explicit tree, why a sensor is not reached.
    unreached: Vec<Option<String>>,
}

impl Plan {
    /// Step 5 without `[[pair]]`: the loop check's forest.
    fn automatic(report: &CycleReport) -> Plan {
        Plan {
            tree: report.tree.clone(),
            keep: report.kept.clone(),
            unreached: vec![None; report.components.len()],
        }
    }

    /// Step 5 with `[[pair]]`: those pairs in order, each needing a kept edge; the kept edges
    /// among the sensors they reach are the loops.
    fn explicit(
        site: &Site,
        graph: &Graph,
        registrations: &[PairRegistration],
        report: &CycleReport,
    ) -> Plan {
        let n = site.sensors.len();
        let name = |i: usize| site.sensors[i].name.as_str();
        let mut reached = vec![false; n];
        reached[site.reference] = true;
        let mut unreached = vec![None; n];
        let mut tree = Vec::new();
        for p in &site.pairs {
            let pair = format!("[[pair]] {} → {}", name(p.from), name(p.to));
            if !reached[p.from] {
                unreached[p.to] = Some(format!("{pair}: {} is not placed", name(p.from)));
                continue;
            }
            let (a, b) = (p.from.min(p.to), p.from.max(p.to));
            let r = registrations.iter().position(|x| x.a == a && x.b == b);
            let edge = r.and_then(|r| graph.edge_of[r]);
            let why = match (r, edge) {
                (None, _) => Some(format!("{pair} was not registered")),
                (Some(r), None) => {
                    let reg = &registrations[r].registration;
                    Some(format!(
                        "{pair} did not match ({}, support {:.2})",
                        reg.status, reg.score
                    ))
                }
                (_, Some(k)) => match &report.edge_use[k] {
                    EdgeUse::Dropped { reason } | EdgeUse::Invalid { reason } => {
                        Some(format!("{pair} was dropped by the loop check: {reason}"))
                    }
                    EdgeUse::Tree | EdgeUse::Loop => {
                        tree.push(k);
                        reached[p.to] = true;
                        None
                    }
                },
            };
            unreached[p.to] = why;
        }
        for (i, why) in unreached.iter_mut().enumerate() {
            if !reached[i] && why.is_none() {
                *why = Some("no [[pair]] places it".into());
            }
        }
        let keep = report
            .kept
            .iter()
            .copied()
            .filter(|&k| reached[graph.edges[k].from] && reached[graph.edges[k].to])
            .collect();
        Plan {
            tree,
            keep,
            unreached,
        }
    }
}

/// Step 8: every sensor's placement, or the reason it has none.
fn placements(
    site: &Site,
    registrations: &[PairRegistration],
    graph: &Graph,
    report: &CycleReport,
    plan: &Plan,
    optimized: &Optimized,
    warnings: &mut Vec<String>,
) -> Vec<Placement> {
    let kept = |k: &usize| plan.keep.contains(k);
    (0..site.sensors.len())
        .map(|i| {
            let spec = &site.sensors[i];
            let pose = optimized.world_from_sensor[i];
            let covariance = optimized.covariance[i].map_or([[0.0; 3]; 3], |c| {
                std::array::from_fn(|r| std::array::from_fn(|s| c[(r, s)]))
            });
            let note = match pose {
                None => {
                    let why = plan.unreached[i].clone().unwrap_or_else(|| {
                        unplaced_reason(site, registrations, graph, report, plan, i)
                    });
                    warnings.push(format!("{} not placed: {why}", spec.name));
                    Some(why)
                }
                Some(_) if i == site.reference => Some("reference: the world frame".into()),
                Some(_) => {
                    let links: Vec<usize> = graph.edges_at(i).filter(kept).collect();
                    (links.len() == 1).then(|| {
                        let other = &site.sensors[graph.other(links[0], i)].name;
                        let why =
                            format!("placed through one pair ({other}) only: no loop checks it");
                        warnings.push(format!("{}: {why}", spec.name));
                        why
                    })
                }
            };
            Placement {
                name: spec.name.clone(),
                world_from_sensor: pose,
                height_m: spec.height_m,
                pitch_rad: spec.pitch_rad,
                covariance,
                note,
            }
        })
        .collect()
}

/// Why sensor `i` is not connected to the reference (automatic tree).
fn unplaced_reason(
    site: &Site,
    registrations: &[PairRegistration],
    graph: &Graph,
    report: &CycleReport,
    plan: &Plan,
    i: usize,
) -> String {
    let name = |j: usize| site.sensors[j].name.clone();
    let edges: Vec<usize> = graph.edges_at(i).collect();
    if edges.is_empty() {
        let ambiguous: Vec<String> = registrations
            .iter()
            .filter(|r| (r.a == i || r.b == i) && r.registration.status == Status::Ambiguous)
            .map(|r| name(if r.a == i { r.b } else { r.a }))
            .collect();
        if ambiguous.is_empty() {
            return "no pair with it matched: no reliable overlap with any other sensor".into();
        }
        return format!(
            "no pair with it matched; with {} it fits in more than one place (ambiguous): rough poses in the site file (`near`) can decide",
            name_list(&ambiguous)
        );
    }
    if edges.iter().all(|k| !plan.keep.contains(k)) {
        let others: Vec<String> = edges.iter().map(|&k| name(graph.other(k, i))).collect();
        return format!(
            "every matched pair with it ({}) was dropped by the loop check or cut by the free-space check",
            name_list(&others)
        );
    }
    let group: Vec<String> = (0..site.sensors.len())
        .filter(|&j| j != i && report.components[j] == report.components[i])
        .map(name)
        .collect();
    format!(
        "linked only to {}, which no reliable pair connects to the reference {}",
        name_list(&group),
        name(site.reference)
    )
}

/// Names joined by commas; past [`LISTED_NAMES`], the count and the first few (a group of 30
/// sensors cut off together would otherwise repeat 30 names in each of 30 warnings).
fn name_list<S: AsRef<str>>(names: &[S]) -> String {
    let shown: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
    if shown.len() <= LISTED_NAMES {
        return shown.join(", ");
    }
    format!(
        "{} sensors ({}, …)",
        shown.len(),
        shown[..LISTED_NAMES - 1].join(", ")
    )
}

/// Most names a warning lists in full [-].
const LISTED_NAMES: usize = 8;

/// How every registered pair was used.
fn pair_reports(
    site: &Site,
    registrations: &[PairRegistration],
    graph: &Graph,
    report: &CycleReport,
    plan: &Plan,
    placements: &[Placement],
) -> Vec<PairReport> {
    let placed = |i: usize| placements[i].world_from_sensor.is_some();
    registrations
        .iter()
        .enumerate()
        .map(|(r, pair)| {
            let reg = &pair.registration;
            let use_ = match graph.edge_of[r] {
                None if reg.status == Status::Matched => {
                    PairUse::Unused("support below map.min_score".into())
                }
                None => PairUse::Unused(String::new()),
                Some(k) => match &report.edge_use[k] {
                    EdgeUse::Dropped { reason } => PairUse::Dropped(reason.clone()),
                    EdgeUse::Invalid { reason } => PairUse::Dropped(format!("invalid: {reason}")),
                    _ if !(plan.keep.contains(&k) && placed(pair.a) && placed(pair.b)) => {
                        PairUse::Unused("not connected to the reference".into())
                    }
                    _ if plan.tree.contains(&k) => PairUse::Tree,
                    _ => PairUse::Loop,
                },
            };
            PairReport {
                a: site.sensors[pair.a].name.clone(),
                b: site.sensors[pair.b].name.clone(),
                status: reg.status,
                score: reg.score,
                overlap: reg.overlap,
                a_from_b: reg.a_from_b,
                use_,
                time_ms: reg.diagnostics.time_ms,
                near: pair.near,
            }
        })
        .collect()
}

/// Each placed sensor's points in the world frame at their true height.
fn clouds(
    site: &Site,
    scans: &[Scan],
    placements: &[Placement],
    params: &RegisterParams,
) -> Vec<SensorCloud> {
    placements
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((i, p.world_from_sensor?)))
        .map(|(i, world_from_sensor)| {
            let spec = &site.sensors[i];
            let scan = &scans[i];
            let view = View::new(scan, &spec.mount(), params.projection.floor_margin_m);
            let h = spec.height_m.unwrap_or(0.0);
            let sin_phi = spec.pitch_rad.sin();
            let hits_z_m = view
                .beam_of_point
                .iter()
                .map(|&beam| {
                    let (theta, d) = (
                        scan.bearings_rad()[beam as usize],
                        scan.ranges_m()[beam as usize],
                    );
                    h - d * theta.cos() * sin_phi
                })
                .collect();
            let hits_world = view
                .points
                .iter()
                .map(|p_sensor: &Point| world_from_sensor.transform_point(p_sensor))
                .collect();
            SensorCloud {
                sensor: i,
                world_from_sensor,
                origin_z_m: h,
                hits_world,
                hits_z_m,
            }
        })
        .collect()
}

/// Warnings about the pairs and the optimisation.
fn warn_about(
    pairs: &[PairReport],
    optimized: &Optimized,
    params: &SiteParams,
    warnings: &mut Vec<String>,
) {
    for p in pairs {
        if let PairUse::Dropped(why) = &p.use_ {
            warnings.push(format!("pair {} – {} dropped: {why}", p.a, p.b));
        }
    }
    if !optimized.converged {
        warnings.push(format!(
            "the optimisation stopped after {} iterations without converging (map.optimize.max_iterations = {})",
            optimized.iterations, params.map.optimize.max_iterations
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_name_lists_give_the_count_and_the_first_few() {
        assert_eq!(name_list(&["L1", "L2"]), "L1, L2");
        let eight: Vec<String> = (1..=8).map(|i| format!("s{i}")).collect();
        assert_eq!(name_list(&eight), "s1, s2, s3, s4, s5, s6, s7, s8");
        let thirty: Vec<String> = (1..=30).map(|i| format!("s{i}")).collect();
        assert_eq!(
            name_list(&thirty),
            "30 sensors (s1, s2, s3, s4, s5, s6, s7, …)"
        );
    }
}
