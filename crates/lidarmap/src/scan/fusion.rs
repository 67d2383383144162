//! Many scans of one fixed sensor → one scan, by the per-beam median of the valid returns.
//!
//! A fixed sensor that records N scans sees the same walls N times; people walking through show
//! up in a few scans only. Per beam, the median of the valid returns keeps the walls and drops
//! the passers-by as long as they cover fewer than half of the scans. A beam that returned in
//! fewer than half of the scans is "no return".
//!
//! A beam whose returns vary a lot — their median absolute deviation (MAD) above
//! [`UNSTABLE_MAD_M`] plus [`UNSTABLE_MAD_PER_M`] of the range — has no one surface for the
//! median to find: people crossing it in half the scans or more, a door swinging, a mixed pixel at
//! an edge flipping between the near and the far surface. The range noise alone gives a MAD of
//! about 0.67 σ (7–12 mm for a UTM-30LX-EW), far under the threshold. Such a beam keeps the
//! farthest surface it saw in at least a quarter of the scans ([`BACKGROUND_MIN_SHARE`]), and in
//! two at least: the returns within the same tolerance of each other, farthest first. People
//! and things moved about only ever shorten a beam, so the farthest surface seen often is the
//! building behind them, and the free space in front of it is what tells a sensor's pose from a
//! twin's. A beam with no such surface is "no return".
//!
//! Complexity: O(N·B) for N scans of B beams (two selections per beam), plus a sort of the N
//! returns of each varying beam.

use crate::scan::{Scan, ScanError};

/// What [`fuse_median`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FusionReport {
    /// Scans fused.
    pub scans: usize,
    /// Beams with a fused return.
    pub valid_beams: usize,
    /// Beams that returned in some scans but in fewer than half, now "no return".
    pub dropped_beams: usize,
    /// Beams whose returns varied (see the module docs), kept at the farthest surface seen in at
    /// least [`BACKGROUND_MIN_SHARE`] of the scans; counted in `valid_beams` too.
    pub background_beams: usize,
    /// Beams whose returns varied with no surface seen that often, now "no return".
    pub unstable_beams: usize,
}

/// Largest median absolute deviation of a stable beam's returns [m] …
pub const UNSTABLE_MAD_M: f64 = 0.05;
/// … plus this share of its range [-] (angular jitter on surfaces seen at grazing incidence).
pub const UNSTABLE_MAD_PER_M: f64 = 0.01;
/// Share of the scans in which a varying beam must have seen a surface to keep it, and in two
/// at least [-].
pub const BACKGROUND_MIN_SHARE: f64 = 0.25;

/// Why scans cannot be fused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    /// No scans given.
    #[error("no scans to fuse")]
    NoScans,
    /// Scan `index` has a different beam layout from the first.
    #[error("scan {index} has {beams} beams at different bearings from the first scan's {first}")]
    LayoutMismatch {
        /// Which scan (0-based).
        index: usize,
        /// Its beam count.
        beams: usize,
        /// The first scan's beam count.
        first: usize,
    },
    /// The fused beams do not form a scan.
    #[error(transparent)]
    Scan(#[from] ScanError),
}

/// Fuses scans of one fixed sensor into one by the per-beam median of valid returns.
pub fn fuse_median(scans: &[Scan]) -> Result<(Scan, FusionReport), FusionError> {
    let first = scans.first().ok_or(FusionError::NoScans)?;
    for (index, s) in scans.iter().enumerate().skip(1) {
        let same = s.len() == first.len()
            && s.bearings_rad()
                .iter()
                .zip(first.bearings_rad())
                .all(|(a, b)| (a - b).abs() < 1e-6);
        if !same {
            return Err(FusionError::LayoutMismatch {
                index,
                beams: s.len(),
                first: first.len(),
            });
        }
    }
    let mut report = FusionReport {
        scans: scans.len(),
        ..Default::default()
    };
    let mut column = Vec::with_capacity(scans.len());
    let mut deviations = Vec::with_capacity(scans.len());
    let background_min = ((BACKGROUND_MIN_SHARE * scans.len() as f64).ceil() as usize).max(2);
    let ranges = (0..first.len())
        .map(|i| {
            column.clear();
            column.extend(scans.iter().filter_map(|s| s.range(i)));
            if column.is_empty() {
                return f64::NAN;
            }
            if 2 * column.len() < scans.len() {
                report.dropped_beams += 1;
                return f64::NAN;
            }
            let m = median(&mut column);
            if column.len() >= 3 {
                deviations.clear();
                deviations.extend(column.iter().map(|v| (v - m).abs()));
                if median(&mut deviations) > tolerance(m) {
                    let Some(far) = farthest_surface(&mut column, background_min) else {
                        report.unstable_beams += 1;
                        return f64::NAN;
                    };
                    report.background_beams += 1;
                    report.valid_beams += 1;
                    return far;
                }
            }
            report.valid_beams += 1;
            m
        })
        .collect();
    let scan = Scan::new(
        first.bearings_rad().to_vec(),
        ranges,
        first.min_range_m(),
        first.max_range_m(),
    )?;
    Ok((scan, report))
}

