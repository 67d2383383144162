//! CDR, the serialisation of ROS 2 messages: `sensor_msgs/msg/LaserScan` decoded and encoded,
//! `sensor_msgs/msg/MultiEchoLaserScan` decoded (first echo of each beam).
//!
//! A serialised message is a 4-byte encapsulation header, the representation identifier
//! `00 00` (CDR, big-endian) or `00 01` (CDR, little-endian) and two option bytes, followed by
//! the fields in declaration order (OMG CDR as ROS 2's middlewares write it, XCDR version 1).
//! Each primitive is aligned to its own size, counted from the end of the encapsulation header.
//! A string is a `uint32` length that counts its terminating NUL, then its bytes; a sequence is
//! a `uint32` count, then its elements.
//!
//! `sensor_msgs/msg/LaserScan`:
//! ```text
//! std_msgs/Header header     builtin_interfaces/Time stamp (int32 sec, uint32 nanosec),
//!                            string frame_id
//! float32 angle_min, angle_max, angle_increment [rad], time_increment, scan_time [s],
//!         range_min, range_max [m]
//! float32[] ranges [m], intensities
//! ```
//! `MultiEchoLaserScan` is the same with `LaserEcho[] ranges` and `LaserEcho[] intensities`,
//! each `LaserEcho` a `float32[] echoes`; [`LaserScanMsg::decode_multi_echo`] keeps each beam's
//! first echo (NaN for a beam with none).
//!
//! Only plain CDR is read: other representations (parameter lists, XCDR2) are an error naming
//! the identifier. Bytes after the last field (padding) are ignored. Every count is checked
//! against the bytes left before anything is allocated; no input panics.

use std::fmt;

/// Bytes of the encapsulation header.
const ENCAPSULATION_BYTES: usize = 4;

/// Byte order of a CDR message: the second byte of its encapsulation header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    /// Representation `00 00`: CDR, big-endian.
    Big,
    /// Representation `00 01`: CDR, little-endian (what x86 and ARM machines write).
    Little,
}

/// A `sensor_msgs/msg/LaserScan`, every field as serialised.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserScanMsg {
    /// `header.stamp.sec` \[s\].
    pub stamp_sec: i32,
    /// `header.stamp.nanosec` \[ns\].
    pub stamp_nanosec: u32,
    /// `header.frame_id`, without its terminating NUL.
    pub frame_id: String,
    /// Bearing of the first beam \[rad\].
    pub angle_min_rad: f32,
    /// Bearing of the last beam \[rad\].
    pub angle_max_rad: f32,
    /// Bearing step between beams \[rad\]; may be negative.
    pub angle_increment_rad: f32,
    /// Time between beams \[s\].
    pub time_increment_s: f32,
    /// Time between scans \[s\].
    pub scan_time_s: f32,
    /// Shortest valid range \[m\].
    pub range_min_m: f32,
    /// Longest valid range \[m\].
    pub range_max_m: f32,
    /// Ranges \[m\], one per beam; out-of-limits values mean no return.
    pub ranges_m: Vec<f32>,
    /// Intensities (device units), one per beam or none.
    pub intensities: Vec<f32>,
}

/// Why bytes are not a CDR message of the expected type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("byte {offset} of the message: {reason}")]
pub struct CdrError {
    /// Offset in the serialised message, encapsulation header included \[bytes\].
    pub offset: usize,
    /// What is wrong, naming the field.
    pub reason: String,
}

impl LaserScanMsg {
    /// The header stamp \[s\]: `sec + nanosec·10⁻⁹`.
    pub fn stamp_s(&self) -> f64 {
        f64::from(self.stamp_sec) + f64::from(self.stamp_nanosec) * 1e-9
    }

    /// Decodes a CDR-serialised `sensor_msgs/msg/LaserScan`.
    pub fn decode(bytes: &[u8]) -> Result<LaserScanMsg, CdrError> {
        let mut r = Reader::new(bytes)?;
        let mut msg = r.scan_head()?;
        msg.ranges_m = r.f32_seq("ranges")?;
        msg.intensities = r.f32_seq("intensities")?;
        Ok(msg)
    }

