//! ROS 1 bag files, format 2.0: the laser scans of one topic, read chunk by chunk.
//!
//! A bag is the line `#ROSBAG V2.0\n` followed by records, each (little-endian)
//! `header_len: u32, header, data_len: u32, data`, the header being fields
//! `field_len: u32, name=value`. The `op` field names the record: bag header 0x03 (`index_pos`,
//! `conn_count`, `chunk_count`), chunk 0x05 (`compression` none, bz2 or lz4 (an LZ4 frame),
//! `size` unpacked; its data is more records), connection 0x07 (`conn`, `topic`; its data holds
//! `type=…`), message data 0x02 (`conn`, `time`; its data is the serialised message), index data
//! 0x04 and chunk info 0x06.
//!
//! [`parse_rosbag`], step by step:
//! 1. Check the magic line and that the first record is the bag header.
//! 2. Walk the records in file order, unpacking each chunk and walking its records: note every
//!    connection, keep the messages of laser-scan connections.
//! 3. Choose the topic: the one asked for, else the only `sensor_msgs/LaserScan` or
//!    `sensor_msgs/MultiEchoLaserScan` topic.
//! 4. Decode each of its messages (ROS 1 serialisation: `std_msgs/Header` = `uint32 seq`,
//!    `time stamp` (`uint32 secs`, `uint32 nsecs`), `string frame_id`; then `float32`
//!    `angle_min`, `angle_max`, `angle_increment`, `time_increment`, `scan_time`, `range_min`,
//!    `range_max`, `float32[] ranges`, …; MultiEcho: `LaserEcho[] ranges`, of which the first
//!    echo is kept) into a [`Scan`] whose ranges outside `[range_min, range_max]` are no return.
//!
//! The index is never used, so a bag whose recorder died (no index) reads too. Departure from
//! readers that trust it: an index data record is skipped by its declared length, or, when no
//! record starts there, by `count × 12` bytes, the size of a version-1 entry. The shared
//! `demo.bag` needs this: its index records declare 20 bytes an entry but hold 12.
//!
//! Beams come in increasing bearing order: a scan with a negative `angle_increment` is reversed.
//! A message's stamp is its header stamp, or the bag's receive time when the header's is zero.
//! Errors name the file, the byte offset of the record (for a compressed chunk: the chunk's
//! offset and the record's offset in the unpacked data) and what is wrong. No input panics, and
//! no chunk is unpacked whose declared `size` is more than 16× its packed data or 64 MiB, or
//! than what the file's earlier chunks leave of 16× the file's size or 64 MiB (see
//! [`io`](super)); a chunk is unpacked to at most one byte more than its `size`.
//!
//! Complexity: O(file size) plus decompression; laser messages are copied once.

use super::topics::{merge_topics, TopicInfo};
use super::{unpack_within, IoError, ReadOptions, StampedScan, UnpackBudget};
use crate::scan::{Scan, ScanError};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Display;
use std::io::Read;
use std::path::Path;

/// The first line of every ROS 1 bag of format version 2.0.
pub const ROSBAG_MAGIC: &[u8] = b"#ROSBAG V2.0\n";

const OP_MESSAGE_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;

/// Message types read as laser scans.
const LASER_SCAN_TYPE: &str = "sensor_msgs/LaserScan";
const MULTI_ECHO_TYPE: &str = "sensor_msgs/MultiEchoLaserScan";

/// Bytes of one version-1 index data entry: `time` (8) and `offset` (4) \[bytes\].
const INDEX_ENTRY_BYTES: usize = 12;

