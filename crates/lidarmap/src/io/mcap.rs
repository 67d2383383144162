//! MCAP files, ROS 2's default bag format: the CDR-encoded `sensor_msgs/msg/LaserScan` (or
//! `MultiEchoLaserScan`) messages of one topic.
//!
//! An MCAP file is the magic `\x89MCAP0\r\n`, records (header, schemas, channels, messages,
//! chunks of them compressed with zstd or lz4, indexes), and the magic again. The `mcap`
//! crate's linear reader walks the records in file order, unpacking chunks and checking
//! their CRCs; schemas, channels and messages are parsed and linked here, every other record
//! (the summary, indexes, attachments) is skipped, so a file whose recorder died reads up to
//! where it was cut, and is then reported as truncated.
//!
//! [`parse_mcap`], step by step:
//! 1. Walk the messages: count them per channel, keep those of ROS 2 laser scan channels.
//! 2. Choose the topic: the one asked for, else the only laser scan topic (its type is the
//!    channel's schema name).
//! 3. Decode each of its messages ([`LaserScanMsg`](super::LaserScanMsg); the channel's
//!    message encoding must be `cdr`) into a [`Scan`](crate::scan::Scan): ranges outside
//!    `[range_min, range_max]` are no return, a negative increment is reversed, the stamp is the
//!    header's (the log time when the header's is zero) \[s\]. A message that is a zstd frame
//!    (a rosbag2 bag compressed per message) is unpacked first.
//!
//! Errors name the file, a byte offset and the message: for a malformed file, how far it had
//! been read (the end of the record at fault, or a point inside the chunk holding it) and how
//! many messages came before; for a bad message, its index on the topic. No input panics: a
//! record's declared length (a chunk's, and each record's inside it) is checked against
//! [`unpack_limit`] of the file's length before anything is allocated for it, and all the
//! records together (those of chunks as they are unpacked) and the compressed messages must
//! fit in that much too ([`UnpackBudget`]; see [`io`](super)). Each length-prefixed field of a
//! schema or channel is checked against the bytes left in its record ([`check_fields`]), and
//! each record of an uncompressed chunk against the chunk ([`check_plain_chunks`]): both guard
//! the `mcap` crate (0.26), which reserves a string's declared length before reading it (up to
//! 4 GB) and subtracts a record running past its chunk from what is left of the chunk
//! unchecked; fuzzing found both.
//!
//! Complexity: O(file size) plus decompression; laser messages are copied once.

use super::topics::{
    cdr_scan, choose_laser_topic, is_ros2_laser, merge_topics, no_returns, TopicInfo,
};
use super::{unpack_limit, IoError, ReadOptions, StampedScan, UnpackBudget};
use ::mcap::records::{op, MessageHeader, Record};
use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The first (and last) eight bytes of every MCAP file.
pub const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// The message encoding of ROS 2 channels.
const CDR_ENCODING: &str = "cdr";