    /// Decodes a CDR-serialised `sensor_msgs/msg/MultiEchoLaserScan`, keeping the first echo of
    /// each beam's ranges and intensities (NaN where a beam has none).
    pub fn decode_multi_echo(bytes: &[u8]) -> Result<LaserScanMsg, CdrError> {
        let mut r = Reader::new(bytes)?;
        let mut msg = r.scan_head()?;
        msg.ranges_m = r.first_echoes("ranges")?;
        msg.intensities = r.first_echoes("intensities")?;
        Ok(msg)
    }

    /// The message serialised as CDR in byte order `endian`, as [`decode`](Self::decode) reads
    /// it (option bytes zero, no trailing padding).
    pub fn to_cdr(&self, endian: Endian) -> Vec<u8> {
        let mut w = Writer {
            out: vec![0, u8::from(endian == Endian::Little), 0, 0],
            endian,
        };
        w.u32(self.stamp_sec as u32);
        w.u32(self.stamp_nanosec);
        w.u32(self.frame_id.len() as u32 + 1);
        w.out.extend_from_slice(self.frame_id.as_bytes());
        w.out.push(0);
        for v in [
            self.angle_min_rad,
            self.angle_max_rad,
            self.angle_increment_rad,
            self.time_increment_s,
            self.scan_time_s,
            self.range_min_m,
            self.range_max_m,
        ] {
            w.f32(v);
        }
        for seq in [&self.ranges_m, &self.intensities] {
            w.u32(seq.len() as u32);
            seq.iter().for_each(|&v| w.f32(v));
        }
        w.out
    }
}

/// Appends aligned primitives.
struct Writer {
    out: Vec<u8>,
    endian: Endian,
}

impl Writer {
    fn u32(&mut self, v: u32) {
        while (self.out.len() - ENCAPSULATION_BYTES) % 4 != 0 {
            self.out.push(0);
        }
        let b = match self.endian {
            Endian::Big => v.to_be_bytes(),
            Endian::Little => v.to_le_bytes(),
        };
        self.out.extend_from_slice(&b);
    }

    fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }
}

/// Aligned reads after the encapsulation header, each failing with the field that ran out.
struct Reader<'a> {
    /// The whole message, header included.
    buf: &'a [u8],
    /// Position in `buf`.
    pos: usize,
    endian: Endian,
}