/// Reads the laser scans of one topic of a ROS 1 bag (see the module docs), in file order.
/// `opts.topic` picks the topic; `opts.min_range_m` and `opts.max_range_m` override the
/// messages' `range_min` and `range_max`. The stamps are \[s\] since the Unix epoch.
pub fn parse_rosbag(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<Vec<StampedScan>, IoError> {
    // 1.–2. The magic line, then every record, chunks unpacked.
    let walk = walk_bag(bytes, path)?;
    // 3. The topic.
    let topic = choose_topic(&walk.connections, opts.topic.as_deref(), path)?;
    // 4. Its messages.
    let mut scans = Vec::new();
    for m in &walk.messages {
        let Some(conn) = walk.connections.get(&m.conn) else {
            let reason = format!("message on connection {}, which no record defines", m.conn);
            return Err(m.at.error(path, reason));
        };
        if conn.topic != topic || !conn.is_laser() {
            continue;
        }
        let what = format!("{topic} message {}", scans.len());
        let msg = decode_laser(&m.data, conn.msg_type == MULTI_ECHO_TYPE)
            .map_err(|r| m.at.error(path, format!("{what}: {r}")))?;
        let stamp_s = if msg.stamp_s > 0.0 {
            msg.stamp_s
        } else {
            m.time_s
        };
        let scan =
            laser_scan(&msg.beams, opts).map_err(|e| m.at.error(path, format!("{what}: {e}")))?;
        scans.push(StampedScan {
            scan,
            stamp_s: Some(stamp_s),
        });
    }
    Ok(scans)
}

/// Checks the magic line and walks every record of the bag, chunks unpacked.
fn walk_bag(bytes: &[u8], path: &Path) -> Result<Walk, IoError> {
    if !bytes.starts_with(ROSBAG_MAGIC) {
        return Err(Place::File(0).error(path, "not a ROS bag: no \"#ROSBAG V2.0\" line"));
    }
    walk_bag_within(bytes, path, UnpackBudget::of_file(bytes.len()))
}

/// [`walk_bag`] with chunks unpacked within `budget`.
fn walk_bag_within(bytes: &[u8], path: &Path, budget: UnpackBudget) -> Result<Walk, IoError> {
    let mut walk = Walk::new(budget);
    let file = |pos: usize| Place::File(pos as u64);
    walk.records(bytes, ROSBAG_MAGIC.len(), &file, false, path)?;
    walk.check_complete(bytes.len(), path)?;
    Ok(walk)
}

/// Every topic of a ROS 1 bag with its message type and message count (for
/// [`list_topics`](super::list_topics)).
pub(crate) fn rosbag_topics(bytes: &[u8], path: &Path) -> Result<Vec<TopicInfo>, IoError> {
    let walk = walk_bag(bytes, path)?;
    Ok(merge_topics(walk.connections.iter().map(|(id, c)| {
        TopicInfo {
            topic: c.topic.clone(),
            msg_type: c.msg_type.clone(),
            messages: walk.counts.get(id).copied().unwrap_or(0),
        }
    })))
}

/// The beams of one `sensor_msgs/LaserScan`, however it was stored.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LaserBeams {
    /// Bearing of the first beam \[rad\].
    pub angle_min_rad: f64,
    /// Bearing step from one beam to the next \[rad\]; may be negative.
    pub angle_increment_rad: f64,
    /// The message's shortest valid range \[m\].
    pub range_min_m: f64,
    /// The message's longest valid range \[m\].
    pub range_max_m: f64,
    /// The ranges \[m\], in message order.
    pub ranges_m: Vec<f64>,
}

/// The [`Scan`] of a laser message: beam i at `angle_min + i·angle_increment`, reversed when
/// the increment is negative; the options' range limits override the message's.
pub(crate) fn laser_scan(beams: &LaserBeams, opts: &ReadOptions) -> Result<Scan, ScanError> {
    let min_m = opts.min_range_m.unwrap_or(beams.range_min_m);
    let max_m = opts.max_range_m.unwrap_or(beams.range_max_m);
    let mut ranges = beams.ranges_m.clone();
    let (mut start, mut step) = (beams.angle_min_rad, beams.angle_increment_rad);
    if step < 0.0 {
        ranges.reverse();
        start += ranges.len().saturating_sub(1) as f64 * step;
        step = -step;
    }
    Scan::uniform(start, step, ranges, min_m, max_m)
}

/// Where a record lies: at a byte of the file, or inside a compressed chunk's unpacked data.
#[derive(Debug, Clone, Copy)]
enum Place {
    File(u64),
    Chunk {
        chunk_at: u64,
        compression: &'static str,
        inner: u64,
    },
}

impl Place {
    fn error(self, path: &Path, reason: impl Display) -> IoError {
        let (offset, reason) = match self {
            Place::File(at) => (at, reason.to_string()),
            Place::Chunk {
                chunk_at,
                compression,
                inner,
            } => (
                chunk_at,
                format!(
                    "in the {compression} chunk, at byte {inner} of its unpacked data: {reason}"
                ),
            ),
        };
        IoError::Record {
            path: path.to_path_buf(),
            offset,
            reason,
        }
    }
}

/// A connection: a topic and its message type.
#[derive(Debug, Clone)]
struct Connection {
    topic: String,
    msg_type: String,
}

impl Connection {
    fn is_laser(&self) -> bool {
        self.msg_type == LASER_SCAN_TYPE || self.msg_type == MULTI_ECHO_TYPE
    }
}

/// A message kept for decoding.
struct RawMessage {
    conn: u32,
    /// The bag's receive time \[s\].
    time_s: f64,
    data: Vec<u8>,
    at: Place,
}