/// How far apart the returns of one surface at range `r` may lie [m].
fn tolerance(r: f64) -> f64 {
    UNSTABLE_MAD_M + UNSTABLE_MAD_PER_M * r
}

/// The median of the farthest surface among `returns` seen at least `min_count` times: the
/// returns sorted farthest first and cut where two neighbours lie more than [`tolerance`]
/// apart. `None` when no run of returns is that long.
fn farthest_surface(returns: &mut [f64], min_count: usize) -> Option<f64> {
    returns.sort_unstable_by(|a, b| b.total_cmp(a));
    let mut start = 0;
    for end in 1..=returns.len() {
        let cut = end == returns.len() || returns[end - 1] - returns[end] > tolerance(returns[end]);
        if cut {
            if end - start >= min_count {
                return Some(median(&mut returns[start..end]));
            }
            start = end;
        }
    }
    None
}

/// The median of a non-empty slice (mean of the two middle values for an even count).
fn median(v: &mut [f64]) -> f64 {
    let mid = v.len() / 2;
    let (_, &mut hi, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    if v.len() % 2 == 1 {
        hi
    } else {
        let lo = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(r: &[f64]) -> Scan {
        Scan::uniform(0.0, 0.1, r.to_vec(), 0.1, 30.0).unwrap()
    }

    #[test]
    fn median_rejects_a_passer_by() {
        let scans = [
            scan(&[2.0, 3.0, f64::NAN]),
            scan(&[2.0, 1.0, f64::NAN]),
            scan(&[2.2, 3.0, 5.0]),
        ];
        let (fused, report) = fuse_median(&scans).unwrap();
        assert_eq!(fused.range(0), Some(2.0));
        assert_eq!(fused.range(1), Some(3.0));
        assert_eq!(fused.range(2), None);
        assert_eq!(report.dropped_beams, 1);
        assert_eq!(report.valid_beams, 2);
    }

    #[test]
    fn a_varying_beam_keeps_the_wall_behind_the_people() {
        // Beam 0: noise of a centimetre. Beam 1: people at 1, 1.5 and 2 m in three of five
        // scans, the wall at 3 m behind in two: the median (2 m) is no surface, and the returns
        // spread by a metre, but the wall was seen in two scans of five, over a quarter. Beam 2:
        // a wall at 5 m with one outlier beyond it, seen once only: stable, the median keeps it.
        let scans = [
            scan(&[2.00, 3.0, 5.0]),
            scan(&[2.01, 1.0, 5.0]),
            scan(&[1.99, 1.5, 5.01]),
            scan(&[2.00, 2.0, 4.99]),
            scan(&[2.02, 3.01, 9.0]),
        ];
        let (fused, report) = fuse_median(&scans).unwrap();
        assert_eq!(fused.range(0), Some(2.0));
        assert!((fused.range(1).unwrap() - 3.005).abs() < 1e-12);
        assert_eq!(fused.range(2), Some(5.0));
        assert_eq!(report.background_beams, 1);
        assert_eq!(report.unstable_beams, 0);
        assert_eq!(report.valid_beams, 3);
        assert_eq!(report.dropped_beams, 0);
    }

    #[test]
    fn a_varying_beam_with_no_surface_seen_often_is_dropped() {
        // Eight scans: a quarter is two. Beam 0: a different range in every scan, no return of
        // the building behind. Beam 1: the farthest return (an outlier at 9 m) is seen once, so
        // the surface kept is the next, seen in two scans at 4 m, not the people nearer.
        let ranges = [
            [1.0, 9.0],
            [1.5, 4.0],
            [2.0, 4.01],
            [2.5, 1.0],
            [3.0, 1.3],
            [3.5, 1.6],
            [4.0, 1.9],
            [4.5, 2.2],
        ];
        let scans: Vec<Scan> = ranges.iter().map(|r| scan(r)).collect();
        let (fused, report) = fuse_median(&scans).unwrap();
        assert_eq!(fused.range(0), None);
        assert!((fused.range(1).unwrap() - 4.005).abs() < 1e-12);
        assert_eq!(report.unstable_beams, 1);
        assert_eq!(report.background_beams, 1);
        assert_eq!(report.valid_beams, 1);
    }

    #[test]
    fn even_count_takes_middle_mean() {
        let (fused, _) = fuse_median(&[scan(&[1.0]), scan(&[2.0])]).unwrap();
        assert_eq!(fused.range(0), Some(1.5));
    }

    #[test]
    fn layouts_must_agree() {
        let e = fuse_median(&[scan(&[1.0, 2.0]), scan(&[1.0])]).unwrap_err();
        assert!(matches!(e, FusionError::LayoutMismatch { index: 1, .. }));
        assert_eq!(fuse_median(&[]).unwrap_err(), FusionError::NoScans);
    }
}
