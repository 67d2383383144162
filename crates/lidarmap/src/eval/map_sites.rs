//! The map-building benchmark: simulated sites of many wall-mounted sensors, mapped with
//! [`build_map`](crate::map::build_map) and judged against the truth.
//!
//! Worlds: the bundled floor ([`WorldKind::Floor`], 204 m²) and, with a data folder, the real
//! building maps of [`real_map_worlds`]. Per world and size n:
//! 1. the floor at n = 8 is the scenario itself: its eight hand-placed sensors (the method's §5);
//! 2. otherwise the sensors are placed one at a time by [`place_wall_sensor`]; a candidate is
//!    kept when its noise-free scan shares at least `min_overlap` with a sensor already kept (the
//!    mean of both directions, [`scan_overlap`]) and it stands `min_spacing_m` from every one —
//!    so the site grows as one connected patch with real overlap, never as scattered sensors
//!    that no registration could join. A site that stops growing starts again from another
//!    first sensor; a world too small for n sensors gives fewer;
//! 3. [`simulate_site`] takes one noisy scan per sensor (level, unknown height);
//! 4. [`run_map_site`] builds the map as [`build_map`](crate::map::build_map) does, timing the
//!    registrations and the rest apart, and compares every placement with the truth
//!    ([`placement_errors`]).
//!
//! Every random choice is drawn from `seed`, mixed with the world's position in the list and the
//! size, so a site does not change when others are added. Complexity: n(n − 1)/2 registrations
//! per site, the cost; placement costs O(n²) overlap tests of one ray cast per beam.

use crate::eval::real_map_worlds;
use crate::geometry::Pose2;
use crate::map::{
    assemble, placement_errors, prepare_scans, register_pairs, simulate_site, BuildError,
    SimulateOptions, SimulatedSite, SiteParams,
};
use crate::register::Status;
use crate::sim::{
    place_wall_sensor, scan_overlap, simulate_scan, PlacementParams, Scenario, World, WorldKind,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::time::Instant;

/// Position tolerance of a well-placed sensor [m] (issue #3's test).
pub const PLACED_TOL_M: f64 = 0.05;
/// Heading tolerance of a well-placed sensor [deg].
pub const PLACED_TOL_DEG: f64 = 0.5;
/// Calls of [`place_wall_sensor`] per requested sensor in one attempt at a site [-].
const PLACEMENT_TRIES_PER_SENSOR: usize = 60;
/// Fresh starts of a site that stopped growing before a smaller one is accepted [-].
const PLACEMENT_RESTARTS: usize = 4;

/// Which sites, and how their sensors are placed.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSiteParams {
    /// Sensors per site [-].
    pub sizes: Vec<usize>,
    /// Least overlap of a new sensor with one already placed, in [0, 1] [-]. Larger: denser,
    /// easier sites.
    pub min_overlap: f64,
    /// Least distance between two sensors [m].
    pub min_spacing_m: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// The worlds to use, by name (`floor`, `intel-lab`, …); empty: all of them.
    pub worlds: Vec<String>,
    /// Tilted sensors at known heights and pitches (as `SimulateOptions::tilted`), at the same
    /// places: the overlap rule of the placement is judged on level views, so a tilted site
    /// overlaps less [-].
    pub tilted: bool,
}

impl Default for MapSiteParams {
    fn default() -> Self {
        Self {
            worlds: Vec::new(),
            sizes: vec![8, 20, 50],
            min_overlap: 0.3,
            min_spacing_m: 1.0,
            seed: 1,
            tilted: false,
        }
    }
}

/// One simulated site with its truth.
#[derive(Debug, Clone)]
pub struct MapSite {
    /// `{world}-{requested size}`, e.g. `floor-8`, `intel-lab-50`.
    pub name: String,
    /// The world's name.
    pub world: String,
    /// Sensors asked for; the site may hold fewer (see the module docs).
    pub requested: usize,
    /// The site, its scans and the true poses.
    pub sim: SimulatedSite,
}