impl<'a> Reader<'a> {
    /// A reader past the encapsulation header, which must name plain CDR.
    fn new(buf: &'a [u8]) -> Result<Reader<'a>, CdrError> {
        let fail = |reason: String| CdrError { offset: 0, reason };
        let Some(head) = buf.get(..ENCAPSULATION_BYTES) else {
            return Err(fail(format!(
                "{} bytes, shorter than the 4-byte encapsulation header: truncated",
                buf.len()
            )));
        };
        let endian = match (head[0], head[1]) {
            (0, 0) => Endian::Big,
            (0, 1) => Endian::Little,
            (a, b) => {
                return Err(fail(format!(
                    "representation {a:02x} {b:02x} is not plain CDR (00 00 or 00 01)"
                )))
            }
        };
        Ok(Reader {
            buf,
            pos: ENCAPSULATION_BYTES,
            endian,
        })
    }

    fn fail(&self, reason: String) -> CdrError {
        CdrError {
            offset: self.pos,
            reason,
        }
    }

    fn left(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// Skips the padding before a primitive of `size` bytes.
    fn align(&mut self, size: usize, what: &str) -> Result<(), CdrError> {
        let pad = (size - (self.pos - ENCAPSULATION_BYTES) % size) % size;
        self.take(pad, what).map(|_| ())
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        if n > self.left() {
            return Err(self.fail(format!(
                "{what} ({n} bytes) runs past the end ({} bytes left): truncated or corrupt",
                self.left()
            )));
        }
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn u32(&mut self, what: &str) -> Result<u32, CdrError> {
        self.align(4, what)?;
        let b = self.take(4, what)?;
        let b = [b[0], b[1], b[2], b[3]];
        Ok(match self.endian {
            Endian::Big => u32::from_be_bytes(b),
            Endian::Little => u32::from_le_bytes(b),
        })
    }

    fn f32(&mut self, what: &str) -> Result<f32, CdrError> {
        self.u32(what).map(f32::from_bits)
    }

    /// A sequence count, checked against the bytes left at `min_bytes` an element.
    fn count(&mut self, what: &str, min_bytes: usize) -> Result<usize, CdrError> {
        let at = self.pos;
        let n = self.u32(&format!("{what} length"))? as usize;
        if n.saturating_mul(min_bytes) > self.left() {
            return Err(CdrError {
                offset: at,
                reason: format!(
                    "{what} holds {n} elements, more than the {} bytes left can: truncated or \
                     corrupt",
                    self.left()
                ),
            });
        }
        Ok(n)
    }

    fn f32_seq(&mut self, what: &str) -> Result<Vec<f32>, CdrError> {
        let n = self.count(what, 4)?;
        (0..n).map(|_| self.f32(what)).collect()
    }

    /// One `LaserEcho[]`: the first echo of each element.
    fn first_echoes(&mut self, what: &str) -> Result<Vec<f32>, CdrError> {
        let n = self.count(what, 4)?;
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let echoes = format!("{what}[{i}].echoes");
            let k = self.count(&echoes, 4)?;
            out.push(if k > 0 { self.f32(&echoes)? } else { f32::NAN });
            self.take((k.saturating_sub(1)) * 4, &echoes)?;
        }
        Ok(out)
    }

    fn string(&mut self, what: &str) -> Result<String, CdrError> {
        let n = self.count(what, 1)?;
        let bytes = self.take(n, what)?;
        // The length counts the NUL; a writer that leaves it out is tolerated.
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        Ok(String::from_utf8_lossy(text).into_owned())
    }

    /// Header and the seven `float32` fields, sequences left empty.
    fn scan_head(&mut self) -> Result<LaserScanMsg, CdrError> {
        let stamp_sec = self.u32("header.stamp.sec")? as i32;
        let stamp_nanosec = self.u32("header.stamp.nanosec")?;
        let frame_id = self.string("header.frame_id")?;
        let mut f = |what| self.f32(what);
        Ok(LaserScanMsg {
            stamp_sec,
            stamp_nanosec,
            frame_id,
            angle_min_rad: f("angle_min")?,
            angle_max_rad: f("angle_max")?,
            angle_increment_rad: f("angle_increment")?,
            time_increment_s: f("time_increment")?,
            scan_time_s: f("scan_time")?,
            range_min_m: f("range_min")?,
            range_max_m: f("range_max")?,
            ranges_m: Vec::new(),
            intensities: Vec::new(),
        })
    }
}

impl fmt::Display for Endian {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Endian::Big => "big-endian",
            Endian::Little => "little-endian",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_support::multi_echo_cdr;
    use proptest::prelude::*;

    fn msg() -> LaserScanMsg {
        LaserScanMsg {
            stamp_sec: -2,
            stamp_nanosec: 999_999_999,
            frame_id: "laser".into(),
            angle_min_rad: -1.5,
            angle_max_rad: 1.5,
            angle_increment_rad: 1.0,
            time_increment_s: 1e-4,
            scan_time_s: 0.1,
            range_min_m: 0.02,
            range_max_m: 5.6,
            ranges_m: vec![1.0, f32::NAN, 5.6, f32::INFINITY],
            intensities: vec![7.0],
        }
    }

    /// Equal bit for bit (NaN included).
    fn assert_same(a: &LaserScanMsg, b: &LaserScanMsg) {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.ranges_m), bits(&b.ranges_m));
        let strip = |m: &LaserScanMsg| LaserScanMsg {
            ranges_m: vec![],
            ..m.clone()
        };
        assert_eq!(strip(a), strip(b));
    }

