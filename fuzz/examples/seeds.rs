//! Seed corpora for the fuzz targets: small valid inputs of every format, made by the library's
//! own writers where it has one (CSV, CDR, PCD, PLY, map_server maps, site files) and otherwise
//! with its tests' writers (ROS 1 bags record by record, MCAP with the `mcap` crate, `.db3` with
//! rusqlite in rosbag2's schema: `crates/lidarmap/src/io/test_support/`, included below) or as
//! its tests make them (SCIP replies with the codec's encoder and checksum).
//!
//! `cargo run --manifest-path fuzz/Cargo.toml --example seeds [DIR]` writes
//! `DIR/<target>/seed-<name>` (default DIR: `fuzz/corpus`), replacing earlier seeds of the same
//! name and leaving the rest of each corpus alone. `fuzz/run` calls it.

use lidarmap::capture::scip::{checksum, encode, Command, DATA_LINE_BYTES};
use lidarmap::geometry::{Point, Pose2};
use lidarmap::io::occupancy::{write_map_server, Cell, Grid};
use lidarmap::io::pcd::write_pcd;
use lidarmap::io::ply::write_ply;
use lidarmap::io::{to_csv_string, write_csv_scans, Endian, LaserScanMsg, StampedScan};
use lidarmap::map::{MergedMap, Placement, SensorCloud, SensorSpec, Site, SiteParams, TreePair};
use lidarmap::scan::Scan;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

// The writers the library's io tests use: ROS 1 bags record by record, rosbag2 `.db3` and MCAP
// files; std and the writer crates only, so they build here too.
#[path = "../../crates/lidarmap/src/io/test_support/recordings.rs"]
mod recordings;
#[path = "../../crates/lidarmap/src/io/test_support/ros1_bag.rs"]
mod ros1_bag;

