//! Integration tests: io. The real CARMEN logs of the shared evaluation data (skipped with a
//! message when the folder is absent), and a CSV written atomically and read back.

use lidarmap::geometry::Pose2;
use lidarmap::io::{
    read_carmen, read_scan, to_csv_string, write_atomic, IoError, ReadOptions, ScanFormat,
};
use lidarmap::scan::Scan;
use std::path::{Path, PathBuf};

/// Bearing tolerance [rad].
const TOL_RAD: f64 = 1e-9;

use crate::data_dir;

/// A log of the shared data, e.g. `carmen-intel/intel-corrected.log.gz`.
fn log(name: &str) -> Option<PathBuf> {
    data_dir().map(|d| d.join(name))
}

fn assert_flaser_layout(scan: &Scan, n: usize, step_deg: f64) {
    assert_eq!(scan.len(), n);
    let first = scan.bearings_rad()[0];
    let last = scan.bearings_rad()[n - 1];
    assert!((first + 90f64.to_radians()).abs() < TOL_RAD);
    assert!((last - (-90.0 + (n - 1) as f64 * step_deg).to_radians()).abs() < TOL_RAD);
}

#[test]
fn intel_log_has_910_scans_of_180_beams() {
    let Some(path) = log("carmen-intel/intel-corrected.log.gz") else {
        return;
    };
    let scans = read_carmen(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 910);
    for s in &scans {
        assert_flaser_layout(&s.scan, 180, 1.0);
        assert!((s.scan.fov_rad() - 179f64.to_radians()).abs() < TOL_RAD);
    }
    // The first FLASER record, line 175 (`zcat intel-corrected.log.gz | grep -n -m1 ^FLASER`):
    // FLASER 180 1.09 1.08 … 0.600266 -0.0320327 -0.354665 0.600266 -0.0320327 -0.354665 32.9068 pippo 32.9068
    let first = &scans[0];
    assert_eq!(first.line, 175);
    assert_eq!(
        first.world_from_laser,
        Pose2::new(0.600266, -0.0320327, -0.354665)
    );
    assert_eq!(first.timestamp, 32.9068);
    assert_eq!(&first.scan.ranges_m()[..3], &[1.09, 1.08, 1.08]);
    // Readings of 81.83 m (no return) are beyond the default 80 m maximum.
    let no_return: usize = scans
        .iter()
        .map(|s| s.scan.len() - s.scan.valid_count())
        .sum();
    assert!(no_return > 0);
    assert!(scans
        .iter()
        .flat_map(|s| s.scan.ranges_m())
        .all(|r| r.is_nan() || *r < 80.0));
}

#[test]
fn fr079_log_has_4791_scans_of_360_beams() {
    let Some(path) = log("carmen-fr079/freiburg-079-corrected.log.gz") else {
        return;
    };
    let scans = read_carmen(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 4791);
    for s in &scans {
        assert_flaser_layout(&s.scan, 360, 0.5);
        // PARAM robot_front_laser_max 80.99.
        assert_eq!(s.scan.max_range_m(), 80.99);
    }
}

#[test]
fn mit_csail_log_has_406_scans_of_361_beams() {
    let Some(path) = log("carmen-mit-csail/csail-corrected.log.gz") else {
        return;
    };
    let scans = read_carmen(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 406);
    for s in &scans {
        assert_flaser_layout(&s.scan, 361, 0.5);
        assert!((s.scan.fov_rad() - 180f64.to_radians()).abs() < TOL_RAD);
        // PARAM robot_front_laser_max 50: the 81.91 m readings are no return.
        assert_eq!(s.scan.max_range_m(), 50.0);
    }
}

#[test]
fn every_carmen_log_reads_with_its_documented_counts() {
    let logs = [
        ("carmen-acapulco/acapulco-corrected.log.gz", 861, 181),
        ("carmen-aces/aces-corrected.log.gz", 440, 180),
        ("carmen-belgioioso/belgioioso-corrected.log.gz", 395, 361),
        ("carmen-edmonton/edmonton-corrected.log.gz", 340, 180),
        ("carmen-fhw/fhw-corrected.log.gz", 488, 180),
        ("carmen-fr101/freiburg-101-corrected.log.gz", 292, 360),
        (
            "carmen-freiburg-campus/freiburg-campus-corrected.log.gz",
            2008,
            360,
        ),
        (
            "carmen-mit-infinite-corridor/infinite-corridor-corrected.log.gz",
            1941,
            180,
        ),
        ("carmen-orebro/orebro-corrected.log.gz", 237, 181),
        ("carmen-seattle/seattle-corrected.log.gz", 241, 361),
    ];
    for (name, count, beams) in logs {
        let Some(path) = log(name) else { return };
        let scans = read_carmen(&path, &ReadOptions::default()).unwrap();
        assert_eq!(scans.len(), count, "{name}");
        assert!(scans.iter().all(|s| s.scan.len() == beams), "{name}");
        assert_eq!(
            ScanFormat::detect(&path, &std::fs::read(&path).unwrap()),
            Some(ScanFormat::Carmen)
        );
    }
}

