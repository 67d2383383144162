//! ROS 1 bags (format 2.0) for tests, written record by record: the io unit tests use it (as
//! `io::test_support::ros1_bag`), and so do the fuzz seeds (`fuzz/examples/seeds.rs` includes
//! this file with `#[path]`), so it uses std and the compressors (bzip2, lz4_flex) only, nothing
//! of `lidarmap`: the writer is checked against the reader, not built from it.

// Each includer uses a part.
#![allow(dead_code)]

use std::io::Write;

/// The first line of every ROS 1 bag of format version 2.0.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// The `op` of each record type.
pub const OP_MESSAGE_DATA: u8 = 0x02;
pub const OP_BAG_HEADER: u8 = 0x03;
pub const OP_INDEX_DATA: u8 = 0x04;
pub const OP_CHUNK: u8 = 0x05;
pub const OP_CHUNK_INFO: u8 = 0x06;
pub const OP_CONNECTION: u8 = 0x07;

/// Bytes the bag header record's data is padded with (`rosbag` pads it to 4096).
const BAG_HEADER_PADDING_BYTES: usize = 16;

/// One `name=value` header field, its length first.
pub fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    f.extend_from_slice(name.as_bytes());
    f.push(b'=');
    f.extend_from_slice(value);
    f
}

/// A record: its header of `fields`, then `data`, each after its length.
pub fn record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let header: Vec<u8> = fields.iter().flat_map(|(n, v)| field(n, v)).collect();
    let mut r = (header.len() as u32).to_le_bytes().to_vec();
    r.extend(header);
    r.extend((data.len() as u32).to_le_bytes());
    r.extend_from_slice(data);
    r
}

/// A ROS `time` field: `secs`, then `nsecs`.
pub fn time(secs: u32, nsecs: u32) -> [u8; 8] {
    (u64::from(secs) | u64::from(nsecs) << 32).to_le_bytes()
}

/// The ROS 1 serialisation of a `sensor_msgs/LaserScan` stamped `secs`.`nsecs`, frame `laser`,
/// beams from −1 rad by 0.5 rad, ranges limited to [0.1, 10] m, no intensities; or (`multi_echo`)
/// a `sensor_msgs/MultiEchoLaserScan` of two echoes a beam, the first being `ranges`.
pub fn laser_scan(secs: u32, nsecs: u32, ranges: &[f32], multi_echo: bool) -> Vec<u8> {
    let mut m = Vec::new();
    for v in [7, secs, nsecs, 5] {
        m.extend(u32::to_le_bytes(v));
    }
    m.extend(b"laser");
    let last = -1.0 + 0.5 * (ranges.len().max(1) - 1) as f32;
    for v in [-1.0f32, last, 0.5, 0.0, 0.1, 0.1, 10.0] {
        m.extend(v.to_le_bytes());
    }
    m.extend((ranges.len() as u32).to_le_bytes());
    for r in ranges {
        if multi_echo {
            m.extend(2u32.to_le_bytes());
            m.extend(r.to_le_bytes());
            m.extend(99.0f32.to_le_bytes());
        } else {
            m.extend(r.to_le_bytes());
        }
    }
    m.extend(0u32.to_le_bytes()); // No intensities.
    m
}

/// A connection record: `conn` carries `topic` of `msg_type`.
pub fn connection(conn: u32, topic: &str, msg_type: &str) -> Vec<u8> {
    let data: Vec<u8> = [("topic", topic), ("type", msg_type), ("md5sum", "*")]
        .iter()
        .flat_map(|(n, v)| field(n, v.as_bytes()))
        .collect();
    let c = conn.to_le_bytes();
    let fields: [(&str, &[u8]); 3] = [
        ("op", &[OP_CONNECTION]),
        ("conn", &c),
        ("topic", topic.as_bytes()),
    ];
    record(&fields, &data)
}

/// A message data record on `conn`, received at `secs`.`nsecs`.
pub fn message(conn: u32, secs: u32, nsecs: u32, data: &[u8]) -> Vec<u8> {
    let (c, t) = (conn.to_le_bytes(), time(secs, nsecs));
    record(
        &[("op", &[OP_MESSAGE_DATA]), ("conn", &c), ("time", &t)],
        data,
    )
}

/// A chunk record holding the records `inner`, packed as `compression` (`none`, `bz2`, `lz4`)
/// says.
pub fn chunk(compression: &str, inner: &[u8]) -> Vec<u8> {
    let data = match compression {
        "bz2" => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            e.write_all(inner).unwrap();
            e.finish().unwrap()
        }
        "lz4" => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            e.write_all(inner).unwrap();
            e.finish().unwrap()
        }
        _ => inner.to_vec(),
    };
    packed_chunk(compression, &data, inner.len())
}

/// A chunk record of `data`, packed as `compression` says, whose header says it unpacks to
/// `size` bytes.
pub fn packed_chunk(compression: &str, data: &[u8], size: usize) -> Vec<u8> {
    let size = (size as u32).to_le_bytes();
    let fields: [(&str, &[u8]); 3] = [
        ("op", &[OP_CHUNK]),
        ("compression", compression.as_bytes()),
        ("size", &size),
    ];
    record(&fields, data)
}

/// A chunk info record (the reader counts them, and reads none of their fields).
pub fn chunk_info() -> Vec<u8> {
    let fields: [(&str, &[u8]); 3] = [
        ("op", &[OP_CHUNK_INFO]),
        ("ver", &1u32.to_le_bytes()),
        ("chunk_pos", &0u64.to_le_bytes()),
    ];
    record(&fields, &[0; 8])
}

/// The bag header record: the index at `index_pos`, `conn_count` connections, `chunk_count`
/// chunks. Its length does not depend on them.
pub fn bag_header(index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
    let (i, c, n) = (
        index_pos.to_le_bytes(),
        conn_count.to_le_bytes(),
        chunk_count.to_le_bytes(),
    );
    let fields: [(&str, &[u8]); 4] = [
        ("op", &[OP_BAG_HEADER]),
        ("index_pos", &i),
        ("conn_count", &c),
        ("chunk_count", &n),
    ];
    record(&fields, &[b' '; BAG_HEADER_PADDING_BYTES])
}

/// A closed bag of `records` (chunks and what else belongs before the index, holding
/// `chunk_count` chunks and `conn_count` connections), then `index`, then one chunk info per
/// chunk: the bag header points at `index`.
pub fn bag(records: &[Vec<u8>], index: &[Vec<u8>], conn_count: u32, chunk_count: u32) -> Vec<u8> {
    let body = records.concat();
    let index_pos = (MAGIC.len() + bag_header(0, 0, 0).len() + body.len()) as u64;
    let infos = (0..chunk_count).map(|_| chunk_info());
    let index: Vec<u8> = index.iter().cloned().chain(infos).flatten().collect();
    let header = bag_header(index_pos, conn_count, chunk_count);
    [MAGIC, &header, &body, &index].concat()
}
