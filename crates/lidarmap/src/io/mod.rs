//! Scan file formats: read scans from a file whatever its format, write our CSV.
//!
//! [`read_scans`] reads a file, recognises its format by content ([`ScanFormat::detect`]: gzip and
//! zstd are unpacked first, then a ROS bag's magic line, the MCAP or SQLite magic, a `rostopic echo -p`
//! header, CARMEN record names, our CSV header or URG-04LX log lines are looked for) and falls
//! back to the extension. It returns the scans that [`ReadOptions::selection`] picks, each with
//! its stamp: all of them, one by index, or those of a time window. [`read_scan`] makes one [`Scan`] of them: the one
//! picked, or the per-beam median ([`fuse_median`]) of several. Without a selection a CARMEN log
//! gives its first scan and every other format all its scans ([`ScanFormat::default_selection`]).
//!
//! Recordings: ROS 1 bags ([`parse_rosbag`]), ROS 2 MCAP files ([`parse_mcap`]) and rosbag2
//! `.db3` files ([`parse_db3`]) with CDR messages ([`LaserScanMsg`]), rosbag2 folders of one or
//! more such files, plain or zstd-compressed ([`open_rosbag2`]), `rostopic echo -p` CSV
//! ([`parse_rostopic_csv`]), BreezySLAM URG-04LX logs ([`parse_urg_log`]);
//! [`ReadOptions::topic`] picks a bag's topic and [`list_topics`] lists them.
//!
//! Every error names the file and, where there is one, the line: `{path}:{line}: {reason}`.
//! No input makes the readers panic.
//!
//! Decompression bombs: a packed piece (a gzip or zstd file, a ROS bag chunk, a zstd-compressed
//! message) may unpack to at most 16× its packed size or 64 MiB, whichever is more, and all the
//! pieces of one file together (an MCAP file's records among them) to 16× the file's size or
//! 64 MiB. More is an error naming the file and the limit; declared sizes are checked before
//! anything is allocated for them, and unpacking stops one byte past the limit. Real recordings
//! pack 3–5× (the CARMEN logs of the evaluation data gzip 2.9–5.2×: noisy ranges printed as
//! text), while a few kilobytes of gzip or zstd can unpack to gigabytes; the 64 MiB floor lets a
//! small file hold a large, well-packed scan.

mod atomic;
mod carmen;
mod cdr;
mod csv;
mod db3;
mod mcap;
pub mod occupancy;
pub mod pcd;
pub mod ply;
pub mod ros;
mod rosbag;
mod rosbag2;
mod rosbag2_metadata;
mod rostopic_csv;
#[cfg(test)]
pub(crate) mod test_support;
mod topics;
mod urg_log;

pub use atomic::{write_atomic, write_atomic_with};
pub use carmen::{parse_carmen, read_carmen, CarmenScan, FLASER_DEFAULT_MAX_RANGE_M};
pub use cdr::{CdrError, Endian, LaserScanMsg};
pub use csv::{parse_csv, to_csv_string, write_csv, write_csv_scans, CSV_DEFAULT_MAX_RANGE_M};
pub use db3::{parse_db3, SQLITE_MAGIC};
pub use mcap::{parse_mcap, MCAP_MAGIC};
pub use rosbag::{parse_rosbag, ROSBAG_MAGIC};
pub use rosbag2::{open_rosbag2, Rosbag2, Rosbag2Compression, METADATA_FILE};
pub use rostopic_csv::parse_rostopic_csv;
pub use topics::{list_topics, TopicInfo};
pub use urg_log::{parse_urg_log, URG04LX_BEAMS, URG04LX_FOV_DEG, URG04LX_MAX_RANGE_M};

use crate::scan::{fuse_median, FusionError, Scan, ScanError};
use std::io::Read;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The two bytes every gzip stream starts with (RFC 1952 §2.3.1).
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// The four bytes every zstd frame starts with, 0xFD2FB528 little-endian (RFC 8878 §3.1.1).
pub(crate) const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// How much of a file [`ScanFormat::detect`] looks at \[bytes\].
const SNIFF_BYTES: usize = 64 * 1024;

/// Packed data may unpack to at most this many times its size …
const UNPACK_LIMIT_PER_PACKED_BYTE: usize = 16;
/// … or to this many bytes, whichever is more \[bytes\].
const UNPACK_LIMIT_MIN_BYTES: usize = 64 << 20;

/// How much memory an unpacking starts with at least \[bytes\]; it doubles from there as needed.
const UNPACK_START_BYTES: usize = 64 * 1024;

/// The most that `packed_len` bytes may unpack to \[bytes\]: max(16 × `packed_len`, 64 MiB), for
/// a compressed file, chunk or message, and for all that a ROS bag or an MCAP file unpacks (see
/// the module docs and [`UnpackBudget`]).
pub(crate) fn unpack_limit(packed_len: usize) -> usize {
    packed_len
        .saturating_mul(UNPACK_LIMIT_PER_PACKED_BYTE)
        .max(UNPACK_LIMIT_MIN_BYTES)
}

