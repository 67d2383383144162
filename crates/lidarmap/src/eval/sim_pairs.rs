//! Simulated evaluation pairs: wall-mounted UTM-30LX-EW sensors in the bundled worlds and in real
//! building maps, stratified by overlap so every band of the report is populated.
//!
//! Per world: the scenario's own sensors plus random wall placements; one noisy scan each; every
//! pair's true overlap by ray casting (the mean over both scans of the share of returns the other
//! sensor also sees); then, per overlap band, a seeded random choice of pairs.
//!
//! With people, the overlap is that of the sensors' views of the empty building, from scans
//! recorded without them: the share of the view two sensors have in common is a matter of where
//! they are mounted, not of who walks by. So a pair's overlap, and with it the pairs the report
//! draws, do not depend on how the scans with people are recorded or fused.

use crate::eval::{Band, EvalPair};
use crate::geometry::Pose2;
use crate::map::{mounts, simulate_mounted_scan};
use crate::register::ProjectionParams;
use crate::scan::{fuse_median, Mount, Scan, View};
use crate::sim::{
    mounted_scan_overlap, place_wall_sensor, scan_overlap, simulate_scan, Circle, MapMetadata,
    OccupancyGrid, People, PlacementParams, SensorModel, World, WorldKind,
};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::borrow::Cow;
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

/// Mixed into a world's seed for the random stream of its people-free scans.
const EMPTY_BUILDING_STREAM: u64 = 0x0e3b_7b1d_1a9c_5f27;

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
    let shoot = |p: &Pose2, mount: &Mount, crowd: &[Circle], rng: &mut ChaCha8Rng| {
        if params.tilted {
            simulate_mounted_scan(world, p, mount, &model, crowd, rng)
        } else {
            simulate_scan(world, p, &model, crowd, rng)
        }
    };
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
                shoot(p, mount, &crowd, &mut rng)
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
    // The views of the empty building, for the overlap: the scans themselves when there are no
    // people, else scans without them. Those and the choice of pairs then come from a stream of
    // their own, so the pairs drawn are the same whoever walks by and however the scans are fused.
    let mut empty_rng = ChaCha8Rng::seed_from_u64(seed ^ EMPTY_BUILDING_STREAM);
    let (overlap_scans, choice_rng) = if params.people > 0 {
        let empty: Vec<Scan> = poses
            .iter()
            .zip(&mounts)
            .map(|(p, mount)| shoot(p, mount, &[], &mut empty_rng))
            .collect();
        (Cow::Owned(empty), &mut empty_rng)
    } else {
        (Cow::Borrowed(&scans[..]), &mut rng)
    };
    let candidates: Vec<(usize, usize)> = (0..poses.len())
        .flat_map(|i| ((i + 1)..poses.len()).map(move |j| (i, j)))
        .collect();
    // The projected views, for the tilted overlap only (the level one reads the scans).
    let floor_margin_m = ProjectionParams::default().floor_margin_m;
    let views: Vec<View> = if params.tilted {
        overlap_scans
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
                    scan_overlap(world, &poses[a], &overlap_scans[a], &poses[b], &model)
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
        mine.shuffle(choice_rng);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn drawn(params: &SimPairParams) -> Vec<(String, Pose2, f64)> {
        sim_pairs(None, params)
            .into_iter()
            .map(|p| (p.source, p.a_from_b, p.overlap))
            .collect()
    }

    #[test]
    fn with_people_the_pairs_drawn_depend_neither_on_the_crowd_nor_on_the_fusion() {
        let one = SimPairParams {
            placements_per_world: 6,
            pairs_per_band: 2,
            people: 5,
            ..SimPairParams::default()
        };
        let fused = SimPairParams {
            fused_scans: 3,
            ..one.clone()
        };
        let crowd = SimPairParams {
            people: 10,
            ..one.clone()
        };
        let a = drawn(&one);
        assert!(a.len() >= 10, "{} pairs", a.len());
        assert_eq!(a, drawn(&fused));
        assert_eq!(a, drawn(&crowd));
    }
}