/// Bit-for-bit equal scans (`NaN` equal to `NaN`, unlike `==`).
pub(crate) fn assert_same(a: &Scan, b: &Scan) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a.bearings_rad()), bits(b.bearings_rad()));
    assert_eq!(bits(a.ranges_m()), bits(b.ranges_m()));
    assert_eq!(
        (a.min_range_m(), a.max_range_m()),
        (b.min_range_m(), b.max_range_m())
    );
}

#[test]
fn read_scan_picks_the_indexed_carmen_scan() {
    let Some(path) = log("carmen-intel/intel-corrected.log.gz") else {
        return;
    };
    let all = read_carmen(&path, &ReadOptions::default()).unwrap();
    let opts = |index| ReadOptions {
        index: Some(index),
        ..Default::default()
    };
    assert_same(&read_scan(&path, &opts(123)).unwrap(), &all[123].scan);
    assert_same(
        &read_scan(&path, &ReadOptions::default()).unwrap(),
        &all[0].scan,
    );
    assert_ne!(all[123].scan.ranges_m()[..10], all[0].scan.ranges_m()[..10]);
    let e = read_scan(&path, &opts(910)).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::IndexOutOfRange {
                index: 910,
                count: 910,
                ..
            }
        ),
        "{e}"
    );
}

/// A fresh directory under the system temp dir.
pub(crate) fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lidarmap-it-io-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn csv_written_atomically_reads_back() {
    let scan = match log("carmen-intel/intel-corrected.log.gz") {
        Some(path) => read_scan(&path, &ReadOptions::default()).unwrap(),
        None => Scan::uniform(-1.0, 0.01, vec![2.0, f64::NAN, 3.5, 0.7], 0.05, 30.0).unwrap(),
    };
    let path = temp_dir("csv").join("scan.csv");
    write_atomic(&path, to_csv_string(&scan).as_bytes()).unwrap();
    let back = read_scan(&path, &ReadOptions::default()).unwrap();
    assert_eq!(back.len(), scan.len());
    assert_eq!(back.max_range_m(), scan.max_range_m());
    for (a, b) in scan.ranges_m().iter().zip(back.ranges_m()) {
        assert!(a == b || (a.is_nan() && b.is_nan()), "{a} vs {b}");
    }
    for (a, b) in scan.bearings_rad().iter().zip(back.bearings_rad()) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

// Recordings: ROS bag, rostopic CSV, URG-04LX log.

use lidarmap::io::{read_scans, ScanSelect, StampedScan};
use lidarmap::scan::fuse_median;

/// Bearing tolerance for the bag's float32 angles against its documented ±119.5° [deg].
const BAG_ANGLE_TOL_DEG: f64 = 0.1;

/// Range tolerance for float32 ranges against their printed decimals [m].
const F32_TOL_M: f64 = 1e-6;

fn demo_bag() -> Option<PathBuf> {
    log("hokuyo-urg04lx-laser-scan-matcher-demo/demo.bag")
}

/// Scans equal bit for bit, stamps equal.
pub(crate) fn assert_same_stamped(a: &[StampedScan], b: &[StampedScan]) {
    assert_eq!(a.len(), b.len());
    for (a, b) in a.iter().zip(b) {
        assert_eq!(a.stamp_s, b.stamp_s);
        assert_same(&a.scan, &b.scan);
    }
}

fn select(select: ScanSelect) -> ReadOptions {
    ReadOptions {
        select: Some(select),
        ..Default::default()
    }
}

#[test]
fn demo_bag_has_360_scans_of_681_beams_over_239_degrees() {
    let Some(path) = demo_bag() else { return };
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(ScanFormat::detect(&path, &bytes), Some(ScanFormat::RosBag));
    let scans = read_scans(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 360);
    for s in &scans {
        let b = s.scan.bearings_rad();
        assert_eq!(b.len(), 681);
        assert!(
            (b[0].to_degrees() + 119.5).abs() < BAG_ANGLE_TOL_DEG,
            "{}",
            b[0]
        );
        assert!(
            (b[680].to_degrees() - 119.5).abs() < BAG_ANGLE_TOL_DEG,
            "{}",
            b[680]
        );
        assert!((s.scan.max_range_m() - 5.6).abs() < F32_TOL_M);
    }
    // SOURCE.md: the first scan's ranges start 3.002, 3.009, 3.009 m.
    let first = &scans[0].scan;
    for (i, want) in [3.002, 3.009, 3.009].into_iter().enumerate() {
        assert!((first.ranges_m()[i] - want).abs() < F32_TOL_M, "beam {i}");
    }
    // Bag time 1282836371.07 .. 1282836406.88, 10 Hz.
    let stamps: Vec<f64> = scans.iter().map(|s| s.stamp_s.unwrap()).collect();
    assert!(stamps.windows(2).all(|w| w[1] > w[0]));
    assert!((stamps[0] - 1_282_836_371.0).abs() < 1.0, "{}", stamps[0]);
    assert!((stamps[359] - stamps[0] - 35.8).abs() < 0.5);
    // The topic by name gives the same scans.
    let by_name = ReadOptions {
        topic: Some("/scan".into()),
        ..Default::default()
    };
    assert_same_stamped(&read_scans(&path, &by_name).unwrap(), &scans);
}

#[test]
fn demo_bag_scan_by_index_window_or_fused() {
    let Some(path) = demo_bag() else { return };
    let all: Vec<StampedScan> = read_scans(&path, &ReadOptions::default()).unwrap();
    let first = read_scan(&path, &select(ScanSelect::Index(0))).unwrap();
    assert_same(&first, &all[0].scan);
    // The old `index` field still works; `select` wins over it.
    let old = ReadOptions {
        index: Some(7),
        ..Default::default()
    };
    assert_same(&read_scan(&path, &old).unwrap(), &all[7].scan);
    let both = ReadOptions {
        index: Some(7),
        ..select(ScanSelect::Index(0))
    };
    assert_same(&read_scan(&path, &both).unwrap(), &all[0].scan);
    // All (the default): the per-beam median of every scan.
    let scans: Vec<Scan> = all.iter().map(|s| s.scan.clone()).collect();
    let (fused, _) = fuse_median(&scans).unwrap();
    assert_same(&read_scan(&path, &ReadOptions::default()).unwrap(), &fused);
    assert_same(&read_scan(&path, &select(ScanSelect::All)).unwrap(), &fused);
    assert_ne!(fused.ranges_m()[..50], first.ranges_m()[..50]);
    // The first 5 s: about 50 scans at 10 Hz, fused.
    let window = select(ScanSelect::Window {
        start_s: 0.0,
        end_s: 5.0,
    });
    let picked = read_scans(&path, &window).unwrap();
    assert!((45..=55).contains(&picked.len()), "{}", picked.len());
    assert_same_stamped(&picked, &all[..picked.len()]);
    let late = select(ScanSelect::Window {
        start_s: 100.0,
        end_s: 200.0,
    });
    let e = read_scans(&path, &late).unwrap_err();
    assert!(matches!(e, IoError::Selection { .. }), "{e}");
    assert!(e.to_string().contains("the 360 scans span 35."), "{e}");
    let e = read_scan(&path, &select(ScanSelect::Index(360))).unwrap_err();
    assert!(
        matches!(e, IoError::IndexOutOfRange { count: 360, .. }),
        "{e}"
    );
}

#[test]
fn demo_bag_missing_topic_lists_the_laser_topics() {
    let Some(path) = demo_bag() else { return };
    let opts = ReadOptions {
        topic: Some("/base_scan".into()),
        ..Default::default()
    };
    let e = read_scans(&path, &opts).unwrap_err();
    let IoError::Topic { laser_topics, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(laser_topics, &["/scan".to_string()]);
    assert!(
        e.to_string()
            .ends_with("no topic /base_scan in the bag; laser scan topics: /scan"),
        "{e}"
    );
}

#[test]
fn truncated_demo_bag_names_the_record_offset() {
    let Some(path) = demo_bag() else { return };
    let bytes = std::fs::read(&path).unwrap();
    let dir = temp_dir("bag");
    // (cut, offset of the record it cuts): inside the first chunk (its record starts at byte
    // 4117), inside the connection record of the index section (byte 1029025).
    for (cut, record) in [(500_000, 4117), (1_030_000, 1_029_025)] {
        let cut_path = dir.join(format!("cut-{cut}.bag"));
        write_atomic(&cut_path, &bytes[..cut]).unwrap();
        let e = read_scans(&cut_path, &ReadOptions::default()).unwrap_err();
        assert!(
            matches!(e, IoError::Record { offset, .. } if offset == record),
            "{e}"
        );
        let msg = e.to_string();
        assert!(msg.starts_with(&format!("{}: byte {record}: ", cut_path.display())));
        assert!(msg.contains("runs past the end"), "{msg}");
    }
}

const ROSTOPIC_HEADER: &str = "%time,field.header.seq,field.header.stamp,field.header.frame_id,\
    field.angle_min,field.angle_max,field.angle_increment,field.time_increment,field.scan_time,\
    field.range_min,field.range_max,field.ranges0,field.ranges1,field.ranges2,field.ranges3";

#[test]
fn rostopic_csv_reads_three_messages() {
    let text = format!(
        "{ROSTOPIC_HEADER}\n\
         1282836371100000000,1,1282836371070000000,/laser,-1.5,1.5,1.0,0,0.1,0.02,5.6,1.0,2.0,nan,5.6\n\
         1282836371200000000,2,1282836371170000000,/laser,-1.5,1.5,1.0,0,0.1,0.02,5.6,1.5,2.0,3.0,7.0\n\
         1282836371300000000,3,1282836371270000000,/laser,-1.5,1.5,1.0,0,0.1,0.02,5.6,1.2,inf,0.01,4.0\n"
    );
    let path = temp_dir("rostopic").join("scan.csv");
    write_atomic(&path, text.as_bytes()).unwrap();
    assert_eq!(
        ScanFormat::detect(&path, text.as_bytes()),
        Some(ScanFormat::RostopicCsv)
    );
    let scans = read_scans(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 3);
    assert_eq!(scans[0].scan.bearings_rad(), &[-1.5, -0.5, 0.5, 1.5]);
    let nan = f64::NAN;
    let want = [
        [1.0, 2.0, nan, 5.6],
        [1.5, 2.0, 3.0, nan],
        [1.2, nan, nan, 4.0],
    ];
    for (s, w) in scans.iter().zip(want) {
        let back = Scan::new(s.scan.bearings_rad().to_vec(), w.to_vec(), 0.02, 5.6).unwrap();
        assert_same(&s.scan, &back);
    }
    let t = |s: &StampedScan| s.stamp_s.unwrap() - 1_282_836_371.0;
    assert!((t(&scans[0]) - 0.07).abs() < 1e-6 && (t(&scans[2]) - 0.27).abs() < 1e-6);
    // Fused: the median per beam; beam 1 returned in 2 of 3 scans; beam 0's returns (1.0, 1.5,
    // 1.2 m) vary too much to trust (MAD 0.2 m), no surface was seen twice, and it is dropped.
    let fused = read_scan(&path, &ReadOptions::default()).unwrap();
    assert_eq!(fused.range(0), None);
    assert_eq!(fused.range(1), Some(2.0));
    // A bad line is named.
    let bad = text.replace(",3.0,7.0", ",three,7.0");
    write_atomic(&path, bad.as_bytes()).unwrap();
    let e = read_scans(&path, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("{}:3: field 14 \"three\" is not a number", path.display())
    );
}

#[test]
fn urg_log_exp1_has_756_scans_of_682_beams() {
    let Some(path) = log("hokuyo-urg04lx-breezyslam-mines/exp1.dat") else {
        return;
    };
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(ScanFormat::detect(&path, &bytes), Some(ScanFormat::UrgLog));
    assert_eq!(
        ScanFormat::detect(Path::new("exp1.txt"), &bytes),
        Some(ScanFormat::UrgLog),
        "told by content"
    );
    let scans = read_scans(&path, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 756);
    assert!(scans.iter().all(|s| s.scan.len() == 682));
    let b = scans[0].scan.bearings_rad();
    assert!((b[0] + 120f64.to_radians()).abs() < TOL_RAD);
    assert!((b[681] - 120f64.to_radians()).abs() < TOL_RAD);
    // SOURCE.md: 74.6 s at ~10 Hz.
    let span = scans[755].stamp_s.unwrap() - scans[0].stamp_s.unwrap();
    assert!((span - 74.6).abs() < 0.1, "{span}");
    // The first line's ranges, token by token: 0 and error codes below 20 mm are no return.
    let text = String::from_utf8(bytes).unwrap();
    let tokens: Vec<i64> = text.lines().next().unwrap()[..]
        .split_ascii_whitespace()
        .skip(24)
        .take(682)
        .map(|t| t.parse().unwrap())
        .collect();
    let mut no_return = 0;
    for (i, mm) in tokens.iter().enumerate() {
        let want = (20..=5600).contains(mm).then(|| *mm as f64 / 1000.0);
        assert_eq!(scans[0].scan.range(i), want, "beam {i}");
        no_return += usize::from(want.is_none());
    }
    assert!(no_return > 0 && no_return < 682, "{no_return}");
}

// ROS 2 recordings: MCAP files written with the `mcap` crate and rosbag2 `.db3` files written
// with rusqlite (rosbag2's schema), each read back exactly; bad input named by file and place.

use crate::recordings::{db3_bytes, mcap_bytes, Db3Message, Db3Topic, McapMessage};
use lidarmap::io::{list_topics, Endian, LaserScanMsg, TopicInfo, MCAP_MAGIC, SQLITE_MAGIC};
use lidarmap::map::SensorSpec;
use std::collections::BTreeMap;

pub(crate) const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";

/// A UTM-30LX-like LaserScan: 1081 beams over ±135°, every field set, ranges of beam `i`
/// `1 + (i·k mod 97)/10` m with a few out of limits.
pub(crate) fn ros2_scan(sec: i32, nanosec: u32, k: usize, beams: usize) -> LaserScanMsg {
    let increment = 0.25f32.to_radians();
    let ranges_m = (0..beams)
        .map(|i| match i % 211 {
            0 => f32::NAN,
            1 => 0.01,  // Below range_min.
            2 => 100.0, // Beyond range_max.
            _ => 1.0 + ((i * k) % 97) as f32 / 10.0,
        })
        .collect();
    LaserScanMsg {
        stamp_sec: sec,
        stamp_nanosec: nanosec,
        frame_id: "laser_front".into(),
        angle_min_rad: -135f32.to_radians(),
        angle_max_rad: 135f32.to_radians(),
        angle_increment_rad: increment,
        time_increment_s: 1.736e-5,
        scan_time_s: 0.025,
        range_min_m: 0.023,
        range_max_m: 30.0,
        ranges_m,
        intensities: (0..beams).map(|i| i as f32).collect(),
    }
}

/// What the readers must make of a message: bearings `angle_min + i·increment` in f64 of the
/// f32 fields, ranges within `[range_min, range_max]` exactly as f64, the header stamp.
pub(crate) fn assert_reads_as(got: &StampedScan, msg: &LaserScanMsg) {
    let want = Scan::uniform(
        f64::from(msg.angle_min_rad),
        f64::from(msg.angle_increment_rad),
        msg.ranges_m.iter().map(|&r| f64::from(r)).collect(),
        f64::from(msg.range_min_m),
        f64::from(msg.range_max_m),
    )
    .unwrap();
    assert_same(&got.scan, &want);
    let stamp = f64::from(msg.stamp_sec) + f64::from(msg.stamp_nanosec) * 1e-9;
    assert_eq!(got.stamp_s, Some(stamp));
}

/// A message of a recording: topic, type, CDR bytes, log time [ns].
pub(crate) type BagMessage = (&'static str, &'static str, Vec<u8>, u64);

/// An MCAP of the messages, written with the `mcap` crate in chunks of 16 KiB.
pub(crate) fn write_mcap(path: &Path, messages: &[BagMessage], zstd: bool) {
    let compression = zstd.then_some(mcap::Compression::Zstd);
    let messages: Vec<McapMessage> = (messages.iter())
        .map(|(topic, ty, data, log_time)| (*topic, *ty, &data[..], *log_time))
        .collect();
    write_atomic(path, &mcap_bytes(&messages, compression, Some(16 * 1024))).unwrap();
}

/// Two laser topics of different byte order, each of 3 messages, and an odometry topic.
pub(crate) fn two_topic_messages() -> (Vec<LaserScanMsg>, Vec<LaserScanMsg>, Vec<BagMessage>) {
    let front: Vec<_> = (0..3)
        .map(|i| ros2_scan(1_700_000_000, 100_000_000 * i, 3 + i as usize, 1081))
        .collect();
    let rear: Vec<_> = (0..3)
        .map(|i| ros2_scan(1_700_000_001, 7 + i, 11, 541))
        .collect();
    let mut messages = Vec::new();
    for i in 0..3 {
        let t = 1_700_000_000_000_000_000 + i as u64 * 100_000_000;
        messages.push(("/front", LASER_SCAN, front[i].to_cdr(Endian::Little), t));
        messages.push(("/rear", LASER_SCAN, rear[i].to_cdr(Endian::Big), t + 1));
        messages.push(("/odom", "nav_msgs/msg/Odometry", vec![0, 1, 0, 0, 9], t + 2));
    }
    (front, rear, messages)
}

pub(crate) fn topic(t: &str) -> ReadOptions {
    ReadOptions {
        topic: Some(t.into()),
        select: Some(ScanSelect::All),
        ..Default::default()
    }
}

#[test]
fn cdr_laser_scans_round_trip_every_field_in_both_byte_orders() {
    let msg = ros2_scan(-5, 999_999_999, 7, 1081);
    for endian in [Endian::Little, Endian::Big] {
        let back = LaserScanMsg::decode(&msg.to_cdr(endian)).unwrap();
        // NaN ≠ NaN: compare the bits of the ranges, the rest as values.
        let bits = |m: &LaserScanMsg| m.ranges_m.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&msg), "{endian}");
        let no_ranges = |m: &LaserScanMsg| LaserScanMsg {
            ranges_m: vec![],
            ..m.clone()
        };
        assert_eq!(no_ranges(&back), no_ranges(&msg), "{endian}");
    }
}