/// What the record walk found.
struct Walk {
    connections: HashMap<u32, Connection>,
    messages: Vec<RawMessage>,
    /// `index_pos` and `chunk_count` of the bag header, once seen.
    header: Option<(u64, u32)>,
    chunk_infos: u64,
    /// Messages per connection, laser or not.
    counts: HashMap<u32, usize>,
    /// What the chunks may still unpack to.
    budget: UnpackBudget,
}

impl Walk {
    fn new(budget: UnpackBudget) -> Self {
        Walk {
            connections: HashMap::new(),
            messages: Vec::new(),
            header: None,
            chunk_infos: 0,
            counts: HashMap::new(),
            budget,
        }
    }

    /// Walks the records of `buf` from `pos`, the file's or (`in_chunk`) a chunk's; `place`
    /// tells where a buffer position is.
    fn records(
        &mut self,
        buf: &[u8],
        mut pos: usize,
        place: &dyn Fn(usize) -> Place,
        in_chunk: bool,
        path: &Path,
    ) -> Result<(), IoError> {
        let top = !in_chunk;
        while pos < buf.len() {
            let at = place(pos);
            let err = |reason: String| at.error(path, reason);
            let rec = Record::at(buf, pos).map_err(err)?;
            if top && self.header.is_none() && rec.op != OP_BAG_HEADER {
                return Err(err(format!(
                    "the first record must be the bag header (op 0x03), not op {:#04x}",
                    rec.op
                )));
            }
            if rec.op == OP_INDEX_DATA {
                pos = skip_index(buf, &rec).map_err(err)?;
                continue;
            }
            let data = rec.data(buf).map_err(err)?;
            match rec.op {
                OP_BAG_HEADER if top && self.header.is_none() => {
                    let index_pos = rec.u64_field("index_pos").map_err(err)?;
                    let chunks = rec.u32_field("chunk_count").map_err(err)?;
                    self.header = Some((index_pos, chunks));
                }
                OP_BAG_HEADER => return Err(err("a second bag header".into())),
                OP_CHUNK if top => self.chunk(&rec, data, pos, path)?,
                OP_CHUNK => return Err(err("a chunk inside a chunk".into())),
                OP_CONNECTION => self.connection(&rec, data).map_err(err)?,
                OP_MESSAGE_DATA => self.message(&rec, data, at).map_err(err)?,
                OP_CHUNK_INFO => self.chunk_infos += 1,
                _ => {} // Unknown record types are skipped, for newer writers.
            }
            pos = rec.end();
        }
        Ok(())
    }

    /// Unpacks a chunk and walks its records.
    fn chunk(&mut self, rec: &Record, data: &[u8], at: usize, path: &Path) -> Result<(), IoError> {
        let err = |reason: String| Place::File(at as u64).error(path, reason);
        let compression = rec.str_field("compression").map_err(err)?;
        let size = rec.u32_field("size").map_err(err)? as usize;
        let (plain, compression) =
            unpack(data, &compression, size, &mut self.budget).map_err(err)?;
        let chunk_at = at as u64;
        let data_at = rec.data_start as u64;
        let place = move |inner: usize| match compression {
            None => Place::File(data_at + inner as u64),
            Some(compression) => Place::Chunk {
                chunk_at,
                compression,
                inner: inner as u64,
            },
        };
        self.records(&plain, 0, &place, true, path)
    }

    fn connection(&mut self, rec: &Record, data: &[u8]) -> Result<(), String> {
        let conn = rec.u32_field("conn")?;
        let topic = rec.str_field("topic")?;
        let fields = header_fields(data).map_err(|r| format!("connection data: {r}"))?;
        let msg_type = field(&fields, "type")
            .map(|v| String::from_utf8_lossy(v).into_owned())
            .ok_or("connection data has no type field")?;
        self.connections
            .entry(conn)
            .or_insert(Connection { topic, msg_type });
        Ok(())
    }

    fn message(&mut self, rec: &Record, data: &[u8], at: Place) -> Result<(), String> {
        let conn = rec.u32_field("conn")?;
        let time_s = rec.time_field("time")?;
        *self.counts.entry(conn).or_default() += 1;
        // Connections come before their messages; one that does not is kept and resolved later.
        if self.connections.get(&conn).is_some_and(|c| !c.is_laser()) {
            return Ok(());
        }
        self.messages.push(RawMessage {
            conn,
            time_s,
            data: data.to_vec(),
            at,
        });
        Ok(())
    }

