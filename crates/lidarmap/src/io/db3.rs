//! rosbag2 `.db3` files, ROS 2's SQLite bags (the default before Iron): the CDR-encoded
//! `sensor_msgs/msg/LaserScan` (or `MultiEchoLaserScan`) messages of one topic.
//!
//! rosbag2's sqlite3 storage keeps two tables that matter here (every version since Dashing):
//! ```text
//! topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, …)
//! messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB)
//! ```
//! `timestamp` is the receive time \[ns\] since the Unix epoch; `data` is the serialised
//! message. The database is opened from the bytes in memory, read-only: nothing is written
//! next to the file, and a gzipped `.db3` reads too.
//!
//! [`parse_db3`], step by step:
//! 1. List the topics with their message counts.
//! 2. Choose the topic: the one asked for, else the only laser scan topic.
//! 3. Decode its messages in `timestamp` order (ties by row id), as rosbag2 plays them; the
//!    topic's serialization format must be `cdr`. The stamp is the message header's, the
//!    receive time when that is zero \[s\]. A message that is a zstd frame (a rosbag2 bag
//!    compressed per message) is unpacked first, within the file's limit (see [`io`](super)).
//!
//! Errors name the file and the place: the table, or the message's index on the topic and its
//! row id. No input panics; SQLite checks the file's structure as it reads.

use super::topics::{cdr_scan, choose_laser_topic, merge_topics, no_returns, TopicInfo};
use super::{IoError, ReadOptions, StampedScan, UnpackBudget};
use rusqlite::{Connection, OptionalExtension};
use std::path::Path;

/// The first 16 bytes of every SQLite 3 database file.
pub const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// The serialization format of ROS 2 CDR messages.
const CDR_FORMAT: &str = "cdr";