/// What the packed pieces of one file (its chunks, records, messages; or the file itself when
/// it is a gzip or zstd stream) may still unpack to: each piece at most [`unpack_limit`] of its
/// own packed size, all of them together [`unpack_limit`] of the file's. One budget a file, so
/// that many small bombs fail as one large one does.
#[derive(Debug, Clone, Copy)]
pub(crate) struct UnpackBudget {
    /// The file's length \[bytes\].
    file_len: usize,
    /// The most the whole file may unpack to \[bytes\].
    limit: usize,
    /// What it has unpacked to so far \[bytes\].
    used: usize,
}

impl UnpackBudget {
    /// The budget of a file of `file_len` bytes: [`unpack_limit`]`(file_len)`.
    pub(crate) fn of_file(file_len: usize) -> Self {
        Self::limited(file_len, unpack_limit(file_len))
    }

    /// A budget of `limit` bytes for a file of `file_len` (tests lower the limit).
    pub(crate) fn limited(file_len: usize, limit: usize) -> Self {
        Self {
            file_len,
            limit,
            used: 0,
        }
    }

    /// The most a piece of `packed_len` bytes (`None`: the piece's own limit does not apply)
    /// may unpack to now \[bytes\].
    fn room(&self, packed_len: Option<usize>) -> usize {
        let left = self.limit.saturating_sub(self.used);
        packed_len.map_or(left, |n| unpack_limit(n).min(left))
    }

    /// Takes the `n` bytes that `what`, packed in `packed_len` bytes, unpacks (or says it
    /// unpacks) to; more than there is room for is an error, and nothing is taken.
    pub(crate) fn take(
        &mut self,
        n: usize,
        packed_len: Option<usize>,
        what: &str,
    ) -> Result<(), String> {
        let room = self.room(packed_len);
        if n > room {
            return Err(format!(
                "{what} unpacks to {n} bytes, more than {}",
                self.over(room, packed_len)
            ));
        }
        self.used += n;
        Ok(())
    }

    /// Unpacks `reader`, the decompressor of the `packed_len` bytes of `what`, within the room
    /// there is (reading at most one byte more), and takes what it gave.
    pub(crate) fn unpack(
        &mut self,
        reader: impl Read,
        packed_len: usize,
        what: &str,
    ) -> Result<Vec<u8>, String> {
        let room = self.room(Some(packed_len));
        match unpack_within(reader, room, packed_len) {
            Ok(Some(plain)) => {
                self.used += plain.len();
                Ok(plain)
            }
            Ok(None) => Err(format!(
                "{what} unpacks to more than {}",
                self.over(room, Some(packed_len))
            )),
            Err(e) => Err(format!("{what} does not unpack: {e}")),
        }
    }

    /// `"its limit of {room} bytes, 16× its … bytes or 64 MiB, whichever is more; is it a
    /// decompression bomb?"` or the same of the file's limit: which limit `room` is. The rule
    /// is named only where the limit is [`unpack_limit`]'s (tests lower it).
    fn over(&self, room: usize, packed_len: Option<usize>) -> String {
        let rule = |limit: usize, whose: &str, len: usize| {
            if limit == unpack_limit(len) {
                format!(
                    ", {UNPACK_LIMIT_PER_PACKED_BYTE}× {whose} {len} bytes or {} MiB, whichever \
                     is more",
                    UNPACK_LIMIT_MIN_BYTES >> 20
                )
            } else {
                String::new()
            }
        };
        let (limit, file_len, used) = (self.limit, self.file_len, self.used);
        let which = match packed_len {
            Some(n) if room == unpack_limit(n) => {
                format!("its limit of {room} bytes{}", rule(room, "its", n))
            }
            _ if used == 0 => format!(
                "the file's limit of {limit} bytes{}",
                rule(limit, "its", file_len)
            ),
            _ => format!(
                "the {room} bytes left ({used} bytes unpacked before) of the file's limit of \
                 {limit} bytes{}",
                rule(limit, "its", file_len)
            ),
        };
        format!("{which}; is it a decompression bomb?")
    }
}

/// Unpacks `reader` (a decompressor) to its end, or to one byte past `limit`: `None` when it
/// gives more than `limit` bytes. Memory is reserved as the data comes, doubling from
/// `start_bytes` (at least 64 KiB), and never beyond `limit + 1` bytes.
pub(crate) fn unpack_within(
    mut reader: impl Read,
    limit: usize,
    start_bytes: usize,
) -> std::io::Result<Option<Vec<u8>>> {
    let most = limit.saturating_add(1);
    let mut plain = Vec::new();
    loop {
        let grow = plain.len().max(start_bytes).max(UNPACK_START_BYTES);
        let room = grow.min(most - plain.len());
        if room == 0 {
            break;
        }
        plain
            .try_reserve_exact(room)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::OutOfMemory, e))?;
        // Room for exactly `room` bytes: read_to_end fills it without growing it.
        let n = (&mut reader).take(room as u64).read_to_end(&mut plain)?;
        if n < room {
            break;
        }
    }
    Ok((plain.len() <= limit).then_some(plain))
}