/// Reads the laser scans of one topic of an MCAP file (see the module docs), in file order.
/// `opts.topic` picks the topic; `opts.min_range_m` and `opts.max_range_m` override the
/// messages' `range_min` and `range_max`. The stamps are \[s\] since the Unix epoch.
pub fn parse_mcap(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<Vec<StampedScan>, IoError> {
    // 1. Every message, laser ones kept.
    let walk = walk(bytes, path)?;
    // 2. The topic.
    let topic = choose_laser_topic(&walk.topics(), opts.topic.as_deref(), path)?;
    // 3. Its messages.
    let scans = topic_scans(&walk, &topic, opts, path)?;
    if let Some(reason) = no_returns(&scans, &topic) {
        let offset = walk
            .laser
            .iter()
            .find(|m| m.topic == topic)
            .map_or(0, |m| m.at);
        return Err(IoError::Record {
            path: path.to_path_buf(),
            offset,
            reason,
        });
    }
    Ok(scans)
}

/// One part of a split bag: its topics, and the scans of `topic` when it is one of its laser
/// scan topics (none otherwise), in file order.
pub(crate) fn mcap_topic_scans(
    bytes: &[u8],
    path: &Path,
    topic: &str,
    opts: &ReadOptions,
) -> Result<(Vec<TopicInfo>, Vec<StampedScan>), IoError> {
    let walk = walk(bytes, path)?;
    Ok((walk.topics(), topic_scans(&walk, topic, opts, path)?))
}

/// The scans of the laser messages of `topic`, whose channels must encode CDR.
fn topic_scans(
    walk: &Walk,
    topic: &str,
    opts: &ReadOptions,
    path: &Path,
) -> Result<Vec<StampedScan>, IoError> {
    let (mut scans, mut budget) = (Vec::new(), walk.budget);
    for m in walk.laser.iter().filter(|m| m.topic == topic) {
        let fail = |reason: String| IoError::Record {
            path: path.to_path_buf(),
            offset: m.at,
            reason: format!("{topic} message {}: {reason}", scans.len()),
        };
        if m.encoding != CDR_ENCODING {
            return Err(fail(format!(
                "the channel's message encoding is \"{}\"; only {CDR_ENCODING} is read",
                m.encoding
            )));
        }
        let scan = cdr_scan(&m.data, &m.msg_type, m.log_time_s, opts, &mut budget);
        scans.push(scan.map_err(fail)?);
    }
    Ok(scans)
}

/// Every topic of an MCAP file with its type (the channel's schema name) and message count.
pub(crate) fn mcap_topics(bytes: &[u8], path: &Path) -> Result<Vec<TopicInfo>, IoError> {
    Ok(walk(bytes, path)?.topics())
}

/// A laser scan message kept for decoding.
struct LaserMessage {
    topic: String,
    msg_type: String,
    encoding: String,
    /// When it was logged \[s\].
    log_time_s: f64,
    data: Vec<u8>,
    /// How far the file had been read when it came \[bytes\].
    at: u64,
}

/// What the walk found.
struct Walk {
    /// (topic, type) → messages.
    counts: BTreeMap<(String, String), usize>,
    laser: Vec<LaserMessage>,
    /// What the file's records and compressed messages may still unpack to.
    budget: UnpackBudget,
}

impl Walk {
    fn topics(&self) -> Vec<TopicInfo> {
        merge_topics(self.counts.iter().map(|((topic, msg_type), &n)| TopicInfo {
            topic: topic.clone(),
            msg_type: msg_type.clone(),
            messages: n,
        }))
    }
}

/// Drives the `mcap` crate's sans-io linear reader over the file, feeding it what it asks for,
/// and links each message to its channel.
fn walk(bytes: &[u8], path: &Path) -> Result<Walk, IoError> {
    walk_within(bytes, path, UnpackBudget::of_file(bytes.len()))
}

/// [`walk`], with every record (those of chunks unpacked) taken from `budget`.
fn walk_within(bytes: &[u8], path: &Path, budget: UnpackBudget) -> Result<Walk, IoError> {
    if !bytes.starts_with(MCAP_MAGIC) {
        return Err(IoError::Record {
            path: path.to_path_buf(),
            offset: 0,
            reason: "not an MCAP file: it does not start with the MCAP magic".into(),
        });
    }
    check_plain_chunks(bytes).map_err(|(offset, reason)| IoError::Record {
        path: path.to_path_buf(),
        offset: offset as u64,
        reason,
    })?;
    let options = LinearReaderOptions::default()
        // The longest record, and the most a chunk may unpack to: corrupt lengths fail here
        // instead of allocating.
        .with_record_length_limit(unpack_limit(bytes.len()))
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true);
    let mut reader = LinearReader::new_with_options(options);
    let mut walk = Walk {
        counts: BTreeMap::new(),
        laser: Vec::new(),
        budget,
    };
    let mut links = Links::default();
    let (mut fed, mut messages) = (0usize, 0usize);
    let fail = |fed: usize, messages: usize, reason: String| IoError::Record {
        path: path.to_path_buf(),
        offset: fed as u64,
        reason: format!("{reason} (after {messages} messages)"),
    };
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| fail(fed, messages, error_chain(&e)))? {
            LinearReadEvent::ReadRequest(want) => {
                let rest = bytes.get(fed..).unwrap_or_default();
                let n = want.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                fed += n;
            }
            LinearReadEvent::Record { opcode, data } => {
                let what = format!("record (op {opcode:#04x})");
                let len = RECORD_HEAD_BYTES + data.len();
                walk.budget
                    .take(len, None, &what)
                    .map_err(|reason| fail(fed, messages, reason))?;
                let message = links
                    .record(opcode, data)
                    .map_err(|reason| fail(fed, messages, reason))?;
                if let Some((channel, header, data)) = message {
                    messages += 1;
                    walk.note(channel, &header, data, fed as u64);
                }
            }
        }
    }
    Ok(walk)
}

