//! Real evaluation pairs: scans from CARMEN logs of real buildings (180° SICK scanners on moving
//! robots) whose corrected poses give the reference. Two scans far apart in time stand in for two
//! fixed sensors; their corrected relative pose is the truth (good to a few cm and ~0.5°).
//!
//! Per log: random scan pairs at least a minute apart in time (a fifth of the log apart where the
//! log's stamps do not resolve); the true overlap is measured at
//! the reference pose with the same co-visibility test the registration uses (there is no world
//! model to ray-cast); pairs are then stratified by overlap band like the simulated ones.

use crate::eval::{Band, EvalPair};
use crate::io::{read_carmen, CarmenScan, ReadOptions};
use crate::register::{consistency_at, prepare, RegisterParams};
use crate::scan::Mount;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::path::Path;

/// A CARMEN log of the collection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CarmenLog {
    /// Short name.
    pub name: &'static str,
    /// Path under the data folder.
    pub path: &'static str,
}

/// The indoor logs with corrected poses (the outdoor Freiburg campus and the MIT Killian Court
/// log, whose scans are mostly open space, are left out).
pub const CARMEN_LOGS: [CarmenLog; 11] = [
    CarmenLog {
        name: "intel",
        path: "carmen-intel/intel-corrected.log.gz",
    },
    CarmenLog {
        name: "fr079",
        path: "carmen-fr079/freiburg-079-corrected.log.gz",
    },
    CarmenLog {
        name: "aces",
        path: "carmen-aces/aces-corrected.log.gz",
    },
    CarmenLog {
        name: "mit-csail",
        path: "carmen-mit-csail/csail-corrected.log.gz",
    },
    CarmenLog {
        name: "fr101",
        path: "carmen-fr101/freiburg-101-corrected.log.gz",
    },
    CarmenLog {
        name: "seattle",
        path: "carmen-seattle/seattle-corrected.log.gz",
    },
    CarmenLog {
        name: "orebro",
        path: "carmen-orebro/orebro-corrected.log.gz",
    },
    CarmenLog {
        name: "belgioioso",
        path: "carmen-belgioioso/belgioioso-corrected.log.gz",
    },
    CarmenLog {
        name: "fhw",
        path: "carmen-fhw/fhw-corrected.log.gz",
    },
    CarmenLog {
        name: "edmonton",
        path: "carmen-edmonton/edmonton-corrected.log.gz",
    },
    CarmenLog {
        name: "acapulco",
        path: "carmen-acapulco/acapulco-corrected.log.gz",
    },
];

/// Fewest seconds between the two scans of a pair [s].
const MIN_GAP_S: f64 = 60.0;
/// Where stamps do not resolve, the two scans of a pair are at least a fifth of the log apart [-].
const MIN_INDEX_GAP_DIVISOR: usize = 5;
/// Candidate pairs drawn per log before stratifying [-].
const CANDIDATES_PER_LOG: usize = 400;
/// Candidates are drawn with their reference poses at most this far apart [m] (beyond, they
/// would all be "none").
const MAX_CANDIDATE_DISTANCE_M: f64 = 12.0;
/// Share of candidates drawn at any distance, to populate the "none" band [-].
const FAR_SHARE: f64 = 0.15;

/// Stratified pairs from every log found under `data_dir`, `per_band` per log and band at most.
pub fn carmen_pairs(data_dir: &Path, per_band: usize, seed: u64) -> Vec<EvalPair> {
    CARMEN_LOGS
        .iter()
        .enumerate()
        .filter_map(|(k, log)| {
            let scans = read_carmen(&data_dir.join(log.path), &ReadOptions::default()).ok()?;
            Some(log_pairs(
                log.name,
                &scans,
                per_band,
                seed ^ ((k as u64 + 1) * 0x85eb_ca6b),
            ))
        })
        .flatten()
        .collect()
}

fn log_pairs(name: &str, scans: &[CarmenScan], per_band: usize, seed: u64) -> Vec<EvalPair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    if scans.len() < 2 {
        return Vec::new();
    }
    // Some logs print stamps with too few digits (all equal): there, far apart in time means far
    // apart in the log.
    let (t0, t1) = scans
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s.timestamp), hi.max(s.timestamp))
        });
    let stamps_resolve = t1 - t0 >= 2.0 * MIN_GAP_S;
    let far_apart = |i: usize, j: usize| {
        if stamps_resolve {
            (scans[i].timestamp - scans[j].timestamp).abs() >= MIN_GAP_S
        } else {
            i.abs_diff(j) * MIN_INDEX_GAP_DIVISOR >= scans.len()
        }
    };
    let mut candidates = Vec::new();
    for _ in 0..CANDIDATES_PER_LOG * 50 {
        if candidates.len() >= CANDIDATES_PER_LOG {
            break;
        }
        let (i, j) = (
            rng.random_range(0..scans.len()),
            rng.random_range(0..scans.len()),
        );
        let (a, b) = (&scans[i], &scans[j]);
        if !far_apart(i, j) {
            continue;
        }
        let d = (a.world_from_laser.translation() - b.world_from_laser.translation()).norm();
        if d <= MAX_CANDIDATE_DISTANCE_M || rng.random_bool(FAR_SHARE) {
            candidates.push((i, j));
        }
    }
    let params = RegisterParams::default();
    let overlaps: Vec<f64> = candidates
        .par_iter()
        .map(|&(i, j)| {
            let (a, b) = (&scans[i], &scans[j]);
            let truth = a.world_from_laser.inverse() * b.world_from_laser;
            let pa = prepare(&a.scan, &Mount::LEVEL, &params);
            let pb = prepare(&b.scan, &Mount::LEVEL, &params);
            consistency_at(&pa, &pb, &truth, &params).overlap()
        })
        .collect();
    let mut chosen = Vec::new();
    for band in Band::ALL {
        let mut mine: Vec<usize> = (0..candidates.len())
            .filter(|&c| Band::of(overlaps[c]) == band)
            .collect();
        mine.shuffle(&mut rng);
        chosen.extend(mine.into_iter().take(per_band));
    }
    chosen.sort_unstable();
    chosen
        .into_iter()
        .map(|c| {
            let (i, j) = candidates[c];
            EvalPair {
                source: name.to_string(),
                a: scans[i].scan.clone(),
                b: scans[j].scan.clone(),
                mounts: (Mount::LEVEL, Mount::LEVEL),
                a_from_b: scans[i].world_from_laser.inverse() * scans[j].world_from_laser,
                overlap: overlaps[c],
            }
        })
        .collect()
}