#[test]
fn mcap_written_by_the_mcap_crate_reads_back_exactly() {
    let dir = temp_dir("mcap");
    let (front, rear, messages) = two_topic_messages();
    for zstd in [false, true] {
        // Told by content, whatever the name.
        let path = dir.join(format!("two-topics-{zstd}.bin"));
        write_mcap(&path, &messages, zstd);
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(MCAP_MAGIC));
        assert_eq!(ScanFormat::detect(&path, &bytes), Some(ScanFormat::Mcap));
        for (name, want) in [("/front", &front), ("/rear", &rear)] {
            let got = read_scans(&path, &topic(name)).unwrap();
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want.iter()) {
                assert_reads_as(g, w);
            }
        }
        // Every field survives the file: the messages as the `mcap` crate reads them back.
        let stream = mcap::MessageStream::new(&bytes).unwrap();
        let front_back: Vec<LaserScanMsg> = stream
            .map(Result::unwrap)
            .filter(|m| m.channel.topic == "/front")
            .map(|m| LaserScanMsg::decode(&m.data).unwrap())
            .collect();
        assert_eq!(front_back.len(), 3);
        for (b, w) in front_back.iter().zip(&front) {
            assert_eq!(b.frame_id, w.frame_id);
            assert_eq!(b.intensities, w.intensities);
            assert_eq!(
                (b.time_increment_s, b.scan_time_s, b.angle_max_rad),
                (w.time_increment_s, w.scan_time_s, w.angle_max_rad)
            );
        }
        // The topics, sorted, with their types and counts.
        let topics = list_topics(&path).unwrap().unwrap();
        let names: Vec<(&str, &str, usize)> = topics
            .iter()
            .map(|t: &TopicInfo| (t.topic.as_str(), t.msg_type.as_str(), t.messages))
            .collect();
        assert_eq!(
            names,
            [
                ("/front", LASER_SCAN, 3),
                ("/odom", "nav_msgs/msg/Odometry", 3),
                ("/rear", LASER_SCAN, 3)
            ]
        );
        // One scan by index, and the fused scan of a window, as for any format.
        let one = read_scan(
            &path,
            &ReadOptions {
                index: Some(2),
                ..topic("/rear")
            },
        )
        .unwrap();
        assert_same(&one, &read_scans(&path, &topic("/rear")).unwrap()[2].scan);
        let window = ReadOptions {
            select: Some(ScanSelect::Window {
                start_s: 0.0,
                end_s: 0.15,
            }),
            ..topic("/front")
        };
        assert_eq!(read_scans(&path, &window).unwrap().len(), 2);
        // A site file's sensor takes its topic the same way.
        let spec = SensorSpec {
            topic: Some("/rear".into()),
            ..SensorSpec::level("rear", &path)
        };
        assert_eq!(read_scan(&path, &spec.read_options()).unwrap().len(), 541);
    }
    assert_eq!(
        ScanFormat::detect(Path::new("x.mcap"), b""),
        Some(ScanFormat::Mcap)
    );
    // A rosbag2 folder stands for its one bag file.
    let folder = dir.join("rosbag2_2024_01_01");
    std::fs::create_dir_all(&folder).unwrap();
    write_atomic(
        &folder.join("metadata.yaml"),
        b"rosbag2_bagfile_information:\n",
    )
    .unwrap();
    write_mcap(&folder.join("rosbag2_2024_01_01_0.mcap"), &messages, true);
    assert_eq!(read_scans(&folder, &topic("/rear")).unwrap().len(), 3);
    write_mcap(&folder.join("rosbag2_2024_01_01_1.mcap"), &messages, true);
    let e = read_scans(&folder, &topic("/rear")).unwrap_err();
    assert!(
        e.to_string().ends_with(
            "holds 2: its metadata.yaml lists no relative_file_paths; name the file to read"
        ),
        "{e}"
    );
}