/// How one site's map came out.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSiteOutcome {
    /// The site's name.
    pub site: String,
    /// Sensors [-].
    pub sensors: usize,
    /// Pairs registered [-].
    pub pairs: usize,
    /// Pairs the registration called `matched` [-].
    pub matched_pairs: usize,
    /// Wall time of [`build_map`](crate::map::build_map)'s steps: preparing, registering every
    /// pair, assembling [ms].
    pub time_ms: f64,
    /// The part of it after the registrations: loop check, tree, optimisation, clouds [ms].
    pub assemble_ms: f64,
    /// Sensors placed, the reference included [-].
    pub placed: usize,
    /// Median position error of the placed sensors other than the reference [m].
    pub median_error_m: Option<f64>,
    /// Largest position error of a placed sensor [m].
    pub max_error_m: Option<f64>,
    /// Median heading error of the placed sensors other than the reference [deg].
    pub median_error_deg: Option<f64>,
    /// Largest heading error of a placed sensor [deg].
    pub max_error_deg: Option<f64>,
    /// Placed sensors off by more than [`PLACED_TOL_M`] or [`PLACED_TOL_DEG`] [-].
    pub beyond_tolerance: usize,
}

/// Every site of the benchmark: the floor and, with `data_dir`, the real maps, at each size.
pub fn map_sites(data_dir: Option<&Path>, params: &MapSiteParams) -> Vec<MapSite> {
    let mut worlds = vec![(
        WorldKind::Floor.name().to_string(),
        WorldKind::Floor.scenario().world,
    )];
    if let Some(dir) = data_dir {
        worlds.extend(real_map_worlds(dir));
    }
    let mut sites = Vec::new();
    for (k, (name, world)) in worlds.iter().enumerate() {
        if !(params.worlds.is_empty() || params.worlds.contains(name)) {
            continue;
        }
        for &n in &params.sizes {
            let seed = params.seed ^ ((k as u64 + 1) * 0x9e37_79b9) ^ ((n as u64) << 32);
            let scenario = if name == WorldKind::Floor.name() && n == 8 {
                WorldKind::Floor.scenario()
            } else {
                let poses = place_overlapping(world, n, params, seed);
                Scenario {
                    name: "map-site",
                    world: world.clone(),
                    sensors: poses
                        .into_iter()
                        .enumerate()
                        .map(|(i, p)| (format!("s{:02}", i + 1), p))
                        .collect(),
                }
            };
            if scenario.sensors.len() < 2 {
                continue;
            }
            let options = SimulateOptions {
                seed,
                tilted: params.tilted,
                ..SimulateOptions::default()
            };
            sites.push(MapSite {
                name: format!("{name}-{n}"),
                world: name.clone(),
                requested: n,
                sim: simulate_site(&scenario, &options),
            });
        }
    }
    sites
}

/// Step 2 of the module docs: up to `n` wall-mounted poses, each overlapping an earlier one.
/// A site that stops growing (its first sensor in a closet, say) starts again elsewhere, up to
/// [`PLACEMENT_RESTARTS`] times; the largest one is kept.
fn place_overlapping(world: &World, n: usize, params: &MapSiteParams, seed: u64) -> Vec<Pose2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best = Vec::new();
    for _ in 0..=PLACEMENT_RESTARTS {
        let poses = grow_site(world, n, params, &mut rng);
        if poses.len() > best.len() {
            best = poses;
        }
        if best.len() == n {
            break;
        }
    }
    best
}