/// Reads the laser scans of one topic of a rosbag2 `.db3` (see the module docs), in
/// timestamp order. `opts.topic` picks the topic; `opts.min_range_m` and `opts.max_range_m`
/// override the messages' `range_min` and `range_max`. The stamps are \[s\] since the Unix
/// epoch.
pub fn parse_db3(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<Vec<StampedScan>, IoError> {
    let db = open(bytes, path)?;
    // 1. The topics.
    let rows = topic_rows(&db, path)?;
    let topics = merge_topics(rows.iter().map(|r| r.info.clone()));
    // 2. The topic.
    let topic = choose_laser_topic(&topics, opts.topic.as_deref(), path)?;
    // 3. Its messages.
    let scans = topic_scans(&db, &rows, &topic, opts, path, bytes.len())?;
    if let Some(reason) = no_returns(&scans, &topic) {
        return Err(fail(path, "table messages", reason));
    }
    Ok(scans)
}

/// One part of a split bag: its topics, and the scans of `topic` when it is one of its laser
/// scan topics (none otherwise), in timestamp order.
pub(crate) fn db3_topic_scans(
    bytes: &[u8],
    path: &Path,
    topic: &str,
    opts: &ReadOptions,
) -> Result<(Vec<TopicInfo>, Vec<StampedScan>), IoError> {
    let db = open(bytes, path)?;
    let rows = topic_rows(&db, path)?;
    let laser = rows
        .iter()
        .any(|r| r.info.topic == topic && r.info.is_laser());
    let scans = if laser {
        topic_scans(&db, &rows, topic, opts, path, bytes.len())?
    } else {
        Vec::new()
    };
    Ok((merge_topics(rows.into_iter().map(|r| r.info)), scans))
}

/// The scans of every row of `topics` named `topic`, whose format must be CDR; compressed
/// messages unpack within the budget of a file of `file_len` bytes.
fn topic_scans(
    db: &Connection,
    rows: &[TopicRow],
    topic: &str,
    opts: &ReadOptions,
    path: &Path,
    file_len: usize,
) -> Result<Vec<StampedScan>, IoError> {
    let mut budget = UnpackBudget::of_file(file_len);
    let mut scans = Vec::new();
    for row in rows.iter().filter(|r| r.info.topic == topic) {
        if row.format != CDR_FORMAT {
            return Err(fail(
                path,
                "table topics",
                format!(
                    "topic {topic} is serialised as \"{}\"; only {CDR_FORMAT} is read",
                    row.format
                ),
            ));
        }
        read_messages(db, row, opts, path, &mut budget, &mut scans)?;
    }
    Ok(scans)
}

/// Every topic of a rosbag2 `.db3` with its type and message count.
pub(crate) fn db3_topics(bytes: &[u8], path: &Path) -> Result<Vec<TopicInfo>, IoError> {
    let db = open(bytes, path)?;
    Ok(merge_topics(
        topic_rows(&db, path)?.into_iter().map(|r| r.info),
    ))
}

/// One row of `topics`.
struct TopicRow {
    id: i64,
    info: TopicInfo,
    format: String,
}

fn fail(path: &Path, place: &str, reason: impl Into<String>) -> IoError {
    IoError::Database {
        path: path.to_path_buf(),
        place: place.to_string(),
        reason: reason.into(),
    }
}

/// The database in memory, read-only.
fn open(bytes: &[u8], path: &Path) -> Result<Connection, IoError> {
    let sql = |e: rusqlite::Error| fail(path, "the database", e.to_string());
    if !bytes.starts_with(SQLITE_MAGIC) {
        return Err(fail(
            path,
            "byte 0",
            "not an SQLite database: no \"SQLite format 3\" header",
        ));
    }
    let mut db = Connection::open_in_memory().map_err(sql)?;
    db.deserialize_read_exact("main", bytes, bytes.len(), true)
        .map_err(sql)?;
    Ok(db)
}

/// The rows of `topics` with their message counts, by id.
fn topic_rows(db: &Connection, path: &Path) -> Result<Vec<TopicRow>, IoError> {
    let sql = |e: rusqlite::Error| fail(path, "table topics", e.to_string());
    let tables = ["topics", "messages"];
    for table in tables {
        let found: Option<String> = db
            .query_row(
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name = ?1",
                [table],
                |r| r.get(0),
            )
            .optional()
            .map_err(sql)?;
        if found.is_none() {
            return Err(fail(
                path,
                "the database",
                format!("not a rosbag2 database: it has no {table} table"),
            ));
        }
    }
    let mut stmt = db
        .prepare(
            "SELECT t.id, t.name, t.type, t.serialization_format, \
             (SELECT COUNT(*) FROM messages m WHERE m.topic_id = t.id) \
             FROM topics t ORDER BY t.id",
        )
        .map_err(sql)?;
    let rows = stmt
        .query_map([], |r| {
            Ok(TopicRow {
                id: r.get(0)?,
                info: TopicInfo {
                    topic: r.get(1)?,
                    msg_type: r.get(2)?,
                    messages: r.get::<_, i64>(4)?.max(0) as usize,
                },
                format: r.get(3)?,
            })
        })
        .map_err(sql)?;
    rows.collect::<Result<Vec<_>, _>>().map_err(sql)
}

/// Appends the scans of one topic row's messages, in timestamp order.
fn read_messages(
    db: &Connection,
    row: &TopicRow,
    opts: &ReadOptions,
    path: &Path,
    budget: &mut UnpackBudget,
    scans: &mut Vec<StampedScan>,
) -> Result<(), IoError> {
    let topic = &row.info.topic;
    let sql = |e: rusqlite::Error| fail(path, "table messages", e.to_string());
    let mut stmt = db
        .prepare(
            "SELECT id, timestamp, data FROM messages WHERE topic_id = ?1 \
             ORDER BY timestamp, id",
        )
        .map_err(sql)?;
    let mut rows = stmt.query([row.id]).map_err(sql)?;
    while let Some(r) = rows.next().map_err(sql)? {
        let index = scans.len();
        let place = |id: i64| format!("{topic} message {index} (table messages, row id {id})");
        let id: i64 = r.get(0).map_err(sql)?;
        let cell = |e: rusqlite::Error| fail(path, &place(id), e.to_string());
        let receive_ns: i64 = r.get(1).map_err(cell)?;
        let data: Vec<u8> = r.get(2).map_err(cell)?;
        let receive_s = receive_ns as f64 * 1e-9;
        let scan = cdr_scan(&data, &row.info.msg_type, receive_s, opts, budget)
            .map_err(|reason| fail(path, &place(id), reason))?;
        scans.push(scan);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! `.db3` files written with rusqlite as rosbag2 writes them, read back.

    use super::*;
    use crate::io::cdr::{Endian, LaserScanMsg};
    use crate::io::test_support::recordings::{db3_bytes, Db3Message, Db3Topic};
    use crate::io::topics::LASER_SCAN_TYPE;
    use proptest::prelude::*;

    fn scan_msg(nanosec: u32) -> LaserScanMsg {
        LaserScanMsg {
            stamp_sec: 7,
            stamp_nanosec: nanosec,
            frame_id: "laser".into(),
            angle_min_rad: 0.5,
            angle_max_rad: -0.5,
            angle_increment_rad: -0.5,
            time_increment_s: 0.0,
            scan_time_s: 0.1,
            range_min_m: 0.1,
            range_max_m: 10.0,
            ranges_m: vec![1.0, 2.0, 3.0],
            intensities: vec![],
        }
    }

    /// A `.db3` of topics (id, name, type, format) and messages (topic id, timestamp, data).
    fn db3(topics: &[Db3Topic], messages: &[(i64, i64, Vec<u8>)]) -> Vec<u8> {
        let rows: Vec<Db3Message> = messages
            .iter()
            .map(|(t, ns, d)| (*t, *ns, &d[..]))
            .collect();
        db3_bytes(topics, &rows)
    }

    fn parse(bytes: &[u8], opts: &ReadOptions) -> Result<Vec<StampedScan>, IoError> {
        parse_db3(bytes, Path::new("t.db3"), opts)
    }

    #[test]
    fn messages_read_in_timestamp_order_reversed_when_the_increment_is_negative() {
        let topics = [
            (1, "/scan", LASER_SCAN_TYPE, "cdr"),
            (2, "/tf", "tf2_msgs/msg/TFMessage", "cdr"),
        ];
        let messages = [
            (1, 300, scan_msg(3).to_cdr(Endian::Big)),
            (2, 100, vec![0, 1, 0, 0]),
            (1, 200, scan_msg(2).to_cdr(Endian::Little)),
        ];
        let file = db3(&topics, &messages);
        assert!(file.starts_with(SQLITE_MAGIC));
        let got = parse(&file, &ReadOptions::default()).unwrap();
        let stamps: Vec<f64> = got.iter().map(|s| s.stamp_s.unwrap()).collect();
        assert_eq!(stamps, [7.0 + 2e-9, 7.0 + 3e-9]);
        assert_eq!(got[0].scan.bearings_rad(), &[-0.5, 0.0, 0.5]);
        assert_eq!(got[0].scan.ranges_m(), &[3.0, 2.0, 1.0]);
        let listed = db3_topics(&file, Path::new("t.db3")).unwrap();
        assert_eq!(listed[0].messages, 2);
        assert_eq!(listed[1].msg_type, "tf2_msgs/msg/TFMessage");
    }

    #[test]
    fn bad_databases_say_where() {
        let p = Path::new("t.db3");
        let file = db3(
            &[(1, "/scan", LASER_SCAN_TYPE, "cdr")],
            &[
                (1, 5, scan_msg(0).to_cdr(Endian::Little)),
                (1, 6, vec![0, 1]),
            ],
        );
        let e = parse(&file, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.db3: /scan message 1 (table messages, row id 2): byte 0 of the message: 2 \
             bytes, shorter than the 4-byte encapsulation header: truncated"
        );
        let e = parse(&file[..file.len() / 2], &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::Database { .. }), "{e}");
        let e = db3_topics(b"SQLite format 3\0garbage", p).unwrap_err();
        assert!(matches!(e, IoError::Database { .. }), "{e}");
        let json = db3(&[(1, "/scan", LASER_SCAN_TYPE, "json")], &[]);
        let e = parse(&json, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.ends_with("topic /scan is serialised as \"json\"; only cdr is read"),
            "{e}"
        );
        let db = Connection::open_in_memory().unwrap();
        db.execute_batch("CREATE TABLE topics(id INTEGER);")
            .unwrap();
        let other = db.serialize("main").unwrap().to_vec();
        let e = parse(&other, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.ends_with("not a rosbag2 database: it has no messages table"),
            "{e}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn never_panics_on_flipped_bytes(
            flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 1..4),
        ) {
            let topics = [(1, "/scan", LASER_SCAN_TYPE, "cdr")];
            let mut bytes = db3(&topics, &[(1, 5, scan_msg(0).to_cdr(Endian::Little))]);
            for (i, x) in flips {
                let i = i.index(bytes.len());
                bytes[i] ^= x;
            }
            let _ = parse(&bytes, &ReadOptions::default());
        }

        #[test]
        fn never_panics_on_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = parse(&[SQLITE_MAGIC, &bytes[..]].concat(), &ReadOptions::default());
        }
    }
}