impl Walk {
    /// Counts a message on its channel's topic, and keeps it when it is a laser scan.
    fn note(&mut self, channel: &ChannelInfo, header: &MessageHeader, data: &[u8], at: u64) {
        let key = (channel.topic.clone(), channel.msg_type.clone());
        *self.counts.entry(key).or_default() += 1;
        if is_ros2_laser(&channel.msg_type) {
            self.laser.push(LaserMessage {
                topic: channel.topic.clone(),
                encoding: channel.encoding.clone(),
                msg_type: channel.msg_type.clone(),
                log_time_s: header.log_time as f64 * 1e-9,
                data: data.to_vec(),
                at,
            });
        }
    }
}

/// A channel as its record defines it, with its schema's name (empty without a schema).
#[derive(Debug, Clone, PartialEq)]
struct ChannelInfo {
    topic: String,
    encoding: String,
    msg_type: String,
}

/// A message linked to its channel: the channel, the message's header, its data.
type Linked<'c, 'a> = (&'c ChannelInfo, MessageHeader, &'a [u8]);

/// The schemas (their names) and channels defined so far, by id.
#[derive(Default)]
struct Links {
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
}

impl Links {
    /// One record: a schema or a channel is noted (an id defined again must say the same), a
    /// message is returned with its channel, every other record is skipped.
    fn record<'a>(&mut self, opcode: u8, data: &'a [u8]) -> Result<Option<Linked<'_, 'a>>, String> {
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            return Ok(None);
        }
        check_fields(opcode, data)?;
        match ::mcap::parse_record(opcode, data).map_err(|e| error_chain(&e))? {
            Record::Schema { header, .. } => {
                let id = header.id;
                define(&mut self.schemas, id, header.name, "schema")?;
            }
            Record::Channel(c) => {
                let msg_type = match c.schema_id {
                    0 => String::new(),
                    id => self.schemas.get(&id).cloned().ok_or_else(|| {
                        format!(
                            "channel {} names schema {id}, which no record defines",
                            c.id
                        )
                    })?,
                };
                let info = ChannelInfo {
                    topic: c.topic,
                    encoding: c.message_encoding,
                    msg_type,
                };
                define(&mut self.channels, c.id, info, "channel")?;
            }
            Record::Message { header, data } => {
                let Some(channel) = self.channels.get(&header.channel_id) else {
                    return Err(format!(
                        "message {} is on channel {}, which no record defines",
                        header.sequence, header.channel_id
                    ));
                };
                let std::borrow::Cow::Borrowed(data) = data else {
                    return Err("a message that is not in the record".into());
                };
                return Ok(Some((channel, header, data)));
            }
            _ => {}
        }
        Ok(None)
    }
}

/// Defines `id` as `value`; defining it again must give the same value.
fn define<T: PartialEq + std::fmt::Debug>(
    by_id: &mut HashMap<u16, T>,
    id: u16,
    value: T,
    what: &str,
) -> Result<(), String> {
    match by_id.get(&id) {
        Some(old) if *old != value => Err(format!(
            "{what} {id} is defined twice, as {old:?} and as {value:?}"
        )),
        Some(_) => Ok(()),
        None => {
            by_id.insert(id, value);
            Ok(())
        }
    }
}

