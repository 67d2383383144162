//! Integration tests: rosbag2 folders. Bags split into several `.db3` or `.mcap` files, and bags
//! compressed with zstd per file and per message, written here as rosbag2 writes them (with the
//! writers of `io.rs`) and read back exactly as the unsplit, uncompressed recording; bad input
//! (a missing part, a corrupt zstd frame or stream, an unknown compression) named by file.

use super::io::{
    assert_reads_as, assert_same_stamped, temp_dir, topic, two_topic_messages, write_db3,
    write_mcap, BagMessage,
};
use lidarmap::io::{
    list_topics, open_rosbag2, read_scans, write_atomic, IoError, ReadOptions, Rosbag2Compression,
    ScanFormat, ScanSelect,
};
use std::path::{Path, PathBuf};

/// zstd level rosbag2 compresses with by default.
const ZSTD_LEVEL: i32 = 1;

/// A bag file of `messages`: `.db3` or `.mcap` by `ext`.
fn write_part(path: &Path, messages: &[BagMessage]) {
    if path.extension().is_some_and(|e| e == "db3") {
        write_db3(path, messages);
    } else {
        write_mcap(path, messages, false);
    }
}

/// `metadata.yaml` as rosbag2 (Humble) writes it, listing `files` in order.
fn metadata(storage: &str, files: &[&str], format: &str, mode: &str) -> String {
    let mut yaml = format!(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  \
         duration:\n    nanoseconds: 200000002\n  starting_time:\n    \
         nanoseconds_since_epoch: 1700000000000000000\n  message_count: 9\n  \
         topics_with_message_count:\n    - topic_metadata:\n        name: /front\n        \
         type: sensor_msgs/msg/LaserScan\n        serialization_format: cdr\n        \
         offered_qos_profiles: \"- history: 3\\n  depth: 0\\n  reliability: 1\\n  \
         durability: 2\\n  avoid_ros_namespace_conventions: false\"\n      message_count: 3\n  \
         compression_format: \"{format}\"\n  compression_mode: \"{mode}\"\n  \
         relative_file_paths:\n"
    );
    for f in files {
        yaml += &format!("    - {f}\n");
    }
    yaml += "  files:\n";
    for f in files {
        yaml += &format!(
            "    - path: {f}\n      starting_time:\n        nanoseconds_since_epoch: 0\n      \
             duration:\n        nanoseconds: 0\n      message_count: 3\n"
        );
    }
    yaml
}

/// The messages, each one's data a zstd frame (rosbag2's `compression_mode: MESSAGE`).
fn zstd_each(messages: &[BagMessage]) -> Vec<BagMessage> {
    let pack = |data: &[u8]| zstd::encode_all(data, ZSTD_LEVEL).unwrap();
    (messages.iter())
        .map(|(t, ty, data, time)| (*t, *ty, pack(data), *time))
        .collect()
}

/// A rosbag2 folder of the messages split into parts named `{stem}_{i}.{ext}`, the first at
/// index 9 so that their names do not sort in recording order (`_10` < `_9`); with `zstd_file`
/// each part is compressed whole (`.zstd` appended), with `zstd_message` each message.
fn split_bag(
    name: &str,
    ext: &str,
    messages: &[BagMessage],
    cuts: &[usize],
    zstd_file: bool,
    zstd_message: bool,
) -> PathBuf {
    let folder = temp_dir(name);
    let messages = if zstd_message {
        zstd_each(messages)
    } else {
        messages.to_vec()
    };
    let bounds: Vec<usize> = [0]
        .into_iter()
        .chain(cuts.iter().copied())
        .chain([messages.len()])
        .collect();
    let mut files = Vec::new();
    for (i, w) in bounds.windows(2).enumerate() {
        let file = format!("{name}_{}.{ext}", 9 + i);
        let path = folder.join(&file);
        write_part(&path, &messages[w[0]..w[1]]);
        if zstd_file {
            let bytes = std::fs::read(&path).unwrap();
            std::fs::remove_file(&path).unwrap();
            let packed = zstd::encode_all(&bytes[..], ZSTD_LEVEL).unwrap();
            write_atomic(&folder.join(format!("{file}.zstd")), &packed).unwrap();
            files.push(format!("{file}.zstd"));
        } else {
            files.push(file);
        }
    }
    let (format, mode) = match (zstd_file, zstd_message) {
        (true, _) => ("zstd", "FILE"),
        (_, true) => ("zstd", "MESSAGE"),
        _ => ("", ""),
    };
    let storage = if ext == "db3" { "sqlite3" } else { "mcap" };
    let names: Vec<&str> = files.iter().map(String::as_str).collect();
    let yaml = metadata(storage, &names, format, mode);
    write_atomic(&folder.join("metadata.yaml"), yaml.as_bytes()).unwrap();
    folder
}