type Seeds = Vec<(&'static str, Vec<u8>)>;

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus"));
    let work = std::env::temp_dir().join(format!("lidarmap-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&work).unwrap();
    let targets: [(&str, Seeds); 15] = [
        ("csv", csv()),
        ("carmen", carmen()),
        ("rosbag", rosbag::seeds()),
        ("rostopic_csv", rostopic_csv()),
        ("urg_log", urg_log()),
        ("cdr", cdr()),
        ("mcap", mcap_seeds()),
        ("db3", db3()),
        ("pcd", pcd(&work)),
        ("ply", ply(&work)),
        ("occupancy", occupancy(&work)),
        ("site", site()),
        ("scip", scip::stream()),
        ("scip_session", scip::stream()),
        ("rosbag2_metadata", rosbag2_metadata()),
    ];
    let mut written = 0;
    for (target, seeds) in targets {
        let folder = dir.join(target);
        std::fs::create_dir_all(&folder).unwrap();
        for (name, bytes) in seeds {
            if let Err(e) = check(target, &bytes) {
                panic!("seed {target}/{name} does not read: {e}");
            }
            std::fs::write(folder.join(format!("seed-{name}")), bytes).unwrap();
            written += 1;
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    println!("{written} seeds in {}", dir.display());
}

/// Whether a seed reads without error, as its target reads it (the session seeds are checked by
/// the session target's run; the other SCIP seeds hold single replies).
fn check(target: &str, bytes: &[u8]) -> Result<(), String> {
    use lidarmap::io::{pcd, ply, ReadOptions};
    let opts = &ReadOptions::default();
    let text = || std::str::from_utf8(bytes).map_err(|e| e.to_string());
    let path = Path::new("seed");
    let e = |e: &dyn std::fmt::Display| e.to_string();
    match target {
        "csv" => lidarmap::io::parse_csv(text()?, path, opts)
            .map(drop)
            .map_err(|x| e(&x)),
        "carmen" => lidarmap::io::parse_carmen(text()?, path, opts)
            .map(drop)
            .map_err(|x| e(&x)),
        "rostopic_csv" => lidarmap::io::parse_rostopic_csv(text()?, path, opts)
            .map(drop)
            .map_err(|x| e(&x)),
        "urg_log" => lidarmap::io::parse_urg_log(text()?, path, opts)
            .map(drop)
            .map_err(|x| e(&x)),
        "rosbag" => lidarmap::io::parse_rosbag(bytes, path, &topic())
            .map(drop)
            .map_err(|x| e(&x)),
        "mcap" => lidarmap::io::parse_mcap(bytes, path, &topic())
            .map(drop)
            .map_err(|x| e(&x)),
        "db3" => lidarmap::io::parse_db3(bytes, path, &topic())
            .map(drop)
            .map_err(|x| e(&x)),
        "cdr" => LaserScanMsg::decode(bytes)
            .or_else(|_| LaserScanMsg::decode_multi_echo(bytes))
            .map(drop)
            .map_err(|x| e(&x)),
        "pcd" => pcd::read_pcd(bytes).map(drop).map_err(|x| e(&x)),
        "ply" => ply::read_ply(bytes).map(drop).map_err(|x| e(&x)),
        "occupancy" => {
            let nul = bytes.iter().position(|&b| b == 0).ok_or("no NUL")?;
            let yaml = std::str::from_utf8(&bytes[..nul]).map_err(|x| e(&x))?;
            let meta = lidarmap::sim::MapMetadata::parse(yaml, Path::new("map.yaml"))
                .map_err(|x| e(&x))?;
            let image = lidarmap::sim::parse_pgm(&bytes[nul + 1..]).map_err(|x| e(&x))?;
            lidarmap::sim::OccupancyGrid::from_pgm(&meta, &image)
                .map(drop)
                .ok_or_else(|| "no grid".to_string())
        }
        _ => Ok(()),
    }
}

/// The options the recording seeds are checked with: their laser topic `/scan`.
fn topic() -> lidarmap::io::ReadOptions {
    lidarmap::io::ReadOptions {
        topic: Some("/scan".into()),
        ..Default::default()
    }
}

/// A UTM-30LX-like scan of `n` beams 0.25° apart, with one no-return beam.
fn scan(n: usize, offset_m: f64) -> Scan {
    let ranges = (0..n)
        .map(|i| {
            if i == 2 {
                f64::NAN
            } else {
                1.0 + offset_m + 0.1 * i as f64
            }
        })
        .collect();
    Scan::uniform(-0.3, 0.25f64.to_radians(), ranges, 0.023, 30.0).unwrap()
}

fn csv() -> Seeds {
    let stamped = |t| StampedScan {
        scan: scan(6, t),
        stamp_s: Some(t),
    };
    let mut stamps = Vec::new();
    write_csv_scans(&[stamped(0.0), stamped(0.025)], &mut stamps).unwrap();
    let other = "# max_range_m = 10\n# min_range_m = 0.1\nangle_rad,range_mm,intensity\n\
                 -0.5,1500,7\n0,,0\n0.5,nan,1\n1.0,2250.5,3\n";
    vec![
        ("one", to_csv_string(&scan(8, 0.0)).into_bytes()),
        ("stamped", stamps),
        ("rad-mm", other.as_bytes().to_vec()),
    ]
}

fn carmen() -> Seeds {
    let flaser = "# comment\nPARAM robot_front_laser_max 50 h 0\nODOM 1 2 3 0 0 0 1 h 1\n\
                  FLASER 5 1.0 2.0 3.0 4.0 80.5 1.5 -2.0 0.75 1.5 -2.0 0.75 12.25 host 12.25\n\
                  FLASER 4 1 2 3 4 0 0 0 0 0 0 13 h 13\n";
    let others = "ROBOTLASER1 0 -1.5 3.0 0.75 10.0 0.01 0 5 1 2 3 4 10 2 0.5 0.5 \
                  0.1 0.2 0.3 1 2 3 0 0 0 0 0 55.5 host 55.5\n\
                  RAWLASER2 0 -1.0 2.0 1.0 4.0 0.01 0 3 1 2 3 0 7.5 host 7.5\n";
    vec![
        ("flaser", flaser.as_bytes().to_vec()),
        ("robotlaser-rawlaser", others.as_bytes().to_vec()),
    ]
}

fn rostopic_csv() -> Seeds {
    let text = "%time,field.header.seq,field.header.stamp,field.header.frame_id,\
        field.angle_min,field.angle_max,field.angle_increment,field.time_increment,\
        field.scan_time,field.range_min,field.range_max,field.ranges0,field.ranges1,\
        field.ranges2,field.ranges3,field.intensities0\n\
        1282836371100000000,1,1282836371070000000,/laser,-1.5,1.5,1.0,0,0.1,0.02,5.6,1.0,2.0,nan,5.6,3\n\
        1282836371200000000,2,0,/laser,-1.5,1.5,1.0,0,0.1,0.02,5.6,1.5,2.0,3.0,7.0,4\n";
    vec![("two", text.as_bytes().to_vec())]
}

fn urg_log() -> Seeds {
    // Token 0 the time [µs], 23 robot fields (tokens 4 and 7 decimals), 682 ranges [mm], one more.
    let line = |time_us: u64| {
        let mut t = vec![time_us.to_string()];
        t.extend((1..24).map(|i| {
            if i == 4 || i == 7 {
                "0.5".into()
            } else {
                i.to_string()
            }
        }));
        t.extend((0..682).map(|i| ((i * 7) % 5000).to_string()));
        t.push("0".into());
        t.join(" ")
    };
    vec![(
        "two",
        format!("{}\n\n{}\n", line(1_000), line(101_000)).into_bytes(),
    )]
}

/// A LaserScan of `n` beams with intensities.
fn laser_msg(sec: i32, n: usize) -> LaserScanMsg {
    LaserScanMsg {
        stamp_sec: sec,
        stamp_nanosec: 250_000_000,
        frame_id: "laser".into(),
        angle_min_rad: -1.0,
        angle_max_rad: -1.0 + 0.5 * (n as f32 - 1.0),
        angle_increment_rad: 0.5,
        time_increment_s: 0.0,
        scan_time_s: 0.025,
        range_min_m: 0.1,
        range_max_m: 10.0,
        ranges_m: (0..n).map(|i| 1.0 + i as f32).collect(),
        intensities: (0..n).map(|i| i as f32).collect(),
    }
}

/// A MultiEchoLaserScan, little-endian, written by hand: beams of two, none and one echo.
fn multi_echo() -> Vec<u8> {
    let mut b = vec![0, 1, 0, 0];
    let u = |b: &mut Vec<u8>, v: u32| b.extend(v.to_le_bytes());
    for v in [0, 0, 6] {
        u(&mut b, v); // stamp 0 s 0 ns, frame_id of 6 bytes.
    }
    b.extend(b"laser\0\0\0");
    for v in [-1.0f32, 0.0, 1.0, 0.0, 0.1, 0.1, 10.0] {
        u(&mut b, v.to_bits());
    }
    for _ in 0..2 {
        u(&mut b, 3);
        for echoes in [&[1.0f32, 9.0][..], &[], &[2.0]] {
            u(&mut b, echoes.len() as u32);
            echoes.iter().for_each(|e| u(&mut b, e.to_bits()));
        }
    }
    b
}

fn cdr() -> Seeds {
    vec![
        ("le", laser_msg(7, 5).to_cdr(Endian::Little)),
        ("be", laser_msg(-7, 3).to_cdr(Endian::Big)),
        ("multi-echo", multi_echo()),
    ]
}

const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
const MULTI_ECHO: &str = "sensor_msgs/msg/MultiEchoLaserScan";

/// (topic, type, message) of a small ROS 2 bag: two laser topics and an odometry one.
fn ros2_messages() -> Vec<(&'static str, &'static str, Vec<u8>)> {
    vec![
        ("/scan", LASER_SCAN, laser_msg(5, 4).to_cdr(Endian::Little)),
        ("/odom", "nav_msgs/msg/Odometry", vec![0, 1, 0, 0, 9]),
        ("/scan", LASER_SCAN, laser_msg(6, 4).to_cdr(Endian::Big)),
        ("/echoes", MULTI_ECHO, multi_echo()),
    ]
}

fn mcap_seeds() -> Seeds {
    let messages = ros2_messages();
    let logged: Vec<recordings::McapMessage> = (messages.iter().enumerate())
        .map(|(i, (topic, ty, data))| (*topic, *ty, &data[..], 1_000_000_000 * (i as u64 + 1)))
        .collect();
    let file = |compression| recordings::mcap_bytes(&logged, compression, None);
    vec![
        ("plain", file(None)),
        ("zstd", file(Some(mcap::Compression::Zstd))),
        ("lz4", file(Some(mcap::Compression::Lz4))),
    ]
}

/// Bytes of a `.db3` seed's pages: the least SQLite allows, to keep the file small.
const DB3_PAGE_BYTES: u32 = 512;

fn db3() -> Seeds {
    let messages = ros2_messages();
    let mut ids: BTreeMap<&str, i64> = BTreeMap::new();
    let (mut topics, mut rows) = (Vec::new(), Vec::new());
    for (i, (name, ty, data)) in messages.iter().enumerate() {
        let next = ids.len() as i64 + 1;
        let id = *ids.entry(name).or_insert_with(|| {
            topics.push((next, *name, *ty, "cdr"));
            next
        });
        rows.push((id, 1_700_000_000_000_000_000i64 + i as i64, &data[..]));
    }
    let file = recordings::db3_bytes_paged(DB3_PAGE_BYTES, &topics, &rows);
    vec![("humble", file)]
}

/// A map of two placed sensors with three returns each.
fn merged_map() -> MergedMap {
    let placement = |name: &str, x| Placement {
        name: name.into(),
        world_from_sensor: Some(Pose2::new(x, 0.5, 0.1)),
        height_m: Some(1.2),
        pitch_rad: 0.0,
        covariance: [[0.0; 3]; 3],
        note: None,
    };
    let cloud = |sensor, x| SensorCloud {
        sensor,
        world_from_sensor: Pose2::new(x, 0.5, 0.1),
        origin_z_m: 1.2,
        hits_world: vec![
            Point::new(x + 1.0, 0.5),
            Point::new(x, 2.0),
            Point::new(x - 1.5, -1.0),
        ],
        hits_z_m: vec![1.2, 1.1, 1.3],
    };
    MergedMap {
        placements: vec![placement("L1", 0.0), placement("L2", 3.0)],
        clouds: vec![cloud(0, 0.0), cloud(1, 3.0)],
    }
}

fn pcd(work: &Path) -> Seeds {
    let path = work.join("map.pcd");
    write_pcd(&path, &merged_map()).unwrap();
    let ascii = "# .PCD v0.7\nVERSION 0.7\nFIELDS label x y z rgb\nSIZE 2 8 4 4 4\nTYPE U F F F I\n\
                 COUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n\
                 3 1.5 -2.25 4 0\n0 0 0 -1 255\n";
    vec![
        ("binary", std::fs::read(&path).unwrap()),
        ("ascii", ascii.as_bytes().to_vec()),
    ]
}

fn ply(work: &Path) -> Seeds {
    let path = work.join("map.ply");
    write_ply(&path, &merged_map()).unwrap();
    let ascii = "ply\nformat ascii 1.0\ncomment by hand\nelement vertex 2\nproperty float x\n\
                 property double y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
                 property uchar blue\nproperty int sensor\nelement face 0\n\
                 property list uchar int vertex_indices\nend_header\n\
                 1.5 -2.25 4 255 0 0 1\n0 0 -1 0 255 0 0\n";
    vec![
        ("binary", std::fs::read(&path).unwrap()),
        ("ascii", ascii.as_bytes().to_vec()),
    ]
}

/// The occupancy target's input: the YAML, a NUL, the image.
fn yaml_and_image(yaml: &[u8], image: &[u8]) -> Vec<u8> {
    [yaml, b"\0", image].concat()
}

fn occupancy(work: &Path) -> Seeds {
    let cells = [Cell::Occupied, Cell::Free, Cell::Unknown, Cell::Free];
    let grid = Grid {
        width: 4,
        height: 3,
        resolution_m: 0.05,
        origin_m: Point::new(-1.0, -0.5),
        cells: (0..12).map(|i| cells[i % 4]).collect(),
    };
    let (pgm, yaml) = (work.join("map.pgm"), work.join("map.yaml"));
    write_map_server(&pgm, &yaml, &grid).unwrap();
    let (pgm, yaml) = (std::fs::read(pgm).unwrap(), std::fs::read(yaml).unwrap());
    let plain_yaml = "image: \"map.pgm\"  # a comment\nmode: raw\nresolution: 0.1\n\
                      origin: [-2.0, 1.5, 0.25]\nnegate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.2\n";
    let plain = "P2\n# plain, 16-bit\n3 2\n1000\n0 500 1000\n101 7 999\n";
    let wide = [&b"P5 2 2 65535\n"[..], &[0, 0, 255, 255, 128, 0, 0, 1]].concat();
    vec![
        ("map-saver", yaml_and_image(&yaml, &pgm)),
        (
            "plain",
            yaml_and_image(plain_yaml.as_bytes(), plain.as_bytes()),
        ),
        ("wide", yaml_and_image(&yaml, &wide)),
    ]
}

fn site() -> Seeds {
    // The folder the site target puts its site file in; `to_toml` makes paths relative to it.
    let dir = Path::new("/site");
    let sensor = |name: &str, scan: &str| SensorSpec::level(name, dir.join(scan));
    let mut params = SiteParams::default();
    params.map.min_score = 0.25;
    let site = Site {
        sensors: vec![
            SensorSpec {
                height_m: Some(1.2),
                pitch_rad: 2f64.to_radians(),
                topic: Some("/scan".into()),
                index: Some(0),
                ..sensor("L1", "scans/l1.csv")
            },
            sensor("L2", "scans/l2.csv"),
            sensor("L3", "a.csv"),
        ],
        reference: 0,
        pairs: vec![TreePair { from: 0, to: 1 }, TreePair { from: 1, to: 2 }],
        params,
    };
    let readme = "reference = \"L1\"\n[[sensor]]\nname = \"L1\"\nscan = \"scans/l1.csv\"\n\
                  height_m = 1.2\npitch_deg = 0.0\ntopic = \"/scan\"\nindex = 0\n[[sensor]]\n\
                  name = \"L2\"\nscan = \"scans/l2.csv\"\n[[pair]]\nfrom = \"L1\"\nto = \"L2\"\n\
                  [register]\n[map]\n";
    vec![
        ("readme", readme.as_bytes().to_vec()),
        ("written", site.to_toml(dir).into_bytes()),
    ]
}

/// `metadata.yaml` as rosbag2 writes it (Humble, Jazzy), naming the parts the target's folder
/// holds.
fn rosbag2_metadata() -> Seeds {
    let humble = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  \
        duration:\n    nanoseconds: 10049942409\n  starting_time:\n    \
        nanoseconds_since_epoch: 1662463395131549434\n  message_count: 101\n  \
        topics_with_message_count:\n    - topic_metadata:\n        name: /scan\n        \
        type: sensor_msgs/msg/LaserScan\n        serialization_format: cdr\n        \
        offered_qos_profiles: \"- history: 3\\n  depth: 0\\n  reliability: 1\"\n      \
        message_count: 101\n  compression_format: \"\"\n  compression_mode: \"\"\n  \
        relative_file_paths:\n    - bag_0.db3\n  files:\n    - path: bag_0.db3\n      \
        message_count: 101\n";
    let jazzy = "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  \
        topics_with_message_count:\n    - topic_metadata:\n        name: /scan\n        \
        offered_qos_profiles:\n          - history: keep_last\n            depth: 10\n      \
        message_count: 2\n  compression_format: zstd\n  compression_mode: FILE\n  \
        relative_file_paths:\n  - 'bag_0.db3'  # a comment\n  - \"bag_1.mcap.zstd\"\n  \
        custom_data: ~\n  ros_distro: jazzy\n";
    let flow = "rosbag2_bagfile_information:\n  compression_format: zstd\n  \
        compression_mode: MESSAGE\n  relative_file_paths: [bag_0.db3, \"bag_1.mcap.zstd\"]\n";
    vec![
        ("humble", humble.as_bytes().to_vec()),
        ("jazzy", jazzy.as_bytes().to_vec()),
        ("flow", flow.as_bytes().to_vec()),
    ]
}

/// SCIP 2.0 replies as a UTM-30LX-EW sends them, made with the codec's encoder and checksum.
mod scip {
    use super::*;

    /// A reply block: the lines, each followed by LF, and the closing empty line.
    fn block(lines: &[Vec<u8>]) -> Vec<u8> {
        let mut out = Vec::new();
        for l in lines {
            out.extend_from_slice(l);
            out.push(b'\n');
        }
        out.push(b'\n');
        out
    }

    /// A line with its checksum appended (over the bytes before a `;` for VV/PP fields, as
    /// the firmware sends them).
    fn summed(body: &[u8]) -> Vec<u8> {
        let over = body.strip_suffix(b";").unwrap_or(body);
        [body, &[checksum(over)]].concat()
    }

    fn reply(echo: &str, status: &str, payload: &[Vec<u8>]) -> Vec<u8> {
        let mut lines = vec![echo.as_bytes().to_vec(), summed(status.as_bytes())];
        lines.extend(payload.iter().cloned());
        block(&lines)
    }

    fn fields(pairs: &[(&str, &str)]) -> Vec<Vec<u8>> {
        pairs
            .iter()
            .map(|(k, v)| summed(format!("{k}:{v};").as_bytes()))
            .collect()
    }

    /// A scan reply of `steps` ranges [mm] stamped `timestamp_ms`.
    fn scan_reply(echo: &str, status: &str, timestamp_ms: u32, steps: usize) -> Vec<u8> {
        let mut payload = vec![summed(&encode(timestamp_ms, 4))];
        let data: Vec<u8> = (0..steps)
            .flat_map(|i| encode(if i == 1 { 5 } else { 1000 + 37 * i as u32 }, 3))
            .collect();
        payload.extend(data.chunks(DATA_LINE_BYTES).map(summed));
        reply(echo, status, &payload)
    }

    /// Seeds of a whole session (its first byte: 2 scans) and of single replies.
    pub fn stream() -> Seeds {
        // A sensor of 25 steps (AMIN 0 … AMAX 24), so a scan's data spans two lines.
        let (amin, amax) = (0, 24);
        let steps = (amax - amin + 1) as usize;
        let md = Command::Md {
            start: amin,
            end: amax,
            cluster: 1,
            interval: 0,
            scans: 2,
        }
        .line();
        let echo = |left: u32| format!("{}{left:02}", &md[..13]);
        let vv = fields(&[
            ("VEND", "Hokuyo Automatic Co.,Ltd."),
            ("PROD", "SOKUIKI Sensor TOP-URG UTM-30LX-EW"),
            ("FIRM", "1.1.2(18/Jan./2012)"),
            ("PROT", "SCIP 2.0"),
            ("SERI", "H1309999"),
        ]);
        let amax_text = amax.to_string();
        let pp = fields(&[
            ("MODL", "UTM-30LX-EW"),
            ("DMIN", "23"),
            ("DMAX", "60000"),
            ("ARES", "1440"),
            ("AMIN", "0"),
            ("AMAX", &amax_text),
            ("AFRT", "12"),
            ("SCAN", "2400"),
        ]);
        let session = [
            vec![1u8], // The session target's scan count: 1 + 1 % 3 = 2.
            reply("SCIP2.0", "0E", &[]),
            reply("VV", "00", &vv),
            reply("PP", "00", &pp),
            reply("BM", "00", &[]),
            reply(&md, "00", &[]),
            scan_reply(&echo(1), "99", 1000, steps),
            scan_reply(&echo(0), "99", 1025, steps),
            reply("QT", "00", &[]),
        ]
        .concat();
        let gd = Command::Gd {
            start: amin,
            end: amax,
            cluster: 1,
        }
        .line();
        vec![
            ("session", session),
            (
                "gd",
                [vec![25u8], scan_reply(&gd, "00", 77, steps)].concat(),
            ),
            ("status-error", [vec![0u8], reply("BM", "01", &[])].concat()),
        ]
    }
}

/// ROS 1 bags, format 2.0, written as the reader's tests write them.
mod rosbag {
    use super::*;
    use crate::ros1_bag::{bag, chunk, connection, laser_scan, message, record, OP_INDEX_DATA};

    /// A LaserScan (or MultiEcho) of `ranges`, stamped `secs` s and 0.5 s.
    fn laser(secs: u32, ranges: &[f32], multi_echo: bool) -> Vec<u8> {
        laser_scan(secs, 500_000_000, ranges, multi_echo)
    }

    /// A closed bag of one chunk: the bag header, the chunk, its index data, then the index
    /// (the connections again, the chunk info). The odometry message holds `odometry`.
    fn closed_bag(compression: &str, multi_echo: bool, odometry: &[u8]) -> Vec<u8> {
        let ty = if multi_echo {
            "sensor_msgs/MultiEchoLaserScan"
        } else {
            "sensor_msgs/LaserScan"
        };
        let inner = [
            connection(0, "/scan", ty),
            message(0, 100, 0, &laser(100, &[1.0, 2.0, 0.05, 3.5], multi_echo)),
            connection(1, "/odom", "nav_msgs/Odometry"),
            message(1, 100, 0, odometry),
            message(
                0,
                101,
                0,
                &laser(101, &[1.5, f32::NAN, 11.0, 3.0], multi_echo),
            ),
        ]
        .concat();
        let index_data = {
            let (ver, conn, count) = (1u32.to_le_bytes(), 0u32.to_le_bytes(), 1u32.to_le_bytes());
            let fields: [(&str, &[u8]); 4] = [
                ("op", &[OP_INDEX_DATA]),
                ("ver", &ver),
                ("conn", &conn),
                ("count", &count),
            ];
            record(&fields, &[0; 12])
        };
        let records = [chunk(compression, &inner), index_data];
        bag(&records, &[connection(0, "/scan", ty)], 2, 1)
    }

    pub fn seeds() -> Seeds {
        // A chunk packing 64 KiB of zeros some 250-fold: well within the unpack limit (64 MiB
        // or 16× the packed size), a start for the fuzzer to push its size field past it.
        let zeros = vec![0; 64 << 10];
        vec![
            ("none", closed_bag("none", false, b"odometry")),
            ("bz2", closed_bag("bz2", false, b"odometry")),
            ("lz4", closed_bag("lz4", false, b"odometry")),
            ("multi-echo", closed_bag("none", true, b"odometry")),
            ("lz4-zeros", closed_bag("lz4", false, &zeros)),
        ]
    }
}