/// Why a scan file could not be read.
#[derive(Debug, Error)]
pub enum IoError {
    /// The file could not be read, written or decompressed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system or the decompressor said.
        source: std::io::Error,
    },
    /// A line or record is malformed.
    #[error("{}:{line}: {reason}", .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line in the (decompressed) text.
        line: usize,
        /// What is wrong, naming the field.
        reason: String,
    },
    /// A set of beams that is not a valid scan.
    #[error("{}{}: {source}", .path.display(), line_suffix(.line))]
    Scan {
        /// The file.
        path: PathBuf,
        /// 1-based line of the record or of the scan's first beam, where there is one.
        line: Option<usize>,
        /// Why the beams are not a scan.
        source: ScanError,
    },
    /// The scans of a file could not be fused into one.
    #[error("{}: {source}", .path.display())]
    Fusion {
        /// The file.
        path: PathBuf,
        /// Why fusion failed.
        source: FusionError,
    },
    /// The file holds no scan.
    #[error("{}: no scans in the file", .path.display())]
    NoScans {
        /// The file.
        path: PathBuf,
    },
    /// The requested scan does not exist.
    #[error("{}: scan index {index} is out of range: the file has {count} scans", .path.display())]
    IndexOutOfRange {
        /// The file.
        path: PathBuf,
        /// The requested index (0-based).
        index: usize,
        /// How many scans the file holds.
        count: usize,
    },
    /// A record of a binary file (a ROS bag, an MCAP file) is malformed or cut short.
    #[error("{}: byte {offset}: {reason}", .path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// Byte offset in the file of the record, or of the compressed chunk holding it; for an
        /// MCAP file, how far it had been read (see [`parse_mcap`]).
        offset: u64,
        /// What is wrong, naming the record or field.
        reason: String,
    },
    /// A database (a rosbag2 `.db3`) is malformed, or a row of it is.
    #[error("{}: {place}: {reason}", .path.display())]
    Database {
        /// The file.
        path: PathBuf,
        /// Where: the table, or the message and its row.
        place: String,
        /// What is wrong.
        reason: String,
    },
    /// The topic asked for is not a laser scan topic of the bag, or none was asked for and the
    /// bag has no laser scan topic or several.
    #[error("{}: {reason}", .path.display())]
    Topic {
        /// The file.
        path: PathBuf,
        /// What is wrong, listing the laser scan topics.
        reason: String,
        /// The bag's `sensor_msgs/LaserScan` and `sensor_msgs/MultiEchoLaserScan` topics.
        laser_topics: Vec<String>,
    },
    /// The scan selection cannot be served (a bad or empty time window, or no stamps).
    #[error("{}: {reason}", .path.display())]
    Selection {
        /// The file.
        path: PathBuf,
        /// Why, with the file's scan count and time span where they help.
        reason: String,
    },
    /// Neither content nor extension tell the format.
    #[error(
        "{}: unknown scan format (no ROS bag, MCAP or SQLite magic, rostopic header, CARMEN \
         records, CSV header with angle_deg or angle_rad, or URG-04LX log lines, and no \
         .csv/.log/.clf/.bag/.mcap/.db3/.dat extension)",
        .path.display()
    )]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}

/// `":{line}"`, or nothing without a line.
fn line_suffix(line: &Option<usize>) -> String {
    line.map(|l| format!(":{l}")).unwrap_or_default()
}

/// Options of [`read_scans`], [`read_scan`] and the format readers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    /// Which scan of a multi-scan file (0-based): the same as
    /// `select: Some(ScanSelect::Index(i))`, which wins when both are set.
    pub index: Option<usize>,
    /// Longest range accepted as a return \[m\]; overrides the file's directive, the messages'
    /// `range_max` or the format's default. Smaller: more far beams become "no return".
    pub max_range_m: Option<f64>,
    /// Shortest range accepted as a return \[m\] (never below 2 cm); overrides the file's
    /// directive, the messages' `range_min` or the format's default.
    pub min_range_m: Option<f64>,
    /// The ROS bag topic to read; without it, the bag's only laser scan topic. Other formats
    /// ignore it.
    pub topic: Option<String>,
    /// Which scans to read; takes precedence over `index`. Neither set: the format's default
    /// ([`ScanFormat::default_selection`]).
    pub select: Option<ScanSelect>,
}

impl ReadOptions {
    /// The selection asked for: `select`, else `index` as [`ScanSelect::Index`], else `None`
    /// (the format's default).
    pub fn selection(&self) -> Option<ScanSelect> {
        self.select.or(self.index.map(ScanSelect::Index))
    }
}

/// Which scans of a multi-scan file to read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScanSelect {
    /// Every scan; [`read_scan`] fuses them by the per-beam median.
    All,
    /// One scan (0-based, in file order).
    Index(usize),
    /// The scans stamped within `[start_s, end_s]` after the file's earliest stamp, ends
    /// included; [`read_scan`] fuses them. Needs a format with stamps (not our CSV).
    Window {
        /// Start of the window, after the earliest stamp \[s\].
        start_s: f64,
        /// End of the window, after the earliest stamp \[s\].
        end_s: f64,
    },
}