#[test]
fn mcap_topic_errors_list_the_laser_topics() {
    let dir = temp_dir("mcap-topics");
    let path = dir.join("two.mcap");
    write_mcap(&path, &two_topic_messages().2, true);
    let e = read_scans(&path, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "{}: several laser scan topics: choose one with the topic option; laser scan \
             topics: /front, /rear",
            path.display()
        )
    );
    let e = read_scans(&path, &topic("/scan")).unwrap_err();
    let IoError::Topic { laser_topics, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(laser_topics, &["/front".to_string(), "/rear".to_string()]);
    assert!(e.to_string().contains("no topic /scan in the file"), "{e}");
    let e = read_scans(&path, &topic("/odom")).unwrap_err();
    assert!(
        e.to_string()
            .contains("topic /odom carries nav_msgs/msg/Odometry, not laser scans"),
        "{e}"
    );
}

#[test]
fn mcap_bad_input_names_file_and_place() {
    let dir = temp_dir("mcap-bad");
    let good = dir.join("good.mcap");
    let (front, _, messages) = two_topic_messages();
    write_mcap(&good, &messages, true);
    let bytes = std::fs::read(&good).unwrap();
    // Every cut is an error naming the file and a byte, never a panic.
    for cut in (0..bytes.len()).step_by(bytes.len() / 40) {
        let path = dir.join("cut.mcap");
        write_atomic(&path, &bytes[..cut]).unwrap();
        let e = read_scans(&path, &topic("/front")).unwrap_err();
        let prefix = format!("{}: byte ", path.display());
        assert!(e.to_string().starts_with(&prefix), "cut {cut}: {e}");
    }
    // A damaged zstd chunk fails its CRC or its decompression.
    let mut damaged = bytes.clone();
    let mid = damaged.len() / 2;
    damaged[mid] ^= 0x55;
    let path = dir.join("damaged.mcap");
    write_atomic(&path, &damaged).unwrap();
    assert!(matches!(
        read_scans(&path, &topic("/front")),
        Err(IoError::Record { .. })
    ));
    // Different beam counts: each reads, fusing them is an error naming the scan.
    let mixed = dir.join("mixed.mcap");
    let short = ros2_scan(1_700_000_000, 5, 3, 1080);
    let t = 1_700_000_000_000_000_000;
    write_mcap(
        &mixed,
        &[
            ("/scan", LASER_SCAN, front[0].to_cdr(Endian::Little), t),
            ("/scan", LASER_SCAN, short.to_cdr(Endian::Little), t + 1),
        ],
        false,
    );
    assert_eq!(
        read_scans(&mixed, &ReadOptions::default()).unwrap().len(),
        2
    );
    let e = read_scan(&mixed, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "{}: scan 1 has 1080 beams at different bearings from the first scan's 1081",
            mixed.display()
        )
    );
    // NaN everywhere: in every range, or in the angles, or in the limits.
    let mut nan = ros2_scan(1_700_000_000, 0, 3, 100);
    nan.ranges_m = vec![f32::NAN; 100];
    let path = dir.join("nan.mcap");
    write_mcap(
        &path,
        &[
            ("/scan", LASER_SCAN, nan.to_cdr(Endian::Big), t),
            ("/scan", LASER_SCAN, nan.to_cdr(Endian::Little), t + 1),
        ],
        false,
    );
    let e = read_scans(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("none of the 2 messages of /scan has a valid range"),
        "{e}"
    );
    nan.angle_increment_rad = f32::NAN;
    write_mcap(
        &path,
        &[
            ("/scan", LASER_SCAN, front[0].to_cdr(Endian::Big), t),
            ("/scan", LASER_SCAN, nan.to_cdr(Endian::Big), t),
        ],
        false,
    );
    let e = read_scans(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(": /scan message 1: beam 0: bearing is not a finite number"),
        "{e}"
    );
    nan.angle_increment_rad = 0.01;
    nan.range_max_m = f32::NAN;
    write_mcap(
        &path,
        &[("/scan", LASER_SCAN, nan.to_cdr(Endian::Big), t)],
        false,
    );
    let e = read_scans(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains(": /scan message 0: range limits [0.023"), "{e}");
}

