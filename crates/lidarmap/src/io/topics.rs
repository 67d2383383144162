//! The topics of a recording (a ROS 1 bag, an MCAP file, a rosbag2 `.db3`): listed by
//! [`list_topics`] for `lidarmap inspect`, and the laser scan topic chosen for reading. Also
//! what the two ROS 2 readers share: a CDR message → a stamped [`Scan`](crate::scan::Scan).

use super::cdr::LaserScanMsg;
use super::rosbag::{laser_scan, LaserBeams};
use super::rosbag2::{bag_topics, open_rosbag2};
use super::{read_bytes, IoError, ReadOptions, ScanFormat, StampedScan, UnpackBudget, ZSTD_MAGIC};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

/// ROS 2 type of the laser scan messages.
pub(crate) const LASER_SCAN_TYPE: &str = "sensor_msgs/msg/LaserScan";
/// ROS 2 type of the multi-echo laser scan messages (the first echo is read).
pub(crate) const MULTI_ECHO_TYPE: &str = "sensor_msgs/msg/MultiEchoLaserScan";

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic, e.g. `/scan`.
    pub topic: String,
    /// Its message type as the file names it: `sensor_msgs/LaserScan` in a ROS 1 bag,
    /// `sensor_msgs/msg/LaserScan` in ROS 2.
    pub msg_type: String,
    /// Messages on the topic.
    pub messages: usize,
}

impl TopicInfo {
    /// True for a topic of laser scans, `LaserScan` or `MultiEchoLaserScan`, ROS 1 or ROS 2.
    pub fn is_laser(&self) -> bool {
        matches!(
            self.msg_type.as_str(),
            "sensor_msgs/LaserScan" | "sensor_msgs/MultiEchoLaserScan"
        ) || is_ros2_laser(&self.msg_type)
    }
}

/// True for the ROS 2 laser scan types the MCAP and `.db3` readers decode.
pub(crate) fn is_ros2_laser(msg_type: &str) -> bool {
    msg_type == LASER_SCAN_TYPE || msg_type == MULTI_ECHO_TYPE
}

/// The topics of a recording, by name, with their message counts; `None` for a format that
/// has no topics (a scan file: CSV, CARMEN, rostopic CSV, URG log). A rosbag2 folder gives the
/// topics of all its bag files, their counts summed.
pub fn list_topics(path: &Path) -> Result<Option<Vec<TopicInfo>>, IoError> {
    if let Some(bag) = open_rosbag2(path)? {
        return bag_topics(&bag).map(Some);
    }
    let bytes = read_bytes(path)?;
    let format = ScanFormat::detect(path, &bytes).ok_or_else(|| IoError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let topics = match format {
        ScanFormat::RosBag => super::rosbag::rosbag_topics(&bytes, path)?,
        ScanFormat::Mcap => super::mcap::mcap_topics(&bytes, path)?,
        ScanFormat::Db3 => super::db3::db3_topics(&bytes, path)?,
        _ => return Ok(None),
    };
    Ok(Some(topics))
}

/// Topics merged by name (a file may carry one topic on several channels), sorted.
pub(crate) fn merge_topics(topics: impl IntoIterator<Item = TopicInfo>) -> Vec<TopicInfo> {
    let mut by_name: BTreeMap<String, TopicInfo> = BTreeMap::new();
    for t in topics {
        match by_name.get_mut(&t.topic) {
            Some(seen) => seen.messages += t.messages,
            None => {
                by_name.insert(t.topic.clone(), t);
            }
        }
    }
    by_name.into_values().collect()
}

/// The laser topic to read: `asked` if it is one, else the only one; otherwise an error that
/// lists the laser topics (and, when there is none, every topic).
pub(crate) fn choose_laser_topic(
    topics: &[TopicInfo],
    asked: Option<&str>,
    path: &Path,
) -> Result<String, IoError> {
    let laser: Vec<String> = topics
        .iter()
        .filter(|t| t.is_laser())
        .map(|t| t.topic.clone())
        .collect();
    let reason = match asked {
        Some(t) if laser.iter().any(|l| l == t) => return Ok(t.to_string()),
        Some(t) => match topics.iter().find(|i| i.topic == t) {
            Some(i) => format!("topic {t} carries {}, not laser scans", i.msg_type),
            None => format!("no topic {t} in the file"),
        },
        None if laser.len() == 1 => return Ok(laser[0].clone()),
        None if laser.is_empty() => format!(
            "no {LASER_SCAN_TYPE} or {MULTI_ECHO_TYPE} topic in the file (its topics: {})",
            if topics.is_empty() {
                "none".to_string()
            } else {
                topics
                    .iter()
                    .map(|t| format!("{} ({})", t.topic, t.msg_type))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        ),
        None => "several laser scan topics: choose one with the topic option".to_string(),
    };
    let listed = if laser.is_empty() {
        "none".to_string()
    } else {
        laser.join(", ")
    };
    Err(IoError::Topic {
        path: path.to_path_buf(),
        reason: format!("{reason}; laser scan topics: {listed}"),
        laser_topics: laser,
    })
}

/// A CDR laser message as a stamped scan: unpacked within `budget` (the file's) if it is a zstd
/// frame (a rosbag2 bag compressed per message), decoded ([`LaserScanMsg`]), its beams made a
/// scan (limits from `opts` or the message; negative increments reversed), stamped by its
/// header, or by `receive_time_s` when the header stamp is zero.
pub(crate) fn cdr_scan(
    data: &[u8],
    msg_type: &str,
    receive_time_s: f64,
    opts: &ReadOptions,
    budget: &mut UnpackBudget,
) -> Result<StampedScan, String> {
    let data = unpack_message(data, budget)?;
    let msg = if msg_type == MULTI_ECHO_TYPE {
        LaserScanMsg::decode_multi_echo(&data)
    } else {
        LaserScanMsg::decode(&data)
    }
    .map_err(|e| e.to_string())?;
    let beams = LaserBeams {
        angle_min_rad: f64::from(msg.angle_min_rad),
        angle_increment_rad: f64::from(msg.angle_increment_rad),
        range_min_m: f64::from(msg.range_min_m),
        range_max_m: f64::from(msg.range_max_m),
        ranges_m: msg.ranges_m.iter().map(|&r| f64::from(r)).collect(),
    };
    let scan = laser_scan(&beams, opts).map_err(|e| e.to_string())?;
    let stamp_s = if msg.stamp_sec == 0 && msg.stamp_nanosec == 0 {
        receive_time_s
    } else {
        msg.stamp_s()
    };
    Ok(StampedScan {
        scan,
        stamp_s: Some(stamp_s),
    })
}

/// A message's bytes, unpacked within `budget` when they are a zstd frame (they start with its
/// magic): to at most 16× their size or 64 MiB, and what the file's earlier messages leave.
fn unpack_message<'a>(data: &'a [u8], budget: &mut UnpackBudget) -> Result<Cow<'a, [u8]>, String> {
    if !data.starts_with(&ZSTD_MAGIC) {
        return Ok(Cow::Borrowed(data));
    }
    let what = "the zstd-compressed message";
    let decoder = zstd::stream::read::Decoder::with_buffer(data)
        .map_err(|e| format!("{what} does not unpack: {e}"))?;
    budget.unpack(decoder, data.len(), what).map(Cow::Owned)
}