    /// A bag closed by its recorder has its index from `index_pos` on, with one chunk info
    /// record per chunk: less means the file was cut.
    fn check_complete(&self, len: usize, path: &Path) -> Result<(), IoError> {
        let Some((index_pos, chunk_count)) = self.header else {
            let reason = "the file ends before the bag header";
            return Err(Place::File(ROSBAG_MAGIC.len() as u64).error(path, reason));
        };
        if index_pos != 0 && (index_pos > len as u64 || self.chunk_infos < u64::from(chunk_count)) {
            let reason = format!(
                "the bag header puts the index at byte {index_pos} with {chunk_count} chunk info \
                 records, but the file ends at byte {len} with {} of them: the bag is truncated",
                self.chunk_infos
            );
            return Err(Place::File(len as u64).error(path, reason));
        }
        Ok(())
    }
}

/// Where the record after an index data record starts: after its declared data if a record
/// starts there, else after `count` entries of 12 bytes.
fn skip_index(buf: &[u8], rec: &Record) -> Result<usize, String> {
    let declared = rec.end();
    if starts_record(buf, declared) {
        return Ok(declared);
    }
    let count = rec.u32_field("count")? as usize;
    let by_count = rec
        .data_start
        .saturating_add(count.saturating_mul(INDEX_ENTRY_BYTES));
    if by_count != declared && starts_record(buf, by_count) {
        return Ok(by_count);
    }
    Err(format!(
        "index data of {} bytes ({count} entries) is followed by no record, neither at byte \
         {declared} nor at {by_count}: truncated or corrupt",
        rec.data_len
    ))
}

/// True at the end of `buf` or where a whole record header lies (its data may be cut short:
/// the walk then reports that record).
fn starts_record(buf: &[u8], pos: usize) -> bool {
    pos == buf.len() || Record::at(buf, pos).is_ok()
}

/// A chunk's data unpacked, its declared `size` taken from `budget` first, and the
/// compression's name when it was compressed.
fn unpack<'a>(
    data: &'a [u8],
    compression: &str,
    size: usize,
    budget: &mut UnpackBudget,
) -> Result<(Cow<'a, [u8]>, Option<&'static str>), String> {
    let (name, reader): (&'static str, Box<dyn Read + 'a>) = match compression {
        "none" if data.len() == size => return Ok((Cow::Borrowed(data), None)),
        "none" => {
            return Err(format!(
                "uncompressed chunk of {} bytes, but its header says {size}",
                data.len()
            ))
        }
        "bz2" => ("bz2", Box::new(bzip2::read::BzDecoder::new(data))),
        "lz4" => ("lz4", Box::new(lz4_flex::frame::FrameDecoder::new(data))),
        other => {
            return Err(format!(
                "unknown chunk compression \"{other}\" (expected none, bz2 or lz4)"
            ))
        }
    };
    let what = format!("the {name} chunk's header says it");
    budget.take(size, Some(data.len()), &what)?;
    // At most `size + 1` bytes: enough to tell a chunk longer than its header says.
    let plain = unpack_within(reader, size, data.len())
        .map_err(|e| format!("the {name} chunk does not unpack: {e}"))?
        .ok_or_else(|| {
            format!(
                "the {name} chunk unpacks to {} or more bytes, but its header says {size}",
                size.saturating_add(1)
            )
        })?;
    if plain.len() != size {
        return Err(format!(
            "the {name} chunk unpacks to {} bytes, but its header says {size}",
            plain.len()
        ));
    }
    Ok((Cow::Owned(plain), Some(name)))
}