/// A `.db3` file of the messages, as rosbag2's sqlite3 storage writes them: topics numbered from
/// 1 as they first come, serialised as CDR.
pub(crate) fn write_db3(path: &Path, messages: &[BagMessage]) {
    let mut ids: BTreeMap<&str, i64> = BTreeMap::new();
    let mut topics: Vec<Db3Topic> = Vec::new();
    let mut rows: Vec<Db3Message> = Vec::new();
    for (name, ty, data, t) in messages {
        let next = ids.len() as i64 + 1;
        let id = *ids.entry(name).or_insert_with(|| {
            topics.push((next, name, ty, "cdr"));
            next
        });
        rows.push((id, *t as i64, data));
    }
    write_atomic(path, &db3_bytes(&topics, &rows)).unwrap();
}

#[test]
fn db3_written_as_rosbag2_does_reads_back_exactly() {
    let dir = temp_dir("db3");
    let (front, rear, messages) = two_topic_messages();
    let path = dir.join("rosbag2_0.db3");
    write_db3(&path, &messages);
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(SQLITE_MAGIC));
    assert_eq!(
        ScanFormat::detect(Path::new("x"), &bytes),
        Some(ScanFormat::Db3)
    );
    assert_eq!(
        ScanFormat::detect(Path::new("x.db3"), b""),
        Some(ScanFormat::Db3)
    );
    for (name, want) in [("/front", &front), ("/rear", &rear)] {
        let got = read_scans(&path, &topic(name)).unwrap();
        assert_eq!(got.len(), 3);
        for (g, w) in got.iter().zip(want.iter()) {
            assert_reads_as(g, w);
        }
    }
    let topics = list_topics(&path).unwrap().unwrap();
    assert_eq!(topics.len(), 3);
    assert!(topics.iter().all(|t| t.messages == 3));
    // Gzipped, it reads from memory the same.
    let gz_path = dir.join("rosbag2_0.db3.gz");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &bytes).unwrap();
    write_atomic(&gz_path, &gz.finish().unwrap()).unwrap();
    assert_same_stamped(
        &read_scans(&gz_path, &topic("/rear")).unwrap(),
        &read_scans(&path, &topic("/rear")).unwrap(),
    );
    // The missing topic lists the laser topics.
    let e = read_scans(&path, &topic("/scan")).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("no topic /scan in the file; laser scan topics: /front, /rear"),
        "{e}"
    );
}