/// Why the scans of `topic` are useless when none has a single return, else `None`.
pub(crate) fn no_returns(scans: &[StampedScan], topic: &str) -> Option<String> {
    let none = !scans.is_empty() && scans.iter().all(|s| s.scan.valid_count() == 0);
    none.then(|| {
        format!(
            "none of the {} messages of {topic} has a valid range (every range is NaN, infinite \
             or outside [range_min, range_max])",
            scans.len()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_support::{pack, packed_zeros, Packer};

    fn topic(name: &str, msg_type: &str, messages: usize) -> TopicInfo {
        TopicInfo {
            topic: name.into(),
            msg_type: msg_type.into(),
            messages,
        }
    }

    #[test]
    fn topics_merge_by_name_and_the_laser_one_is_chosen() {
        let topics = merge_topics([
            topic("/scan", LASER_SCAN_TYPE, 2),
            topic("/odom", "nav_msgs/msg/Odometry", 5),
            topic("/scan", LASER_SCAN_TYPE, 3),
        ]);
        assert_eq!(
            topics,
            [
                topic("/odom", "nav_msgs/msg/Odometry", 5),
                topic("/scan", LASER_SCAN_TYPE, 5)
            ]
        );
        let p = Path::new("t.mcap");
        assert_eq!(choose_laser_topic(&topics, None, p).unwrap(), "/scan");
        let e = choose_laser_topic(&topics, Some("/odom"), p).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.mcap: topic /odom carries nav_msgs/msg/Odometry, not laser scans; laser scan \
             topics: /scan"
        );
        let e = choose_laser_topic(&topics[..1], None, p).unwrap_err();
        assert!(
            e.to_string()
                .contains("(its topics: /odom (nav_msgs/msg/Odometry))"),
            "{e}"
        );
        assert!(topic("/s", "sensor_msgs/MultiEchoLaserScan", 1).is_laser());
    }

    #[test]
    fn zstd_messages_unpack_within_the_file_s_budget() {
        let n = 10_000;
        let frame = packed_zeros(Packer::Zstd, n);
        let mut budget = UnpackBudget::limited(100, n);
        assert_eq!(unpack_message(&frame, &mut budget).unwrap().len(), n);
        let e = unpack_message(&frame, &mut budget).unwrap_err();
        assert_eq!(
            e,
            "the zstd-compressed message unpacks to more than the 0 bytes left (10000 bytes \
             unpacked before) of the file's limit of 10000 bytes; is it a decompression bomb?"
        );
        let e = unpack_message(&frame, &mut UnpackBudget::limited(100, n - 1)).unwrap_err();
        assert_eq!(
            e,
            "the zstd-compressed message unpacks to more than the file's limit of 9999 bytes; is \
             it a decompression bomb?"
        );
        // Not a zstd frame: as it is, whatever the budget.
        let plain = [0, 1, 0, 0];
        let got = unpack_message(&plain, &mut UnpackBudget::limited(4, 0)).unwrap();
        assert!(matches!(got, Cow::Borrowed(_)));
        // A damaged frame says so.
        let mut cut = pack(Packer::Zstd, &[7; 1000]);
        cut.truncate(cut.len() - 3);
        let e = unpack_message(&cut, &mut UnpackBudget::of_file(100)).unwrap_err();
        assert!(
            e.starts_with("the zstd-compressed message does not unpack: "),
            "{e}"
        );
    }
}