/// The topic to read: `asked` if it is a laser topic, else the only laser topic.
fn choose_topic(
    connections: &HashMap<u32, Connection>,
    asked: Option<&str>,
    path: &Path,
) -> Result<String, IoError> {
    let types: BTreeMap<&str, &str> = connections
        .values()
        .map(|c| (c.topic.as_str(), c.msg_type.as_str()))
        .collect();
    let laser: Vec<String> = connections
        .values()
        .filter(|c| c.is_laser())
        .map(|c| c.topic.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let listed = |v: &[String]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let reason = match asked {
        Some(t) if laser.iter().any(|l| l == t) => return Ok(t.to_string()),
        Some(t) => match types.get(t) {
            Some(ty) => format!("topic {t} carries {ty}, not laser scans"),
            None => format!("no topic {t} in the bag"),
        },
        None if laser.len() == 1 => return Ok(laser[0].clone()),
        None if laser.is_empty() => format!(
            "no {LASER_SCAN_TYPE} or {MULTI_ECHO_TYPE} topic in the bag (its topics: {})",
            types
                .iter()
                .map(|(t, ty)| format!("{t} ({ty})"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None => "several laser scan topics: choose one with the topic option".to_string(),
    };
    Err(IoError::Topic {
        path: path.to_path_buf(),
        reason: format!("{reason}; laser scan topics: {}", listed(&laser)),
        laser_topics: laser,
    })
}

/// One `name=value` header field, split at the first `=`.
type Field<'a> = (&'a [u8], &'a [u8]);

/// One record's header fields and where its data lies in its buffer.
struct Record<'a> {
    fields: Vec<Field<'a>>,
    op: u8,
    data_start: usize,
    data_len: usize,
}

impl<'a> Record<'a> {
    /// The record at `pos`: its header whole, its data not yet checked.
    fn at(buf: &'a [u8], pos: usize) -> Result<Record<'a>, String> {
        let mut r = Reader { buf, pos };
        let header_len = r.u32("header length")? as usize;
        let header = r.take(header_len, "header")?;
        let fields = header_fields(header)?;
        let data_len = r.u32("data length")? as usize;
        let op = match field(&fields, "op") {
            Some(&[op]) => op,
            Some(_) => return Err("the op field is not one byte".into()),
            None => return Err("the header has no op field".into()),
        };
        Ok(Record {
            fields,
            op,
            data_start: r.pos,
            data_len,
        })
    }

    fn end(&self) -> usize {
        self.data_start.saturating_add(self.data_len)
    }

    fn data(&self, buf: &'a [u8]) -> Result<&'a [u8], String> {
        let mut r = Reader {
            buf,
            pos: self.data_start,
        };
        r.take(self.data_len, "data")
    }

    fn bytes_field(&self, name: &str, len: usize) -> Result<&'a [u8], String> {
        match field(&self.fields, name) {
            Some(v) if v.len() == len => Ok(v),
            Some(v) => Err(format!("field {name} has {} bytes, not {len}", v.len())),
            None => Err(format!("the header has no {name} field")),
        }
    }

    fn u32_field(&self, name: &str) -> Result<u32, String> {
        let v = self.bytes_field(name, 4)?;
        Ok(u32::from_le_bytes([v[0], v[1], v[2], v[3]]))
    }

    fn u64_field(&self, name: &str) -> Result<u64, String> {
        let v = self.bytes_field(name, 8)?;
        let mut b = [0; 8];
        b.copy_from_slice(v);
        Ok(u64::from_le_bytes(b))
    }

    /// A ROS `time`: `uint32 secs`, `uint32 nsecs`, as seconds.
    fn time_field(&self, name: &str) -> Result<f64, String> {
        let t = self.u64_field(name)?;
        Ok(time_s(t as u32, (t >> 32) as u32))
    }

    fn str_field(&self, name: &str) -> Result<String, String> {
        match field(&self.fields, name) {
            Some(v) => Ok(String::from_utf8_lossy(v).into_owned()),
            None => Err(format!("the header has no {name} field")),
        }
    }
}

/// The `name=value` fields of a record header (or of a connection record's data).
fn header_fields(header: &[u8]) -> Result<Vec<Field<'_>>, String> {
    let mut r = Reader {
        buf: header,
        pos: 0,
    };
    let mut fields = Vec::new();
    while r.pos < header.len() {
        let len = r.u32("header field length")? as usize;
        let f = r.take(len, "header field")?;
        let eq = f
            .iter()
            .position(|&b| b == b'=')
            .ok_or_else(|| format!("header field \"{}\" has no '='", String::from_utf8_lossy(f)))?;
        fields.push((&f[..eq], &f[eq + 1..]));
    }
    Ok(fields)
}

fn field<'a>(fields: &[Field<'a>], name: &str) -> Option<&'a [u8]> {
    fields
        .iter()
        .find(|(n, _)| *n == name.as_bytes())
        .map(|&(_, v)| v)
}

/// A ROS time as seconds.
fn time_s(secs: u32, nsecs: u32) -> f64 {
    f64::from(secs) + f64::from(nsecs) * 1e-9
}

/// A decoded laser message.
struct LaserMsg {
    /// Header stamp \[s\].
    stamp_s: f64,
    beams: LaserBeams,
}