/// A scan and when it was taken.
#[derive(Debug, Clone, PartialEq)]
pub struct StampedScan {
    /// The beams.
    pub scan: Scan,
    /// When the scan was taken \[s\]: a CARMEN record's timestamp, a ROS message's header
    /// stamp (Unix time), a URG log line's time; `None` for our CSV, whose `stamp` column only
    /// groups beams into scans.
    pub stamp_s: Option<f64>,
}

/// A scan file format [`read_scan`] understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanFormat {
    /// Our CSV: a header row, one beam a row (see [`parse_csv`]).
    Csv,
    /// A CARMEN log, text or gzip (see [`parse_carmen`]).
    Carmen,
    /// A ROS 1 bag, format 2.0 (see [`parse_rosbag`]).
    RosBag,
    /// An MCAP file of CDR messages, as ROS 2 records (see [`parse_mcap`]).
    Mcap,
    /// A rosbag2 sqlite3 database of CDR messages (see [`parse_db3`]).
    Db3,
    /// A `rostopic echo -p` CSV of laser scans (see [`parse_rostopic_csv`]).
    RostopicCsv,
    /// A BreezySLAM URG-04LX text log (see [`parse_urg_log`]).
    UrgLog,
}

impl ScanFormat {
    /// The format of a file from its bytes (gzip and zstd are unpacked first), else from its
    /// extension (`.csv`; `.log`, `.clf`; `.bag`; `.mcap`; `.db3`; `.dat` for a URG log; a
    /// trailing `.gz`, `.zstd` or `.zst` is ignored).
    /// `None` when neither tells. A URG log is told by content only when its first lines (up
    /// to three) all hold 707 numbers.
    pub fn detect(path: &Path, bytes: &[u8]) -> Option<ScanFormat> {
        let mut head = Vec::new();
        let (head, whole) = if let Some((_, unpack)) = unpacker(bytes) {
            // A truncated or corrupt stream still gives the bytes decoded so far.
            let _ = unpack.take(SNIFF_BYTES as u64).read_to_end(&mut head);
            let whole = head.len() < SNIFF_BYTES;
            (&head[..], whole)
        } else {
            (
                bytes.get(..SNIFF_BYTES).unwrap_or(bytes),
                bytes.len() <= SNIFF_BYTES,
            )
        };
        if head.starts_with(ROSBAG_MAGIC) {
            return Some(ScanFormat::RosBag);
        }
        if head.starts_with(MCAP_MAGIC) {
            return Some(ScanFormat::Mcap);
        }
        if head.starts_with(SQLITE_MAGIC) {
            return Some(ScanFormat::Db3);
        }
        sniff(&String::from_utf8_lossy(head), whole).or_else(|| from_extension(path))
    }

    /// What [`read_scans`] returns when the options select nothing: a CARMEN log's first scan
    /// (its robot moves), every scan of the other formats.
    pub fn default_selection(self) -> ScanSelect {
        match self {
            ScanFormat::Carmen => ScanSelect::Index(0),
            _ => ScanSelect::All,
        }
    }
}

/// The format from text: a rostopic header, a CSV header naming an angle column, CARMEN record
/// names, or URG log lines (`whole`: `text` is the entire file).
fn sniff(text: &str, whole: bool) -> Option<ScanFormat> {
    let mut content = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    let first = content.next()?.trim_start_matches('\u{feff}');
    if rostopic_csv::is_rostopic_header(first) {
        return Some(ScanFormat::RostopicCsv);
    }
    if first
        .split(',')
        .any(|f| matches!(f.trim(), "angle_deg" | "angle_rad"))
    {
        return Some(ScanFormat::Csv);
    }
    let carmen = std::iter::once(first).chain(content).take(1000).any(|l| {
        l.split_ascii_whitespace()
            .next()
            .is_some_and(carmen::is_record_name)
    });
    if carmen {
        return Some(ScanFormat::Carmen);
    }
    urg_log::looks_like_urg_log(text, whole).then_some(ScanFormat::UrgLog)
}

/// The format from the file name, ignoring a trailing `.gz`, `.zstd` or `.zst`.
fn from_extension(path: &Path) -> Option<ScanFormat> {
    let name = path.file_name()?.to_str()?.to_ascii_lowercase();
    let name = [".gz", ".zstd", ".zst"]
        .iter()
        .find_map(|suffix| name.strip_suffix(suffix))
        .unwrap_or(&name);
    match name.rsplit_once('.')?.1 {
        "csv" => Some(ScanFormat::Csv),
        "log" | "clf" | "carmen" => Some(ScanFormat::Carmen),
        "bag" => Some(ScanFormat::RosBag),
        "mcap" => Some(ScanFormat::Mcap),
        "db3" => Some(ScanFormat::Db3),
        "dat" => Some(ScanFormat::UrgLog),
        _ => None,
    }
}