/// One attempt of [`place_overlapping`].
fn grow_site(world: &World, n: usize, params: &MapSiteParams, rng: &mut ChaCha8Rng) -> Vec<Pose2> {
    let placement = PlacementParams::default();
    let model = placement.sensor.noiseless();
    let mut kept: Vec<(Pose2, crate::scan::Scan)> = Vec::with_capacity(n);
    for _ in 0..n * PLACEMENT_TRIES_PER_SENSOR {
        if kept.len() == n {
            break;
        }
        let Some(pose) = place_wall_sensor(world, rng, &placement) else {
            continue;
        };
        let far = |q: &Pose2| (q.translation() - pose.translation()).norm();
        if kept.iter().any(|(q, _)| far(q) < params.min_spacing_m) {
            continue;
        }
        let scan = simulate_scan(world, &pose, &model, &[], rng);
        let overlaps = kept.is_empty()
            || kept.iter().any(|(q, scan_q)| {
                far(q) <= 2.0 * model.max_range_m && {
                    let ab = scan_overlap(world, &pose, &scan, q, &model);
                    let ba = scan_overlap(world, q, scan_q, &pose, &model);
                    0.5 * (ab + ba) >= params.min_overlap
                }
            });
        if overlaps {
            kept.push((pose, scan));
        }
    }
    kept.into_iter().map(|(p, _)| p).collect()
}

/// Step 4: builds the site's map with `params` and judges it against the truth;
/// `progress(done, total)` is called as pairs finish, from any thread.
pub fn run_map_site(
    site: &MapSite,
    params: &SiteParams,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MapSiteOutcome, BuildError> {
    let sim = &site.sim;
    // build_map's steps, timed apart: the pairs are the cost, the graph should be noise.
    params.validate()?;
    let started = Instant::now();
    let prepared = prepare_scans(&sim.site, &sim.scans, &params.register);
    let registrations = register_pairs(&prepared, &params.register, &[], progress)?;
    let graph_started = Instant::now();
    let result = assemble(&sim.site, &sim.scans, &prepared, &registrations, params)?;
    let assemble_ms = graph_started.elapsed().as_secs_f64() * 1e3;
    let time_ms = started.elapsed().as_secs_f64() * 1e3;
    let errors: Vec<(f64, f64)> =
        placement_errors(&result.map, result.reference, &sim.world_from_sensor)
            .into_iter()
            .enumerate()
            .filter(|&(i, _)| i != result.reference)
            .filter_map(|(_, e)| e)
            .map(|(dt, dr)| (dt, dr.to_degrees()))
            .collect();
    let positions: Vec<f64> = errors.iter().map(|e| e.0).collect();
    let headings: Vec<f64> = errors.iter().map(|e| e.1).collect();
    Ok(MapSiteOutcome {
        site: site.name.clone(),
        sensors: sim.site.sensors.len(),
        pairs: result.pairs.len(),
        matched_pairs: result
            .pairs
            .iter()
            .filter(|p| p.status == Status::Matched)
            .count(),
        time_ms,
        assemble_ms,
        placed: errors.len() + 1,
        median_error_m: median(&positions),
        max_error_m: positions.iter().copied().reduce(f64::max),
        median_error_deg: median(&headings),
        max_error_deg: headings.iter().copied().reduce(f64::max),
        beyond_tolerance: errors
            .iter()
            .filter(|(dt, dr)| *dt > PLACED_TOL_M || *dr > PLACED_TOL_DEG)
            .count(),
    })
}

/// The median (the upper one of an even count); `None` for no values.
fn median(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.get(sorted.len() / 2).copied()
}

/// The outcomes as a markdown table, one row per site.
pub fn map_sites_markdown(outcomes: &[MapSiteOutcome]) -> String {
    let fmt =
        |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |x| format!("{x:.digits$}"));
    let mut out = String::from(
        "| site | sensors | pairs | matched | time s | graph ms | placed | median m | max m | median ° | max ° | off |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for o in outcomes {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} | {:.0} | {} | {} | {} | {} | {} | {} |\n",
            o.site,
            o.sensors,
            o.pairs,
            o.matched_pairs,
            o.time_ms / 1e3,
            o.assemble_ms,
            o.placed,
            fmt(o.median_error_m, 3),
            fmt(o.max_error_m, 3),
            fmt(o.median_error_deg, 2),
            fmt(o.max_error_deg, 2),
            o.beyond_tolerance,
        ));
    }
    out
}