/// Decodes a ROS 1 serialised LaserScan, or MultiEchoLaserScan keeping the first echo.
fn decode_laser(data: &[u8], multi_echo: bool) -> Result<LaserMsg, String> {
    let mut r = Reader { buf: data, pos: 0 };
    r.u32("header.seq")?;
    let stamp_s = time_s(r.u32("header.stamp.secs")?, r.u32("header.stamp.nsecs")?);
    let frame_len = r.u32("header.frame_id length")? as usize;
    r.take(frame_len, "header.frame_id")?;
    let angle_min_rad = r.f32("angle_min")?;
    r.f32("angle_max")?;
    let angle_increment_rad = r.f32("angle_increment")?;
    r.f32("time_increment")?;
    r.f32("scan_time")?;
    let range_min_m = r.f32("range_min")?;
    let range_max_m = r.f32("range_max")?;
    let n = r.u32("ranges length")? as usize;
    // Each range takes at least 4 bytes: a count beyond that is corrupt, not a reason to allocate.
    r.room(n.saturating_mul(4), "ranges")?;
    let mut ranges_m = Vec::with_capacity(n);
    for _ in 0..n {
        if multi_echo {
            let echoes = r.u32("echoes length")? as usize;
            r.room(echoes.saturating_mul(4), "echoes")?;
            let first = if echoes > 0 { r.f32("echo")? } else { f64::NAN };
            r.take((echoes.saturating_sub(1)) * 4, "echoes")?;
            ranges_m.push(first);
        } else {
            ranges_m.push(r.f32("ranges")?);
        }
    }
    Ok(LaserMsg {
        stamp_s,
        beams: LaserBeams {
            angle_min_rad,
            angle_increment_rad,
            range_min_m,
            range_max_m,
            ranges_m,
        },
    })
}

/// Little-endian reads from a buffer, each failing with what ran past the end.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn left(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    fn room(&self, n: usize, what: &str) -> Result<(), String> {
        if n <= self.left() {
            Ok(())
        } else {
            Err(format!(
                "{what} ({n} bytes) runs past the end ({} bytes left): truncated or corrupt",
                self.left()
            ))
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        self.room(n, what)?;
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f32(&mut self, what: &str) -> Result<f64, String> {
        Ok(f64::from(f32::from_bits(self.u32(what)?)))
    }
}

#[cfg(test)]
mod tests {
    //! Bags written record by record (`io::test_support::ros1_bag`), read back.

    use super::*;
    use crate::io::test_support::ros1_bag::{self, chunk, chunk_info, connection, packed_chunk};
    use crate::io::test_support::{pack, packed_zeros, Packer};
    use proptest::prelude::*;

    /// A test LaserScan: beams from −1 rad by 0.5 rad, ranges limited to [0.1, 10] m.
    #[derive(Debug, Clone)]
    struct TestScan {
        secs: u32,
        nsecs: u32,
        ranges: Vec<f32>,
    }

    /// The ROS 1 serialisation of a LaserScan (or MultiEcho with two echoes a beam).
    fn laser_message(s: &TestScan, multi_echo: bool) -> Vec<u8> {
        ros1_bag::laser_scan(s.secs, s.nsecs, &s.ranges, multi_echo)
    }

    /// A message data record on `conn`, received at the scan's stamp.
    fn message(conn: u32, s: &TestScan, msg: &[u8]) -> Vec<u8> {
        ros1_bag::message(conn, s.secs, s.nsecs, msg)
    }

    /// A bag of `chunks` on one connection, closed: its header points at an index of one chunk
    /// info per chunk.
    fn bag(chunks: &[Vec<u8>]) -> Vec<u8> {
        ros1_bag::bag(chunks, &[], 1, chunks.len() as u32)
    }

    fn test_scans() -> Vec<TestScan> {
        let s = |secs, nsecs, ranges: &[f32]| TestScan {
            secs,
            nsecs,
            ranges: ranges.to_vec(),
        };
        vec![
            s(100, 0, &[1.0, 2.0, 0.05, 3.5]),
            s(100, 500_000_000, &[1.25, f32::NAN, 11.0, 3.0]),
            s(101, 0, &[1.5, 2.5, 9.5, f32::INFINITY]),
        ]
    }

    /// One bag per compression: connection and first scan in one chunk, the others after.
    fn test_bag(compression: &str) -> Vec<u8> {
        let scans = test_scans();
        let msg = |s| message(0, s, &laser_message(s, false));
        let first = [connection(0, "/scan", LASER_SCAN_TYPE), msg(&scans[0])].concat();
        let rest: Vec<u8> = scans[1..].iter().flat_map(msg).collect();
        bag(&[chunk(compression, &first), chunk(compression, &rest)])
    }

    fn parse(bytes: &[u8], opts: &ReadOptions) -> Result<Vec<StampedScan>, IoError> {
        parse_rosbag(bytes, Path::new("t.bag"), opts)
    }