/// Reads the scans of a file of any known format that `opts` selects, in file order, each with
/// its stamp (see the module docs). Never empty: no scan selected is an error. A rosbag2
/// folder (`metadata.yaml` beside its `.mcap` or `.db3` files) reads as one recording, its
/// files in order ([`open_rosbag2`]).
pub fn read_scans(path: &Path, opts: &ReadOptions) -> Result<Vec<StampedScan>, IoError> {
    if let Some(bag) = open_rosbag2(path)? {
        let scans = rosbag2::read_bag(&bag, opts)?;
        return select(scans, opts.selection().unwrap_or(ScanSelect::All), path);
    }
    let bytes = read_bytes(path)?;
    let format = ScanFormat::detect(path, &bytes).ok_or_else(|| IoError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let text = |bytes| text_from_bytes(bytes, path);
    let scans = match format {
        ScanFormat::RosBag => parse_rosbag(&bytes, path, opts)?,
        ScanFormat::Mcap => parse_mcap(&bytes, path, opts)?,
        ScanFormat::Db3 => parse_db3(&bytes, path, opts)?,
        ScanFormat::RostopicCsv => parse_rostopic_csv(&text(bytes)?, path, opts)?,
        ScanFormat::UrgLog => parse_urg_log(&text(bytes)?, path, opts)?,
        ScanFormat::Carmen => parse_carmen(&text(bytes)?, path, opts)?
            .into_iter()
            .map(|c| StampedScan {
                scan: c.scan,
                stamp_s: Some(c.timestamp),
            })
            .collect(),
        ScanFormat::Csv => parse_csv(&text(bytes)?, path, opts)?
            .into_iter()
            .map(|scan| StampedScan {
                scan,
                stamp_s: None,
            })
            .collect(),
    };
    let selection = opts.selection().unwrap_or(format.default_selection());
    select(scans, selection, path)
}

/// Reads one scan from a file of any known format: the scan `opts` selects, or the per-beam
/// median of the scans it selects (see the module docs).
pub fn read_scan(path: &Path, opts: &ReadOptions) -> Result<Scan, IoError> {
    let mut scans: Vec<Scan> = read_scans(path, opts)?
        .into_iter()
        .map(|s| s.scan)
        .collect();
    if scans.len() == 1 {
        return Ok(scans.remove(0));
    }
    fuse_median(&scans)
        .map(|(scan, _report)| scan)
        .map_err(|source| IoError::Fusion {
            path: path.to_path_buf(),
            source,
        })
}

/// The scans `selection` picks from a file's scans; never empty.
fn select(
    scans: Vec<StampedScan>,
    selection: ScanSelect,
    path: &Path,
) -> Result<Vec<StampedScan>, IoError> {
    match selection {
        ScanSelect::All if scans.is_empty() => Err(no_scans(path)),
        ScanSelect::All => Ok(scans),
        ScanSelect::Index(index) => Ok(vec![pick(scans, index, path)?]),
        ScanSelect::Window { start_s, end_s } => window(scans, start_s, end_s, path),
    }
}

/// The scans stamped within `[start_s, end_s]` after the earliest stamp; never empty.
fn window(
    scans: Vec<StampedScan>,
    start_s: f64,
    end_s: f64,
    path: &Path,
) -> Result<Vec<StampedScan>, IoError> {
    let fail = |reason: String| IoError::Selection {
        path: path.to_path_buf(),
        reason,
    };
    if !(start_s.is_finite() && end_s.is_finite() && start_s <= end_s) {
        return Err(fail(format!(
            "the time window [{start_s}, {end_s}] s is not two finite times with start ≤ end"
        )));
    }
    if scans.is_empty() {
        return Err(no_scans(path));
    }
    let Some(stamps) = scans
        .iter()
        .map(|s| s.stamp_s)
        .collect::<Option<Vec<f64>>>()
    else {
        return Err(fail(
            "a time window needs stamps, and this format keeps none".into(),
        ));
    };
    let first = stamps.iter().copied().fold(f64::INFINITY, f64::min);
    let span_s = stamps.iter().copied().fold(f64::NEG_INFINITY, f64::max) - first;
    let count = scans.len();
    let picked: Vec<StampedScan> = scans
        .into_iter()
        .zip(stamps)
        .filter(|(_, t)| (start_s..=end_s).contains(&(t - first)))
        .map(|(s, _)| s)
        .collect();
    if picked.is_empty() {
        return Err(fail(format!(
            "no scan is stamped within [{start_s}, {end_s}] s of the first: the {count} scans \
             span {span_s:.3} s"
        )));
    }
    Ok(picked)
}

/// Scan `index` of `scans`, or why not.
fn pick<T>(scans: Vec<T>, index: usize, path: &Path) -> Result<T, IoError> {
    let count = scans.len();
    if count == 0 {
        return Err(no_scans(path));
    }
    scans
        .into_iter()
        .nth(index)
        .ok_or_else(|| IoError::IndexOutOfRange {
            path: path.to_path_buf(),
            index,
            count,
        })
}

fn no_scans(path: &Path) -> IoError {
    IoError::NoScans {
        path: path.to_path_buf(),
    }
}

/// The text of a file, gunzipped when it starts with the gzip magic bytes.
pub(crate) fn read_text(path: &Path) -> Result<String, IoError> {
    text_from_bytes(read_bytes(path)?, path)
}

/// The bytes of a file, unpacked when it starts with the gzip or the zstd magic bytes; one that
/// unpacks to more than [`unpack_limit`] of its size is an error.
fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    let bytes = std::fs::read(path).map_err(|source| IoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let budget = UnpackBudget::of_file(bytes.len());
    unpack_file(bytes, path, budget)
}

/// The bytes of the file at `path`, unpacked within `budget` when they start with the gzip or
/// the zstd magic, else as they are.
fn unpack_file(bytes: Vec<u8>, path: &Path, mut budget: UnpackBudget) -> Result<Vec<u8>, IoError> {
    let Some((name, unpack)) = unpacker(&bytes) else {
        return Ok(bytes);
    };
    let what = format!("the {name}-compressed file");
    budget
        .unpack(unpack, bytes.len(), &what)
        .map_err(|reason| IoError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, reason),
        })
}