/// The 1-based line of `text` that is `line`.
fn line_of(text: &str, line: &str) -> usize {
    1 + text
        .lines()
        .position(|l| l == line)
        .expect("the line is there")
}

/// The messages in one plain file: what every split or compressed bag must read as.
fn whole(name: &str, ext: &str, messages: &[BagMessage]) -> PathBuf {
    let path = temp_dir(name).join(format!("whole.{ext}"));
    write_part(&path, messages);
    path
}

#[test]
fn split_bags_read_as_one_recording_in_metadata_order() {
    let (front, rear, messages) = two_topic_messages();
    for ext in ["db3", "mcap"] {
        let reference = whole(&format!("split-whole-{ext}"), ext, &messages);
        let folder = split_bag(
            &format!("split-{ext}"),
            ext,
            &messages,
            &[4, 7],
            false,
            false,
        );
        let bag = open_rosbag2(&folder).unwrap().unwrap();
        let names: Vec<String> = bag
            .files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let stem = format!("split-{ext}");
        assert_eq!(names, [9, 10, 11].map(|i| format!("{stem}_{i}.{ext}")));
        assert_eq!(bag.compression, Rosbag2Compression::None);
        for (name, want) in [("/front", &front), ("/rear", &rear)] {
            let got = read_scans(&folder, &topic(name)).unwrap();
            assert_same_stamped(&got, &read_scans(&reference, &topic(name)).unwrap());
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want.iter()) {
                assert_reads_as(g, w);
            }
        }
        let topics = list_topics(&folder).unwrap().unwrap();
        let counts: Vec<(&str, usize)> = topics
            .iter()
            .map(|t| (t.topic.as_str(), t.messages))
            .collect();
        assert_eq!(counts, [("/front", 3), ("/odom", 3), ("/rear", 3)], "{ext}");
        // A window spans the parts: the first 0.15 s hold /front messages 0 and 1 (parts 9, 10).
        let window = ReadOptions {
            select: Some(ScanSelect::Window {
                start_s: 0.0,
                end_s: 0.15,
            }),
            ..topic("/front")
        };
        assert_eq!(read_scans(&folder, &window).unwrap().len(), 2);
        // No topic asked, two laser topics over the parts: the error lists them.
        let e = read_scans(&folder, &ReadOptions::default()).unwrap_err();
        assert!(matches!(&e, IoError::Topic { laser_topics, .. } if laser_topics.len() == 2));
        assert!(
            e.to_string().starts_with(&folder.display().to_string()),
            "{e}"
        );
        let e = read_scans(&folder, &topic("/odom"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("topic /odom carries nav_msgs/msg/Odometry"),
            "{e}"
        );
    }
}

#[test]
fn a_topic_found_only_in_later_parts_is_the_bag_s_laser_topic() {
    let (front, _, messages) = two_topic_messages();
    // The odometry first, alone in part 9; /front in part 10 only.
    let (odom, others): (Vec<BagMessage>, Vec<BagMessage>) =
        messages.into_iter().partition(|m| m.0 == "/odom");
    let fronts = others.into_iter().filter(|m| m.0 == "/front");
    let ordered: Vec<BagMessage> = odom.into_iter().chain(fronts).collect();
    for ext in ["db3", "mcap"] {
        let folder = split_bag(&format!("later-{ext}"), ext, &ordered, &[3], false, false);
        let got = read_scans(&folder, &ReadOptions::default()).unwrap();
        assert_eq!(got.len(), 3, "{ext}");
        for (g, w) in got.iter().zip(&front) {
            assert_reads_as(g, w);
        }
    }
}

#[test]
fn paths_relative_to_the_parent_as_old_bags_wrote_them() {
    let (front, _, messages) = two_topic_messages();
    let folder = split_bag("old-paths", "db3", &messages, &[4], false, false);
    let yaml = metadata(
        "sqlite3",
        &["old-paths/old-paths_9.db3", "old-paths/old-paths_10.db3"],
        "",
        "",
    );
    let renamed = folder.with_file_name("old-paths");
    let _ = std::fs::remove_dir_all(&renamed);
    std::fs::rename(&folder, &renamed).unwrap();
    write_atomic(&renamed.join("metadata.yaml"), yaml.as_bytes()).unwrap();
    let got = read_scans(&renamed, &topic("/front")).unwrap();
    assert_eq!(got.len(), 3);
    assert_reads_as(&got[2], &front[2]);
}