    fn assert_reads_back(got: &[StampedScan], want: &[TestScan]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert_eq!(g.stamp_s, Some(time_s(w.secs, w.nsecs)));
            let want_bearings: Vec<f64> = (0..w.ranges.len())
                .map(|i| f64::from(-1.0f32) + i as f64 * f64::from(0.5f32))
                .collect();
            assert_eq!(g.scan.bearings_rad(), &want_bearings[..]);
            for (i, &r) in w.ranges.iter().enumerate() {
                let r = f64::from(r);
                let want = (r.is_finite() && (0.1..=10.0).contains(&r)).then_some(r);
                assert_eq!(g.scan.range(i), want, "beam {i}");
            }
        }
    }

    #[test]
    fn written_bags_read_back_for_every_compression() {
        for compression in ["none", "bz2", "lz4"] {
            let got = parse(&test_bag(compression), &ReadOptions::default()).unwrap();
            assert_reads_back(&got, &test_scans());
        }
    }

    #[test]
    fn multi_echo_keeps_the_first_echo_and_negative_increments_reverse() {
        let s = &test_scans()[0];
        let inner = [
            connection(3, "/echoes", MULTI_ECHO_TYPE),
            message(3, s, &laser_message(s, true)),
        ]
        .concat();
        let got = parse(&bag(&[chunk("none", &inner)]), &ReadOptions::default()).unwrap();
        assert_reads_back(&got, std::slice::from_ref(s));
        let beams = LaserBeams {
            angle_min_rad: 1.0,
            angle_increment_rad: -0.5,
            range_min_m: 0.1,
            range_max_m: 10.0,
            ranges_m: vec![1.0, 2.0, 3.0],
        };
        let scan = laser_scan(&beams, &ReadOptions::default()).unwrap();
        assert_eq!(scan.bearings_rad(), &[0.0, 0.5, 1.0]);
        assert_eq!(scan.ranges_m(), &[3.0, 2.0, 1.0]);
    }

    #[test]
    fn topics_are_chosen_or_listed() {
        let s = &test_scans()[0];
        let inner = [
            connection(0, "/front", LASER_SCAN_TYPE),
            connection(1, "/rear", LASER_SCAN_TYPE),
            connection(2, "/odom", "nav_msgs/Odometry"),
            message(0, s, &laser_message(s, false)),
            message(2, s, b"not a laser scan"),
        ]
        .concat();
        let bytes = bag(&[chunk("none", &inner)]);
        let e = parse(&bytes, &ReadOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.bag: several laser scan topics: choose one with the topic option; \
             laser scan topics: /front, /rear"
        );
        let topic = |t: &str| ReadOptions {
            topic: Some(t.into()),
            ..Default::default()
        };
        assert_eq!(parse(&bytes, &topic("/front")).unwrap().len(), 1);
        assert!(parse(&bytes, &topic("/rear")).unwrap().is_empty());
        let e = parse(&bytes, &topic("/odom")).unwrap_err().to_string();
        assert!(e.contains("topic /odom carries nav_msgs/Odometry"), "{e}");
        let e = parse(&bytes, &topic("/nope")).unwrap_err();
        assert!(matches!(&e, IoError::Topic { laser_topics, .. } if laser_topics.len() == 2));
        assert!(e.to_string().contains("no topic /nope in the bag"), "{e}");
    }

    #[test]
    fn corrupt_bags_name_the_offset() {
        let bytes = test_bag("none");
        let e = parse(&bytes[..bytes.len() - 3], &ReadOptions::default()).unwrap_err();
        assert!(
            matches!(e, IoError::Record { offset, .. } if offset > 100),
            "{e}"
        );
        assert!(e.to_string().contains("runs past the end"), "{e}");
        let e = parse(b"#ROSBAG V1.2\n", &ReadOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.bag: byte 0: not a ROS bag: no \"#ROSBAG V2.0\" line"
        );
        // A bz2 chunk with its payload damaged.
        let mut bytes = test_bag("bz2");
        let n = bytes.len();
        bytes[n / 3] ^= 0xff;
        assert!(parse(&bytes, &ReadOptions::default()).is_err());
        // Cut exactly between records: the missing chunk info record tells.
        let full = test_bag("none");
        let cut = full.len() - chunk_info().len();
        let e = parse(&full[..cut], &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::Record { offset, .. } if offset == cut as u64));
        assert!(e.to_string().ends_with("the bag is truncated"), "{e}");
    }

    #[test]
    fn every_truncation_is_an_error() {
        for compression in ["none", "bz2", "lz4"] {
            let bytes = test_bag(compression);
            for len in (0..bytes.len()).step_by(37) {
                let r = parse(&bytes[..len], &ReadOptions::default());
                assert!(r.is_err(), "{compression}: cut at {len} of {}", bytes.len());
            }
        }
    }

    #[test]
    fn topics_are_listed_with_their_counts_laser_or_not() {
        let s = &test_scans()[0];
        let inner = [
            connection(0, "/front", LASER_SCAN_TYPE),
            connection(2, "/odom", "nav_msgs/Odometry"),
            message(0, s, &laser_message(s, false)),
            message(2, s, b"x"),
            message(2, s, b"y"),
        ]
        .concat();
        let bytes = bag(&[chunk("lz4", &inner)]);
        let topic = |t: &str, ty: &str, messages| TopicInfo {
            topic: t.into(),
            msg_type: ty.into(),
            messages,
        };
        assert_eq!(
            rosbag_topics(&bytes, Path::new("t.bag")).unwrap(),
            [
                topic("/front", LASER_SCAN_TYPE, 1),
                topic("/odom", "nav_msgs/Odometry", 2)
            ]
        );
    }

    /// Where the first chunk of a bag made by [`bag`] starts \[bytes\].
    fn first_chunk_at() -> usize {
        bag(&[]).len()
    }

    #[test]
    fn a_chunk_that_says_it_unpacks_past_the_limit_is_refused_before_unpacking() {
        // A real bomb: 80 MiB of zeros in an LZ4 frame of a few hundred KB, declared honestly.
        let size = 80 << 20;
        let data = packed_zeros(Packer::Lz4, size);
        let bytes = bag(&[packed_chunk("lz4", &data, size)]);
        let e = parse(&bytes, &ReadOptions::default()).unwrap_err();
        assert!(
            matches!(e, IoError::Record { offset, .. } if offset == first_chunk_at() as u64),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            format!(
                "t.bag: byte {}: the lz4 chunk's header says it unpacks to 83886080 bytes, more \
                 than its limit of 67108864 bytes, 16× its {} bytes or 64 MiB, whichever is more; is \
                 it a decompression bomb?",
                first_chunk_at(),
                data.len()
            )
        );
    }

    #[test]
    fn chunks_unpack_within_the_file_s_budget() {
        let s = &test_scans()[0];
        let inner = [
            connection(0, "/scan", LASER_SCAN_TYPE),
            message(0, s, &laser_message(s, false)),
        ]
        .concat();
        let n = inner.len();
        for compression in ["bz2", "lz4"] {
            let bytes = bag(&[chunk(compression, &inner), chunk(compression, &inner)]);
            let p = Path::new("t.bag");
            // Both chunks fit a budget of just their size.
            let walk = walk_bag_within(&bytes, p, UnpackBudget::limited(bytes.len(), 2 * n));
            assert_eq!(walk.unwrap().messages.len(), 2, "{compression}");
            // One byte less, and the second chunk is refused: at its offset, naming the limit.
            let budget = UnpackBudget::limited(bytes.len(), 2 * n - 1);
            let Err(e) = walk_bag_within(&bytes, p, budget) else {
                panic!("{compression}: the second chunk passed");
            };
            let second = first_chunk_at() + chunk(compression, &inner).len();
            assert_eq!(
                e.to_string(),
                format!(
                    "t.bag: byte {second}: the {compression} chunk's header says it unpacks to {n} \
                     bytes, more than the {} bytes left ({n} bytes unpacked before) of the file's limit of {} \
                     bytes; is it a decompression bomb?",
                    n - 1,
                    2 * n - 1
                )
            );
        }
    }

    #[test]
    fn a_chunk_that_unpacks_to_more_or_less_than_its_header_says_is_an_error() {
        let inner = connection(0, "/scan", LASER_SCAN_TYPE);
        let n = inner.len();
        for (packer, compression) in [(Packer::Bz2, "bz2"), (Packer::Lz4, "lz4")] {
            let data = pack(packer, &inner);
            for (size, want) in [
                (
                    n - 1,
                    format!("the {compression} chunk unpacks to {n} or more bytes"),
                ),
                (
                    n + 1,
                    format!("the {compression} chunk unpacks to {n} bytes"),
                ),
            ] {
                let bytes = bag(&[packed_chunk(compression, &data, size)]);
                let e = parse(&bytes, &ReadOptions::default()).unwrap_err();
                let want = format!("{want}, but its header says {size}");
                assert!(e.to_string().ends_with(&want), "{e}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn never_panics_on_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = parse(&bytes, &ReadOptions::default());
            let _ = parse(&[ROSBAG_MAGIC, &bytes[..]].concat(), &ReadOptions::default());
        }

        #[test]
        fn never_panics_on_flipped_bytes(
            flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 1..4),
            which in 0usize..3,
        ) {
            let mut bytes = test_bag(["none", "bz2", "lz4"][which]);
            for (i, x) in flips {
                let i = i.index(bytes.len());
                bytes[i] ^= x;
            }
            let _ = parse(&bytes, &ReadOptions::default());
        }
    }
}