/// Checks that each length-prefixed field of a schema or channel record lies inside the record
/// before the `mcap` crate parses it, which reserves a field's declared length first.
fn check_fields(opcode: u8, record: &[u8]) -> Result<(), String> {
    let mut f = Fields { record, at: 0 };
    match opcode {
        op::SCHEMA => {
            f.skip(2, "schema id")?;
            f.prefixed("schema name")?;
            f.prefixed("schema encoding")
        }
        op::CHANNEL => {
            f.skip(4, "channel and schema ids")?;
            f.prefixed("channel topic")?;
            f.prefixed("channel message encoding")?;
            let map_end = f.u32("channel metadata")?.saturating_add(f.at);
            while f.at < map_end && f.at < record.len() {
                f.prefixed("channel metadata key")?;
                f.prefixed("channel metadata value")?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Bytes before a record's body: its opcode and its `u64` length.
const RECORD_HEAD_BYTES: usize = 9;
/// Bytes of a chunk's fields before its compression string's length: start and end times,
/// uncompressed size, CRC.
const CHUNK_FIXED_BYTES: usize = 28;

/// Checks that every record inside an uncompressed chunk ends inside the chunk, before the
/// `mcap` crate reads it: it subtracts each record's length from what is left of the chunk
/// unchecked, which overflows on a record running past the chunk (a panic with overflow
/// checks, a walk into the bytes after the chunk without; found by fuzzing). The file's
/// top-level records are walked up to the first cut short, which is checked as far as it goes
/// (the reader reports the cut). Errors give the chunk's offset in the file.
fn check_plain_chunks(bytes: &[u8]) -> Result<(), (usize, String)> {
    let mut pos = MCAP_MAGIC.len();
    while let Some(len) = u64_at(bytes, pos + 1) {
        let start = pos + RECORD_HEAD_BYTES;
        let end = usize::try_from(len).ok().and_then(|l| start.checked_add(l));
        let body = &bytes[start..end.map_or(bytes.len(), |e| e.min(bytes.len()))];
        if bytes[pos] == op::CHUNK {
            check_plain_chunk(body).map_err(|reason| (pos, reason))?;
        }
        match end {
            Some(end) if end <= bytes.len() => pos = end,
            _ => break,
        }
    }
    Ok(())
}

/// The records of one chunk (its body, perhaps cut short), when it is uncompressed: each must
/// end inside its records field.
fn check_plain_chunk(body: &[u8]) -> Result<(), String> {
    let u32_at = |at: usize| {
        body.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    if u32_at(CHUNK_FIXED_BYTES) != Some(0) {
        return Ok(()); // Compressed, or too short to tell: the reader checks it.
    }
    let records_at = CHUNK_FIXED_BYTES + 4;
    let Some(records_len) = u64_at(body, records_at) else {
        return Ok(());
    };
    let records = body.get(records_at + 8..).unwrap_or_default();
    let mut at = 0u64;
    while at < records_len {
        let end = match u64_at(records, at as usize + 1) {
            _ if at.saturating_add(RECORD_HEAD_BYTES as u64) > records_len => None,
            Some(len) => (at + RECORD_HEAD_BYTES as u64).checked_add(len),
            None => return Ok(()), // Cut short: the reader reports it.
        };
        match end {
            Some(end) if end <= records_len => at = end,
            _ => {
                return Err(format!(
                    "the uncompressed chunk's record at byte {at} of its {records_len} bytes of \
                     records runs past them"
                ))
            }
        }
    }
    Ok(())
}

/// The little-endian `u64` at `at`, if the bytes hold it.
fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    let b = bytes.get(at..at.checked_add(8)?)?;
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

/// A walk over a record's fields, each checked against the bytes left.
struct Fields<'a> {
    record: &'a [u8],
    at: usize,
}

impl Fields<'_> {
    fn skip(&mut self, n: usize, field: &str) -> Result<(), String> {
        let left = self.record.len() - self.at;
        if n > left {
            return Err(format!(
                "{field} ({n} bytes) runs past the end of its record ({left} bytes left)"
            ));
        }
        self.at += n;
        Ok(())
    }

    /// A little-endian `u32` (a length), read.
    fn u32(&mut self, field: &str) -> Result<usize, String> {
        let b = self.record.get(self.at..self.at + 4);
        let n = b.map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        self.skip(4, &format!("{field} length"))?;
        Ok(n.unwrap_or_default() as usize)
    }

    /// A `u32` length, then that many bytes.
    fn prefixed(&mut self, field: &str) -> Result<(), String> {
        let n = self.u32(field)?;
        self.skip(n, field)
    }
}

/// An error and its sources, joined by ": ".
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let s_text = s.to_string();
        if !text.contains(&s_text) {
            text = format!("{text}: {s_text}");
        }
        source = s.source();
    }
    text
}

#[cfg(test)]
mod tests {
    //! MCAP files written with the `mcap` crate, read back.

    use super::*;
    use crate::io::cdr::{Endian, LaserScanMsg};
    use crate::io::test_support::multi_echo_cdr;
    use crate::io::test_support::recordings::{mcap_bytes, McapMessage};
    use crate::io::topics::{LASER_SCAN_TYPE, MULTI_ECHO_TYPE};
    use proptest::prelude::*;

    fn scan_msg(sec: i32, ranges: &[f32]) -> LaserScanMsg {
        LaserScanMsg {
            stamp_sec: sec,
            stamp_nanosec: 250_000_000,
            frame_id: "laser".into(),
            angle_min_rad: -1.0,
            angle_max_rad: -1.0 + 0.5 * (ranges.len() as f32 - 1.0),
            angle_increment_rad: 0.5,
            time_increment_s: 0.0,
            scan_time_s: 0.1,
            range_min_m: 0.1,
            range_max_m: 10.0,
            ranges_m: ranges.to_vec(),
            intensities: vec![],
        }
    }

    /// An MCAP of (topic, schema name, message) triples, chunks compressed as asked; message
    /// `i` is logged at `i + 1` s.
    fn mcap_file(
        messages: &[(&str, &str, Vec<u8>)],
        compression: Option<mcap::Compression>,
    ) -> Vec<u8> {
        let logged: Vec<McapMessage> = (messages.iter().enumerate())
            .map(|(i, (topic, ty, data))| (*topic, *ty, &data[..], 1_000_000_000 * (i as u64 + 1)))
            .collect();
        mcap_bytes(&logged, compression, None)
    }

    fn parse(bytes: &[u8], opts: &ReadOptions) -> Result<Vec<StampedScan>, IoError> {
        parse_mcap(bytes, Path::new("t.mcap"), opts)
    }

    #[test]
    fn chunks_of_every_compression_read_back() {
        let msgs = [
            scan_msg(5, &[1.0, 2.0, 30.0]),
            scan_msg(6, &[1.5, 0.05, 2.5]),
        ];
        for compression in [
            None,
            Some(mcap::Compression::Zstd),
            Some(mcap::Compression::Lz4),
        ] {
            let file = mcap_file(
                &[
                    ("/scan", LASER_SCAN_TYPE, msgs[0].to_cdr(Endian::Little)),
                    ("/odom", "nav_msgs/msg/Odometry", vec![0, 1, 0, 0]),
                    ("/scan", LASER_SCAN_TYPE, msgs[1].to_cdr(Endian::Big)),
                ],
                compression,
            );
            assert!(file.starts_with(MCAP_MAGIC));
            let got = parse(&file, &ReadOptions::default()).unwrap();
            assert_eq!(got.len(), 2, "{compression:?}");
            assert_eq!(got[0].stamp_s, Some(5.25));
            assert_eq!(got[0].scan.bearings_rad(), &[-1.0, -0.5, 0.0]);
            assert_eq!(got[0].scan.range(1), Some(2.0));
            assert_eq!(got[0].scan.range(2), None, "beyond range_max");
            assert_eq!(got[1].scan.range(1), None, "below range_min");
            let topics = mcap_topics(&file, Path::new("t.mcap")).unwrap();
            assert_eq!(topics.len(), 2);
            assert_eq!((topics[1].topic.as_str(), topics[1].messages), ("/scan", 2));
        }
    }

    #[test]
    fn multi_echo_and_zero_stamps() {
        // One beam of two echoes, one of none, one of one, stamped 0 s 0 ns.
        let b = multi_echo_cdr(Endian::Little, 0, 0);
        let file = mcap_file(&[("/echoes", MULTI_ECHO_TYPE, b)], None);
        let got = parse(&file, &ReadOptions::default()).unwrap();
        assert_eq!(
            got[0].stamp_s,
            Some(1.0),
            "the log time stands in for a zero stamp"
        );
        assert_eq!(got[0].scan.range(0), Some(1.0));
        assert_eq!(got[0].scan.range(1), None);
        assert_eq!(got[0].scan.range(2), Some(2.0));
    }

    #[test]
    fn bad_files_and_messages_say_where() {
        let good = scan_msg(1, &[1.0, 2.0]).to_cdr(Endian::Little);
        let file = mcap_file(&[("/scan", LASER_SCAN_TYPE, good.clone())], None);
        let e = parse(b"#ROSBAG V2.0\n", &ReadOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.mcap: byte 0: not an MCAP file: it does not start with the MCAP magic"
        );
        for cut in [0, 8, 20, file.len() / 2, file.len() - 1] {
            let e = parse(&file[..cut], &ReadOptions::default()).unwrap_err();
            assert!(matches!(e, IoError::Record { .. }), "cut {cut}: {e}");
        }
        let bad = mcap_file(&[("/scan", LASER_SCAN_TYPE, good[..30].to_vec())], None);
        let e = parse(&bad, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.mcap: byte "), "{e}");
        assert!(
            e.contains(": /scan message 0: byte 28 of the message: angle_max"),
            "{e}"
        );
        let mut nan = scan_msg(1, &[f32::NAN; 3]);
        let all_nan = mcap_file(&[("/scan", LASER_SCAN_TYPE, nan.to_cdr(Endian::Big))], None);
        let e = parse(&all_nan, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("none of the 1 messages of /scan has a valid range"),
            "{e}"
        );
        nan.angle_min_rad = f32::NAN;
        let file = mcap_file(&[("/scan", LASER_SCAN_TYPE, nan.to_cdr(Endian::Big))], None);
        let e = parse(&file, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/scan message 0: beam 0: bearing is not a finite"),
            "{e}"
        );
    }

    #[test]
    fn records_and_messages_unpack_within_the_file_s_budget() {
        let p = Path::new("t.mcap");
        let msg = scan_msg(1, &[1.0, 2.0, 3.0]).to_cdr(Endian::Little);
        let frame = zstd::encode_all(&msg[..], 1).unwrap();
        let messages = [
            ("/scan", LASER_SCAN_TYPE, frame.clone()),
            ("/scan", LASER_SCAN_TYPE, frame),
        ];
        let file = mcap_file(&messages, Some(mcap::Compression::Zstd));
        let unlimited = UnpackBudget::limited(file.len(), usize::MAX);
        let records = walk_within(&file, p, unlimited).unwrap().budget.used;
        // The records, those of the chunk unpacked, must fit.
        let budget = UnpackBudget::limited(file.len(), records - 1);
        let Err(e) = walk_within(&file, p, budget) else {
            panic!("the records passed");
        };
        let e = e.to_string();
        assert!(e.starts_with("t.mcap: byte "), "{e}");
        assert!(e.contains(": record (op 0x"), "{e}");
        assert!(e.contains("; is it a decompression bomb? (after "), "{e}");
        // Then the zstd-compressed messages: room for one and a half.
        let budget = UnpackBudget::limited(file.len(), records + msg.len() + msg.len() / 2);
        let walk = walk_within(&file, p, budget).unwrap();
        let e = topic_scans(&walk, "/scan", &ReadOptions::default(), p).unwrap_err();
        assert!(
            e.to_string().contains(
                ": /scan message 1: the zstd-compressed message unpacks to more than the"
            ),
            "{e}"
        );
        let budget = UnpackBudget::limited(file.len(), records + 2 * msg.len());
        let walk = walk_within(&file, p, budget).unwrap();
        let got = topic_scans(&walk, "/scan", &ReadOptions::default(), p).unwrap();
        assert_eq!(got.len(), 2);
    }

    /// A record of `opcode` holding `body`.
    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        [&[opcode][..], &(body.len() as u64).to_le_bytes(), body].concat()
    }

    /// Found by fuzzing (`fuzz/run`, target mcap): a header record of 6 bytes whose profile
    /// string claims 810 MB made the `mcap` crate reserve 810 MB before reading it (the input,
    /// minimised). Records other than schemas, channels and messages are now skipped unparsed,
    /// and those three have each length-prefixed field checked against their record first.
    #[test]
    fn a_field_longer_than_its_record_is_an_error_not_an_allocation() {
        // The magic; a header record (op 0x01) of 6 bytes: profile length 0x30504100, "\x94P".
        let header = [
            0x01, 6, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x41, 0x50, 0x30, 0x94, 0x50,
        ];
        let minimised = [MCAP_MAGIC, &header].concat();
        let e = parse(&minimised, &ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().starts_with("t.mcap: byte 23: "),
            "the header record is skipped, the file ends: {e}"
        );
        let schema = [
            &1u16.to_le_bytes()[..],
            &3_000_000_000u32.to_le_bytes(),
            b"ros2",
        ]
        .concat();
        let file = [MCAP_MAGIC, &record(0x03, &schema)].concat();
        let e = parse(&file, &ReadOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.mcap: byte 27: schema name (3000000000 bytes) runs past the end of its record (4 \
             bytes left) (after 0 messages)"
        );
        let channel = [
            &[1, 0, 0, 0][..],
            &5u32.to_le_bytes(),
            b"/scan",
            &3u32.to_le_bytes(),
            b"cdr",
            &12u32.to_le_bytes(),
            &4_000_000_000u32.to_le_bytes(),
        ]
        .concat();
        let file = [MCAP_MAGIC, &record(0x04, &channel)].concat();
        let e = parse(&file, &ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains(
                "channel metadata key (4000000000 bytes) runs past the end of its record"
            ),
            "{e}"
        );
    }

    /// Found by fuzzing (`fuzz/run`, target mcap; the input minimised): an uncompressed chunk
    /// whose 8 bytes of records hold a record of 10 made the `mcap` crate's reader subtract past
    /// zero (a panic with overflow checks). Such a chunk is now an error naming its offset.
    #[test]
    fn a_record_running_past_its_uncompressed_chunk_is_an_error() {
        let minimised: [u8; 67] = [
            0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x06, 0xdc, 0x02, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0xca, 0x9a, 0x3b, 0x00, 0x00, 0x00, 0x00, 0x00, 0x28, 0x6b,
            0xee, 0x00, 0x00, 0x00, 0x00, 0xb4, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xb1,
            0x1a, 0x14, 0x0d, 0x00, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
            0x00, 0x0d, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x30,
        ];
        let e = parse(&minimised, &ReadOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.mcap: byte 8: the uncompressed chunk's record at byte 0 of its 8 bytes of records \
             runs past them"
        );
        // The same in a whole file, and a record's header cut by the end of the records.
        let chunk = |records: &[u8], records_len: u64| {
            let body = [
                &[0u8; 28][..],
                &0u32.to_le_bytes(),
                &records_len.to_le_bytes(),
                records,
            ];
            record(0x06, &body.concat())
        };
        let inner = record(0x0d, b"x");
        for (records, len) in [(&inner[..], 8), (&inner[..5], 5)] {
            let file = [MCAP_MAGIC, &chunk(records, len), MCAP_MAGIC].concat();
            let e = parse(&file, &ReadOptions::default())
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("t.mcap: byte 8: the uncompressed chunk's record at byte 0"),
                "{e}"
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn never_panics_on_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = parse(&bytes, &ReadOptions::default());
            let _ = parse(&[MCAP_MAGIC, &bytes[..]].concat(), &ReadOptions::default());
        }

        #[test]
        fn never_panics_on_flipped_bytes(
            flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 1..4),
            which in 0usize..3,
        ) {
            let compression = [None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)];
            let msg = scan_msg(1, &[1.0, 2.0, 3.0]).to_cdr(Endian::Little);
            let mut bytes = mcap_file(&[("/scan", LASER_SCAN_TYPE, msg)], compression[which]);
            for (i, x) in flips {
                let i = i.index(bytes.len());
                bytes[i] ^= x;
            }
            let _ = parse(&bytes, &ReadOptions::default());
        }
    }
}