/// The compression's name and a reader of the unpacked bytes when `bytes` start with the gzip
/// or the zstd magic.
fn unpacker(bytes: &[u8]) -> Option<(&'static str, Box<dyn Read + '_>)> {
    if bytes.starts_with(&GZIP_MAGIC) {
        return Some(("gzip", Box::new(flate2::read::MultiGzDecoder::new(bytes))));
    }
    if bytes.starts_with(&ZSTD_MAGIC) {
        // Creating a decoder fails only when zstd cannot allocate its context.
        return zstd::stream::read::Decoder::with_buffer(bytes)
            .ok()
            .map(|d| ("zstd", Box::new(d) as Box<dyn Read + '_>));
    }
    None
}

/// A file's bytes as text; invalid UTF-8 is an error naming the line.
fn text_from_bytes(bytes: Vec<u8>, path: &Path) -> Result<String, IoError> {
    String::from_utf8(bytes).map_err(|e| {
        let bytes = e.as_bytes();
        let valid = bytes.get(..e.utf8_error().valid_up_to()).unwrap_or(bytes);
        IoError::Parse {
            path: path.to_path_buf(),
            line: 1 + valid.iter().filter(|&&b| b == b'\n').count(),
            reason: "the text is not valid UTF-8".into(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::test_support::{pack, packed_zeros, Packer};
    use super::*;
    use proptest::prelude::*;

    fn temp_file(name: &str, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("lidarmap-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        write_atomic(&path, bytes).unwrap();
        path
    }

    fn gzip(bytes: &[u8]) -> Vec<u8> {
        pack(Packer::Gzip, bytes)
    }

    const FLASER_3: &str = "FLASER 3 1 2 3 0.5 0.25 0.1 0 0 0 7.5 host 7.5\n";

    #[test]
    fn detect_by_content_then_extension() {
        let csv = b"# comment\n\nangle_deg,range_m\n0,1\n";
        let txt = Path::new("a.txt");
        assert_eq!(ScanFormat::detect(txt, csv), Some(ScanFormat::Csv));
        assert_eq!(
            ScanFormat::detect(txt, FLASER_3.as_bytes()),
            Some(ScanFormat::Carmen)
        );
        let gz = gzip(FLASER_3.as_bytes());
        assert_eq!(ScanFormat::detect(txt, &gz), Some(ScanFormat::Carmen));
        // Content wins over a misleading extension.
        assert_eq!(
            ScanFormat::detect(Path::new("a.csv"), &gz),
            Some(ScanFormat::Carmen)
        );
        assert_eq!(
            ScanFormat::detect(Path::new("x.log.gz"), b""),
            Some(ScanFormat::Carmen)
        );
        assert_eq!(
            ScanFormat::detect(Path::new("x.CSV"), b"1,2"),
            Some(ScanFormat::Csv)
        );
        assert_eq!(ScanFormat::detect(txt, b"1,2\n"), None);
    }

    #[test]
    fn read_scan_fuses_csv_stamps_by_median() {
        let text = "stamp,angle_deg,range_m\n\
                    1,0,2.0\n1,1,3.0\n1,2,\n\
                    2,0,2.0\n2,1,1.0\n2,2,\n\
                    3,0,2.2\n3,1,3.0\n3,2,5.0\n";
        let path = temp_file("stamps.txt", text.as_bytes());
        let fused = read_scan(&path, &ReadOptions::default()).unwrap();
        assert_eq!(fused.range(0), Some(2.0));
        assert_eq!(fused.range(1), Some(3.0));
        assert_eq!(fused.range(2), None);
        let opts = ReadOptions {
            index: Some(1),
            ..Default::default()
        };
        assert_eq!(read_scan(&path, &opts).unwrap().range(1), Some(1.0));
        let opts = ReadOptions {
            index: Some(3),
            ..Default::default()
        };
        let e = read_scan(&path, &opts).unwrap_err();
        assert!(
            matches!(
                e,
                IoError::IndexOutOfRange {
                    index: 3,
                    count: 3,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn read_scan_picks_a_carmen_record_from_gzip() {
        let text = format!("{FLASER_3}{}", FLASER_3.replace("1 2 3", "4 5 6"));
        let path = temp_file("two.dat", &gzip(text.as_bytes()));
        let opts = ReadOptions {
            index: Some(1),
            ..Default::default()
        };
        assert_eq!(read_scan(&path, &opts).unwrap().range(0), Some(4.0));
        assert_eq!(
            read_scan(&path, &ReadOptions::default()).unwrap().range(0),
            Some(1.0)
        );
    }

    #[test]
    fn errors_name_the_file() {
        let missing = Path::new("/nonexistent/lidarmap/x.csv");
        let e = read_scan(missing, &ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().starts_with("/nonexistent/lidarmap/x.csv: "),
            "{e}"
        );
        let path = temp_file("empty.csv", b"# nothing\n");
        let e = read_scan(&path, &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::NoScans { .. }), "{e}");
        let path = temp_file("bad-utf8.csv", b"angle_deg,range_m\n0,1\n1,\xff\n");
        let e = read_scan(&path, &ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("bad-utf8.csv:3: the text is not valid UTF-8"),
            "{e}"
        );
        let path = temp_file("what.bin", b"1 2 3\n");
        let e = read_scan(&path, &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::UnknownFormat { .. }), "{e}");
    }

    #[test]
    fn detect_recordings_by_content_then_extension() {
        let txt = Path::new("a.txt");
        let bag = [ROSBAG_MAGIC, b"\x04\x00\x00\x00"].concat();
        assert_eq!(ScanFormat::detect(txt, &bag), Some(ScanFormat::RosBag));
        assert_eq!(
            ScanFormat::detect(txt, &gzip(&bag)),
            Some(ScanFormat::RosBag)
        );
        let rostopic = b"%time,field.header.seq,field.angle_min,field.ranges0,field.ranges1\n";
        assert_eq!(
            ScanFormat::detect(Path::new("a.csv"), rostopic),
            Some(ScanFormat::RostopicCsv)
        );
        let urg = format!("{}\n", vec!["0"; 707].join(" "));
        assert_eq!(
            ScanFormat::detect(txt, urg.as_bytes()),
            Some(ScanFormat::UrgLog)
        );
        let short = format!("{}\n", vec!["0"; 706].join(" "));
        assert_eq!(ScanFormat::detect(txt, short.as_bytes()), None);
        assert_eq!(
            ScanFormat::detect(Path::new("b.dat"), short.as_bytes()),
            Some(ScanFormat::UrgLog)
        );
        assert_eq!(
            ScanFormat::detect(Path::new("b.bag"), b""),
            Some(ScanFormat::RosBag)
        );
    }

    #[test]
    fn selection_precedence_and_windows() {
        let opts = ReadOptions {
            index: Some(2),
            ..Default::default()
        };
        assert_eq!(opts.selection(), Some(ScanSelect::Index(2)));
        let opts = ReadOptions {
            select: Some(ScanSelect::All),
            ..opts
        };
        assert_eq!(opts.selection(), Some(ScanSelect::All));
        assert_eq!(ReadOptions::default().selection(), None);
        let stamped = |stamps: &[f64]| -> Vec<StampedScan> {
            let scan = Scan::uniform(0.0, 0.1, vec![1.0; 3], 0.1, 10.0).unwrap();
            stamps
                .iter()
                .map(|&t| StampedScan {
                    scan: scan.clone(),
                    stamp_s: Some(t),
                })
                .collect()
        };
        let p = Path::new("w.bag");
        let window = |start_s, end_s| ScanSelect::Window { start_s, end_s };
        let picked = select(stamped(&[10.5, 10.0, 11.0, 12.5]), window(0.5, 1.0), p).unwrap();
        let stamps: Vec<_> = picked.iter().map(|s| s.stamp_s.unwrap()).collect();
        assert_eq!(
            stamps,
            [10.5, 11.0],
            "relative to the earliest stamp, ends included"
        );
        let e = select(stamped(&[1.0, 2.0]), window(5.0, 6.0), p).unwrap_err();
        assert_eq!(
            e.to_string(),
            "w.bag: no scan is stamped within [5, 6] s of the first: the 2 scans span 1.000 s"
        );
        let e = select(stamped(&[1.0]), window(2.0, 1.0), p).unwrap_err();
        assert!(matches!(e, IoError::Selection { .. }), "{e}");
        let mut unstamped = stamped(&[1.0]);
        unstamped[0].stamp_s = None;
        let e = select(unstamped, window(0.0, 1.0), p).unwrap_err();
        assert!(e.to_string().ends_with("this format keeps none"), "{e}");
        let e = select(Vec::new(), ScanSelect::All, p).unwrap_err();
        assert!(matches!(e, IoError::NoScans { .. }), "{e}");
    }

    #[test]
    fn unpack_limit_is_16_times_the_packed_size_and_at_least_64_mib() {
        const MIB: usize = 1 << 20;
        assert_eq!(unpack_limit(0), 64 * MIB);
        assert_eq!(unpack_limit(4 * MIB), 64 * MIB);
        assert_eq!(unpack_limit(5 * MIB), 80 * MIB);
        assert_eq!(unpack_limit(usize::MAX), usize::MAX);
    }

    #[test]
    fn unpacking_stops_one_byte_past_the_limit_and_holds_no_more() {
        let n = 300_000;
        let plain = unpack_within(std::io::repeat(7).take(n as u64), n, 0).unwrap();
        let plain = plain.expect("exactly the limit reads");
        assert_eq!(plain.len(), n);
        assert!(plain.iter().all(|&b| b == 7));
        assert!(plain.capacity() <= n + 1, "{}", plain.capacity());
        assert_eq!(unpack_within(std::io::repeat(7), n, 0).unwrap(), None);
        assert_eq!(unpack_within(&b""[..], 0, 0).unwrap(), Some(Vec::new()));
    }

    #[test]
    fn the_budget_names_the_limit_it_applies() {
        const MIB: usize = 1 << 20;
        // A piece's own limit: 16× its packed size, at least 64 MiB.
        let mut budget = UnpackBudget::of_file(1 << 30);
        let e = budget.take(64 * MIB + 1, Some(1000), "x").unwrap_err();
        assert_eq!(
            e,
            "x unpacks to 67108865 bytes, more than its limit of 67108864 bytes, 16× its 1000 \
             bytes or 64 MiB, whichever is more; is it a decompression bomb?"
        );
        // The file's, of all its pieces together.
        let mut budget = UnpackBudget::of_file(1000);
        budget.take(60 * MIB, Some(4 * MIB), "x").unwrap();
        let e = budget.take(5 * MIB, Some(1000), "y").unwrap_err();
        assert_eq!(
            e,
            "y unpacks to 5242880 bytes, more than the 4194304 bytes left (62914560 bytes \
             unpacked before) of the file's limit of 67108864 bytes, 16× its 1000 bytes or 64 \
             MiB, whichever is more; is it a decompression bomb?"
        );
        budget.take(4 * MIB, None, "z").unwrap();
        assert!(budget.take(1, None, "z").is_err(), "nothing is left");
    }

    #[test]
    fn a_gzip_or_zstd_bomb_is_an_error_naming_the_file_and_the_limit() {
        let limit = 1_000_000;
        for (packer, name) in [(Packer::Gzip, "gzip"), (Packer::Zstd, "zstd")] {
            let bomb = packed_zeros(packer, 20 * limit);
            assert!(16 * bomb.len() < 20 * limit, "{name}: {} bytes", bomb.len());
            let path = Path::new("bomb.csv.gz");
            let budget = UnpackBudget::limited(bomb.len(), limit);
            let e = unpack_file(bomb, path, budget).unwrap_err();
            assert_eq!(
                e.to_string(),
                format!(
                    "bomb.csv.gz: the {name}-compressed file unpacks to more than the file's \
                     limit of 1000000 bytes; is it a decompression bomb?"
                )
            );
            // A file that unpacks to just the limit reads.
            let text = "angle_deg,range_m\n".to_string() + &"0,1.5\n".repeat(limit / 6);
            let plain = text.as_bytes()[..limit].to_vec();
            let packed = pack(packer, &plain);
            let budget = UnpackBudget::limited(packed.len(), limit);
            assert_eq!(unpack_file(packed.clone(), path, budget).unwrap(), plain);
            let budget = UnpackBudget::limited(packed.len(), limit - 1);
            assert!(unpack_file(packed, path, budget).is_err(), "{name}");
        }
    }

    /// A real bomb at the real limit: 200 MB of zeros, zstd-compressed to a few KB, fail after
    /// 64 MiB (16× the file's size is less) with the rule named.
    #[test]
    fn a_200_mb_zstd_bomb_fails_at_64_mib() {
        let bomb = packed_zeros(Packer::Zstd, 200_000_000);
        let path = temp_file("bomb.csv", &bomb);
        let e = read_scans(&path, &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::Io { .. }), "{e}");
        assert_eq!(
            e.to_string(),
            format!(
                "{}: the zstd-compressed file unpacks to more than its limit of 67108864 bytes, \
                 16× its {} bytes or 64 MiB, whichever is more; is it a decompression bomb?",
                path.display(),
                bomb.len()
            )
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn detect_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = ScanFormat::detect(Path::new("x"), &bytes);
            let mut gz = GZIP_MAGIC.to_vec();
            gz.extend_from_slice(&bytes);
            let _ = ScanFormat::detect(Path::new("x.gz"), &gz);
        }
    }
}