#[test]
fn zstd_per_file_and_per_message_read_back_exactly() {
    let (_, rear, messages) = two_topic_messages();
    for ext in ["db3", "mcap"] {
        let reference = read_scans(
            &whole(&format!("zstd-whole-{ext}"), ext, &messages),
            &topic("/rear"),
        )
        .unwrap();
        for (zstd_file, zstd_message, want) in [
            (true, false, Rosbag2Compression::File),
            (false, true, Rosbag2Compression::Message),
        ] {
            let name = format!("zstd-{ext}-{zstd_file}");
            let folder = split_bag(&name, ext, &messages, &[5], zstd_file, zstd_message);
            let bag = open_rosbag2(&folder).unwrap().unwrap();
            assert_eq!(bag.compression, want);
            let got = read_scans(&folder, &topic("/rear")).unwrap();
            assert_same_stamped(&got, &reference);
            for (g, w) in got.iter().zip(&rear) {
                assert_reads_as(g, w);
            }
            // One part on its own reads too, told by content.
            let first = &bag.files[0];
            let bytes = std::fs::read(first).unwrap();
            let format = if ext == "db3" {
                ScanFormat::Db3
            } else {
                ScanFormat::Mcap
            };
            assert_eq!(ScanFormat::detect(Path::new("x"), &bytes), Some(format));
            assert_eq!(ScanFormat::detect(first, b""), Some(format), "by extension");
            assert!(!read_scans(first, &topic("/rear")).unwrap().is_empty());
        }
    }
}

#[test]
fn bad_rosbag2_folders_name_the_file() {
    let (_, _, messages) = two_topic_messages();
    // A part listed in metadata.yaml is missing: the line and the file are named.
    let folder = split_bag("bad-missing", "db3", &messages, &[4], false, false);
    let missing = folder.join("bad-missing_10.db3");
    std::fs::remove_file(&missing).unwrap();
    let yaml = folder.join("metadata.yaml");
    let line = line_of(
        &std::fs::read_to_string(&yaml).unwrap(),
        "    - bad-missing_10.db3",
    );
    let e = read_scans(&folder, &topic("/front")).unwrap_err();
    let want = format!(
        "{}:{line}: bag file {} is missing",
        yaml.display(),
        missing.display()
    );
    assert!(e.to_string().starts_with(&want), "{e}");
    // A corrupt zstd frame in one message: the part, the row and the frame are named.
    let folder = split_bag("bad-frame", "db3", &messages, &[4], false, true);
    let part = folder.join("bad-frame_10.db3");
    let mut damaged = zstd_each(&messages[4..]);
    let n = damaged[0].2.len();
    damaged[0].2.truncate(n / 2);
    write_db3(&part, &damaged);
    let e = read_scans(&folder, &topic("/rear"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!(
            "{}: /rear message 0 (table messages, row id 1): the zstd-compressed message does \
             not unpack: ",
            part.display()
        )),
        "{e}"
    );
    // A part whose zstd stream is cut: the file is named.
    let folder = split_bag("bad-stream", "mcap", &messages, &[4], true, false);
    let part = folder.join("bad-stream_9.mcap.zstd");
    let bytes = std::fs::read(&part).unwrap();
    write_atomic(&part, &bytes[..bytes.len() - 9]).unwrap();
    let e = read_scans(&folder, &topic("/front")).unwrap_err();
    assert!(matches!(e, IoError::Io { .. }), "{e}");
    assert!(
        e.to_string().starts_with(&format!(
            "{}: the zstd-compressed file does not unpack: ",
            part.display()
        )),
        "{e}"
    );
    // Compression rosbag2 does not ship, and a file name that is not YAML we read.
    let folder = temp_dir("bad-format");
    write_db3(&folder.join("bad-format_9.db3"), &messages);
    let yaml = folder.join("metadata.yaml");
    let text = metadata("sqlite3", &["bad-format_9.db3"], "lz4", "FILE");
    write_atomic(&yaml, text.as_bytes()).unwrap();
    let e = read_scans(&folder, &topic("/front"))
        .unwrap_err()
        .to_string();
    let line = line_of(&text, "  compression_format: \"lz4\"");
    assert_eq!(
        e,
        format!(
            "{}:{line}: compression_format \"lz4\": only zstd is read",
            yaml.display()
        )
    );
    let broken = text.replace("    - bad-format_9.db3", "    - \"bad-format_9.db3");
    write_atomic(&yaml, broken.as_bytes()).unwrap();
    let e = read_scans(&folder, &topic("/front"))
        .unwrap_err()
        .to_string();
    let line = line_of(&broken, "    - \"bad-format_9.db3");
    assert_eq!(
        e,
        format!(
            "{}:{line}: relative_file_paths: unterminated double-quoted value",
            yaml.display()
        )
    );
    // A file is not a folder.
    let file = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"));
    assert!(matches!(open_rosbag2(file), Ok(None)));
}
