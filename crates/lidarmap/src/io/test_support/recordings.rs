//! ROS 2 recordings for tests: rosbag2 `.db3` databases and MCAP files as ROS 2 writes them.
//!
//! Shared by the io unit tests (as `io::test_support::recordings`), the integration tests
//! (`tests/it/main.rs` includes this file with `#[path]`) and the fuzz seeds
//! (`fuzz/examples/seeds.rs`, likewise), so it uses std and the writer crates (rusqlite, mcap)
//! only, nothing of `lidarmap`.

// Each includer uses a part.
#![allow(dead_code)]

use std::collections::BTreeMap;

/// rosbag2's sqlite3 schema as Humble writes it.
pub const ROSBAG2_SCHEMA: &str = "\
    CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);\
    INSERT INTO schema VALUES(3,'humble');\
    CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,\
    metadata TEXT NOT NULL);\
    CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,\
    serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);\
    CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,\
    timestamp INTEGER NOT NULL, data BLOB NOT NULL);\
    CREATE INDEX timestamp_idx ON messages (timestamp ASC);";

/// A row of a `.db3`'s `topics`: id, name, type, serialization format.
pub type Db3Topic<'a> = (i64, &'a str, &'a str, &'a str);

/// A row of a `.db3`'s `messages`: topic id, receive time \[ns\], serialised message.
pub type Db3Message<'a> = (i64, i64, &'a [u8]);

/// SQLite's default page size, which rosbag2 keeps \[bytes\].
const SQLITE_DEFAULT_PAGE_BYTES: u32 = 4096;

/// The bytes of a rosbag2 `.db3` of `topics` and `messages` (rows in the order given), in
/// rosbag2's schema.
pub fn db3_bytes(topics: &[Db3Topic], messages: &[Db3Message]) -> Vec<u8> {
    db3_bytes_paged(SQLITE_DEFAULT_PAGE_BYTES, topics, messages)
}

/// [`db3_bytes`] in pages of `page_bytes` (a power of two from 512 to 65536; smaller pages,
/// smaller files).
pub fn db3_bytes_paged(page_bytes: u32, topics: &[Db3Topic], messages: &[Db3Message]) -> Vec<u8> {
    let db = rusqlite::Connection::open_in_memory().unwrap();
    db.execute_batch(&format!("PRAGMA page_size = {page_bytes};{ROSBAG2_SCHEMA}"))
        .unwrap();
    for &(id, name, ty, format) in topics {
        db.execute(
            "INSERT INTO topics(id, name, type, serialization_format, offered_qos_profiles) \
             VALUES(?1, ?2, ?3, ?4, '')",
            (id, name, ty, format),
        )
        .unwrap();
    }
    for &(topic_id, receive_ns, data) in messages {
        db.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES(?1, ?2, ?3)",
            (topic_id, receive_ns, data),
        )
        .unwrap();
    }
    db.serialize("main").unwrap().to_vec()
}

/// A message of an MCAP file: topic, message type (its schema's name), CDR data, log time
/// \[ns\].
pub type McapMessage<'a> = (&'a str, &'a str, &'a [u8], u64);

/// The bytes of an MCAP file of `messages` as ROS 2 writes it (profile `ros2`, a `ros2msg`
/// schema and a `cdr` channel per topic and type), in chunks of `chunk_size` bytes (`None`: the
/// `mcap` crate's default) compressed as asked. A message's publish time is its log time.
pub fn mcap_bytes(
    messages: &[McapMessage],
    compression: Option<mcap::Compression>,
    chunk_size: Option<u64>,
) -> Vec<u8> {
    let mut opts = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2");
    if let Some(bytes) = chunk_size {
        opts = opts.chunk_size(Some(bytes));
    }
    let mut w = opts.create(std::io::Cursor::new(Vec::new())).unwrap();
    let mut channels = BTreeMap::new();
    for (seq, &(topic, ty, data, log_time)) in messages.iter().enumerate() {
        let id = *channels.entry((topic, ty)).or_insert_with(|| {
            let schema = w.add_schema(ty, "ros2msg", b"").unwrap();
            w.add_channel(schema, topic, "cdr", &BTreeMap::new())
                .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}