#[test]
fn db3_bad_input_names_file_and_place() {
    let dir = temp_dir("db3-bad");
    let path = dir.join("bad.db3");
    let good = ros2_scan(1_700_000_000, 0, 3, 100);
    let mut cut = good.to_cdr(Endian::Little);
    cut.truncate(60);
    let t = 1_700_000_000_000_000_000;
    write_db3(
        &path,
        &[
            ("/scan", LASER_SCAN, good.to_cdr(Endian::Little), t),
            ("/scan", LASER_SCAN, cut, t + 1),
        ],
    );
    let e = read_scans(&path, &ReadOptions::default()).unwrap_err();
    assert!(
        e.to_string().starts_with(&format!(
            "{}: /scan message 1 (table messages, row id 2): byte ",
            path.display()
        )),
        "{e}"
    );
    // A truncated database is an error, never a panic.
    let bytes = std::fs::read(&path).unwrap();
    for len in [16, 100, bytes.len() / 2, bytes.len() - 1] {
        let cut_path = dir.join("cut.db3");
        write_atomic(&cut_path, &bytes[..len]).unwrap();
        let e = read_scans(&cut_path, &ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().starts_with(&cut_path.display().to_string()),
            "{e}"
        );
    }
    // NaN everywhere.
    let mut nan = good.clone();
    nan.ranges_m.iter_mut().for_each(|r| *r = f32::NAN);
    write_db3(
        &path,
        &[("/scan", LASER_SCAN, nan.to_cdr(Endian::Little), t)],
    );
    let e = read_scans(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("table messages: none of the 1 messages of /scan has a valid range"),
        "{e}"
    );
}
