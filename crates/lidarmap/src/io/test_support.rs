//! What the io unit tests share: the compressors the readers unpack (for packed fixtures and
//! decompression bombs), a hand-written CDR multi-echo message, the ROS 2 recordings that the
//! integration tests write too ([`recordings`]), and the ROS 1 bag writer that the fuzz seeds
//! use too ([`ros1_bag`]).

pub(crate) mod recordings;
pub(crate) mod ros1_bag;

use super::cdr::Endian;
use std::io::Write;

/// A compression the readers unpack: whole files (gzip, zstd), ROS bag chunks (bz2, lz4),
/// rosbag2 messages (zstd).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Packer {
    Gzip,
    Zstd,
    Bz2,
    Lz4,
}

/// Bytes handed to a compressor at a time when packing zeros \[bytes\].
const ZEROS_BLOCK_BYTES: usize = 1 << 20;

/// `bytes` packed by `packer`, at its fastest level.
pub(crate) fn pack(packer: Packer, bytes: &[u8]) -> Vec<u8> {
    pack_with(packer, |w| w.write_all(bytes))
}

/// `n` zero bytes packed by `packer`, handed over a block at a time so that a bomb (200 MB of
/// zeros pack to a few hundred KB at most) never stands whole in memory.
pub(crate) fn packed_zeros(packer: Packer, n: usize) -> Vec<u8> {
    let block = vec![0; ZEROS_BLOCK_BYTES.min(n)];
    pack_with(packer, |w| {
        let mut left = n;
        while left > 0 {
            let k = left.min(block.len());
            w.write_all(&block[..k])?;
            left -= k;
        }
        Ok(())
    })
}

/// What `write` writes, packed by `packer`.
fn pack_with(packer: Packer, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Vec<u8> {
    match packer {
        Packer::Gzip => {
            let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
            write(&mut e).unwrap();
            e.finish().unwrap()
        }
        Packer::Zstd => {
            let mut e = zstd::stream::write::Encoder::new(Vec::new(), 1).unwrap();
            write(&mut e).unwrap();
            e.finish().unwrap()
        }
        Packer::Bz2 => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            write(&mut e).unwrap();
            e.finish().unwrap()
        }
        Packer::Lz4 => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            write(&mut e).unwrap();
            e.finish().unwrap()
        }
    }
}

/// A `sensor_msgs/msg/MultiEchoLaserScan` in CDR, written by hand in `endian` byte order:
/// stamp `sec` s `nanosec` ns, frame `""` (its length 1, a NUL, padding), beams from −1 rad by
/// 1 rad, `range_min` 0.1 m, `range_max` 10 m, three beams of echoes `[1, 9]`, `[]` and `[2]` m,
/// no intensities.
pub(crate) fn multi_echo_cdr(endian: Endian, sec: u32, nanosec: u32) -> Vec<u8> {
    let (mut b, big) = match endian {
        Endian::Little => (vec![0, 1, 0, 0], false),
        Endian::Big => (vec![0, 0, 0, 0], true),
    };
    let u = |b: &mut Vec<u8>, v: u32| {
        b.extend(if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    for v in [sec, nanosec, 1, 0] {
        u(&mut b, v);
    }
    for v in [-1.0f32, 0.0, 1.0, 0.0, 0.1, 0.1, 10.0] {
        u(&mut b, v.to_bits());
    }
    u(&mut b, 3);
    for echoes in [&[1.0f32, 9.0][..], &[], &[2.0]] {
        u(&mut b, echoes.len() as u32);
        echoes.iter().for_each(|e| u(&mut b, e.to_bits()));
    }
    u(&mut b, 0);
    b
}