    #[test]
    fn hand_encoded_little_endian_bytes_decode() {
        // Header, stamp 1 s 2 ns, frame "ab" (length 3 with its NUL, then one byte of padding).
        let mut b = vec![
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0, 0,
        ];
        for v in [-1.0f32, 1.0, 0.5, 0.0, 0.1, 0.1, 10.0] {
            b.extend(v.to_le_bytes());
        }
        b.extend([2, 0, 0, 0]);
        b.extend(1.5f32.to_le_bytes());
        b.extend(2.5f32.to_le_bytes());
        b.extend([0, 0, 0, 0]);
        let m = LaserScanMsg::decode(&b).unwrap();
        assert_eq!((m.stamp_sec, m.stamp_nanosec), (1, 2));
        assert_eq!(m.frame_id, "ab");
        assert_eq!(m.angle_min_rad, -1.0);
        assert_eq!(m.range_max_m, 10.0);
        assert_eq!(m.ranges_m, [1.5, 2.5]);
        assert!(m.intensities.is_empty());
        assert_eq!(
            m.to_cdr(Endian::Little),
            b,
            "the encoder writes the same bytes"
        );
    }

    #[test]
    fn both_byte_orders_round_trip_exactly() {
        for endian in [Endian::Little, Endian::Big] {
            let bytes = msg().to_cdr(endian);
            assert_eq!(bytes[1], u8::from(endian == Endian::Little));
            let back = LaserScanMsg::decode(&bytes).unwrap();
            assert_same(&back, &msg());
            assert_eq!(back.stamp_s(), -2.0 + 0.999_999_999);
        }
        // Big-endian puts the most significant byte first: sec = -2 is ff ff ff fe.
        assert_eq!(&msg().to_cdr(Endian::Big)[4..8], &[0xff, 0xff, 0xff, 0xfe]);
    }

    #[test]
    fn multi_echo_keeps_the_first_echo() {
        // ranges: [[1, 9], [], [2]]; intensities: [].
        let b = multi_echo_cdr(Endian::Big, 10, 20);
        let m = LaserScanMsg::decode_multi_echo(&b).unwrap();
        assert_eq!(m.frame_id, "");
        assert_eq!(m.ranges_m[0], 1.0);
        assert!(m.ranges_m[1].is_nan());
        assert_eq!(m.ranges_m[2], 2.0);
        assert_eq!(m.stamp_s(), 10.0 + 20e-9);
    }

    #[test]
    fn bad_messages_name_the_field_and_offset() {
        let e = LaserScanMsg::decode(&[0, 1]).unwrap_err();
        assert_eq!(e.offset, 0);
        let e = LaserScanMsg::decode(&[0, 3, 0, 0]).unwrap_err();
        assert!(e.reason.contains("00 03 is not plain CDR"), "{e}");
        let bytes = msg().to_cdr(Endian::Little);
        let e = LaserScanMsg::decode(&bytes[..bytes.len() - 2]).unwrap_err();
        assert!(
            e.reason
                .starts_with("intensities holds 1 elements, more than the 2 bytes"),
            "{e}"
        );
        let e = LaserScanMsg::decode(&bytes[..30]).unwrap_err();
        assert_eq!(e.to_string(), "byte 28 of the message: angle_max (4 bytes) runs past the end (2 bytes left): truncated or corrupt");
        // A count of 2³² − 1 ranges is refused before anything is allocated.
        let mut huge = bytes.clone();
        let at = 4 + 8 + 4 + 8 + 7 * 4;
        huge[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = LaserScanMsg::decode(&huge).unwrap_err();
        assert_eq!(e.offset, at);
        assert!(
            e.reason.starts_with("ranges holds 4294967295 elements"),
            "{e}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        #[test]
        fn never_panics_on_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            let _ = LaserScanMsg::decode(&bytes);
            let _ = LaserScanMsg::decode_multi_echo(&bytes);
            for endian in [[0u8, 0, 0, 0], [0, 1, 0, 0]] {
                let b = [&endian[..], &bytes].concat();
                let _ = LaserScanMsg::decode(&b);
                let _ = LaserScanMsg::decode_multi_echo(&b);
            }
        }
    }
}
