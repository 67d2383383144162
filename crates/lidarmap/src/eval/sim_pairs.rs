//! Simulated evaluation pairs: wall-mounted UTM-30LX-EW sensors in the bundled worlds and in real
//! building maps, stratified by overlap so every band of the report is populated.
//!
//! Per world: the scenario's own sensors plus random wall placements; one noisy scan each; every
//! pair's true overlap by ray casting (the mean over both scans of the share of returns the other
//! sensor also sees); then, per overlap band, a seeded random choice of pairs.

use crate::eval::{Band, EvalPair};
use crate::geometry::Pose2;
use crate::map::{mounts, simulate_mounted_scan};
use crate::register::ProjectionParams;
use crate::scan::{fuse_median, Scan, View};
use crate::sim::{
    mounted_scan_overlap, place_wall_sensor, scan_overlap, simulate_scan, MapMetadata,
    OccupancyGrid, People, PlacementParams, SensorModel, World, WorldKind,
};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::path::Path;

/// How many pairs, from how many placements.
#[derive(Debug, Clone, PartialEq)]
pub struct SimPairParams {
    /// Random wall placements per world, besides a scenario's own sensors [-].
    pub placements_per_world: usize,
    /// Pairs taken per world and overlap band, at most [-].
    pub pairs_per_band: usize,
    /// Walking people per scan, different in every scan [-].
    pub people: usize,
    /// Scans recorded per sensor and fused into one by the per-beam median ([`fuse_median`]),
    /// each with its own crowd; 1: a single scan [-].
    pub fused_scans: usize,
    /// Tilted sensors at known heights and pitches ([`mounts`]), floor hits removed;
    /// otherwise level [-].
    pub tilted: bool,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for SimPairParams {
    fn default() -> Self {
        Self {
            placements_per_world: 16,
            pairs_per_band: 6,
            people: 0,
            fused_scans: 1,
            tilted: false,
            seed: 1,
        }
    }
}

/// Radius of a simulated person [m].
const PERSON_RADIUS_M: f64 = 0.2;

/// The real building maps under `data_dir` (ROS map_server grids) that load, by name. Missing
/// maps are skipped.
pub fn real_map_worlds(data_dir: &Path) -> Vec<(String, World)> {
    // (name, yaml, image override: some yamls name an image that is not in the collection)
    let maps: [(&str, &str, Option<&str>); 6] = [
        ("intel-lab", "map-intel-lab/intel.metric.yaml", None),
        ("willow-garage", "map-willow-garage/willow-full.yaml", None),
        (
            "utexas-gdc-2",
            "map-utexas-gdc/gdc_floor2.yaml",
            Some("gdc_floor2.pgm"),
        ),
        (
            "utexas-gdc-3",
            "map-utexas-gdc/gdc_floor3.yaml",
            Some("gdc_floor3.pgm"),
        ),
        (
            "yujin-office",
            "map-yujin-office/yujin_rnd_hokuyo.yaml",
            None,
        ),
        ("yujin-room", "map-yujin-office/yujin_inno_room.yaml", None),
    ];
    maps.iter()
        .filter_map(|(name, yaml, image)| {
            let path = data_dir.join(yaml);
            let mut meta = MapMetadata::read(&path).ok()?;
            if let Some(image) = image {
                meta.image = path.parent()?.join(image);
            }
            let grid = OccupancyGrid::load(&meta).ok()?;
            Some((name.to_string(), World::from_grid(grid)))
        })
        .collect()
}

/// Simulated pairs from every bundled world and, when `data_dir` is given, the real maps.
pub fn sim_pairs(data_dir: Option<&Path>, params: &SimPairParams) -> Vec<EvalPair> {
    let mut worlds: Vec<(String, World, Vec<Pose2>)> = WorldKind::all()
        .iter()
        .map(|k| {
            let s = k.scenario();
            (
                k.name().to_string(),
                s.world,
                s.sensors.into_iter().map(|(_, p)| p).collect(),
            )
        })
        .collect();
    if let Some(dir) = data_dir {
        worlds.extend(
            real_map_worlds(dir)
                .into_iter()
                .map(|(n, w)| (n, w, Vec::new())),
        );
    }
    worlds
        .iter()
        .enumerate()
        .flat_map(|(k, (name, world, fixed))| {
            world_pairs(
                name,
                world,
                fixed,
                params,
                params.seed ^ ((k as u64 + 1) * 0x9e37_79b9),
            )
        })
        .collect()
}

fn world_pairs(
    name: &str,
    world: &World,
    fixed: &[Pose2],
    params: &SimPairParams,
    seed: u64,
) -> Vec<EvalPair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = SensorModel::utm30lx();
    let placement = PlacementParams::default();
    let mut poses: Vec<Pose2> = fixed.to_vec();
    poses.extend(
        (0..params.placements_per_world)
            .filter_map(|_| place_wall_sensor(world, &mut rng, &placement)),
    );
    let mounts = mounts(poses.len(), params.tilted, &mut rng);
    let people = People::new(params.people, PERSON_RADIUS_M);
    let scans: Vec<_> = poses
        .iter()
        .zip(&mounts)
        .map(|(p, mount)| {
            let mut record = || {
                let crowd = if params.people > 0 {
                    people.sample(world, &mut rng)
                } else {
                    Vec::new()
                };
                if params.tilted {
                    simulate_mounted_scan(world, p, mount, &model, &crowd, &mut rng)
                } else {
                    simulate_scan(world, p, &model, &crowd, &mut rng)
                }
            };
            if params.fused_scans <= 1 {
                return record();
            }
            let recorded: Vec<Scan> = (0..params.fused_scans).map(|_| record()).collect();
            fuse_median(&recorded)
                .expect("scans of one simulated sensor share its beam layout")
                .0
        })
        .collect();
    let candidates: Vec<(usize, usize)> = (0..poses.len())
        .flat_map(|i| ((i + 1)..poses.len()).map(move |j| (i, j)))
        .collect();
    // The projected views, for the tilted overlap only (the level one reads the scans).
    let floor_margin_m = ProjectionParams::default().floor_margin_m;
    let views: Vec<View> = if params.tilted {
        scans
            .iter()
            .zip(&mounts)
            .map(|(scan, mount)| View::new(scan, mount, floor_margin_m))
            .collect()
    } else {
        Vec::new()
    };
    let overlaps: Vec<f64> = candidates
        .par_iter()
        .map(|&(i, j)| {
            let one_way = |a: usize, b: usize| {
                if params.tilted {
                    mounted_scan_overlap(
                        world,
                        &poses[a],
                        &views[a],
                        &poses[b],
                        &mounts[b],
                        &model,
                        floor_margin_m,
                    )
                } else {
                    scan_overlap(world, &poses[a], &scans[a], &poses[b], &model)
                }
            };
            0.5 * (one_way(i, j) + one_way(j, i))
        })
        .collect();
    let mut chosen = Vec::new();
    for band in Band::ALL {
        let mut mine: Vec<usize> = (0..candidates.len())
            .filter(|&c| Band::of(overlaps[c]) == band)
            .collect();
        mine.shuffle(&mut rng);
        chosen.extend(mine.into_iter().take(params.pairs_per_band));
    }
    chosen.sort_unstable();
    chosen
        .into_iter()
        .map(|c| {
            let (i, j) = candidates[c];
            EvalPair {
                source: name.to_string(),
                a: scans[i].clone(),
                b: scans[j].clone(),
                mounts: (mounts[i], mounts[j]),
                a_from_b: poses[i].inverse() * poses[j],
                overlap: overlaps[c],
            }
        })
        .collect()
}
