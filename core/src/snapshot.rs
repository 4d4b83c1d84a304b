//! Checkpoints: a framed, checksummed byte image of the controller's whole
//! state (phase, V, T, Ω, the cloud Γ and the map Λ), written into a buffer
//! the caller owns and read back without a heap.
//!
//! A snapshot is a 16-byte header followed by a payload:
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `GGSN` |
//! | 4..6 | format version, little-endian ([`VERSION`]) |
//! | 6..8 | reserved, zero |
//! | 8..12 | payload length, little-endian |
//! | 12..16 | CRC-32 (IEEE 802.3, the zlib/PNG polynomial) of the payload |
//!
//! The payload is a sequence of sections, each written by its owner
//! (controller, backend, firmware) with a [`Writer`] — postcard-encoded serde
//! values and raw little-endian blocks — and read back in the same order with
//! a [`Reader`]. The header is checked before any of the payload is believed:
//! a truncated, corrupted or foreign image is refused with a
//! [`SnapshotError`], never half-applied by this module. The buffer needed is
//! bounded by the capacities of the storage being saved (see the owners'
//! `snapshot_bound` functions), so a device can reserve it once.

use serde::{Deserialize, Serialize};

/// The first four bytes of every snapshot.
pub const MAGIC: [u8; 4] = *b"GGSN";

/// The format version this build writes and reads. 2 since 2026-12-24: the
/// controller's `Config` gained `hold_verdict`, so a version-1 image is
/// refused rather than misread.
pub const VERSION: u16 = 2;

/// Length of the header.
pub const HEADER_LEN: usize = 16;

/// Why a snapshot could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SnapshotError {
    /// The output buffer is too small for the snapshot.
    BufferTooSmall,
    /// The input ends before the header or the payload does.
    Truncated,
    /// The input does not start with [`MAGIC`].
    BadMagic,
    /// The snapshot was written by another format version.
    BadVersion(u16),
    /// The payload's CRC-32 does not match the header: the bytes are
    /// corrupted.
    Checksum,
    /// A value in the payload does not decode, or a section is malformed.
    Malformed,
    /// The snapshot does not fit this controller: other capacities, another
    /// configuration of the map or cloud, or another scene.
    Mismatch,
    /// The backend cannot save or restore its state.
    Unsupported,
    /// There are bytes left after the last section.
    TrailingBytes,
}

impl core::fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SnapshotError::BufferTooSmall => f.write_str("snapshot buffer too small"),
            SnapshotError::Truncated => f.write_str("snapshot truncated"),
            SnapshotError::BadMagic => f.write_str("not a gazegrasp snapshot (bad magic)"),
            SnapshotError::BadVersion(v) => {
                write!(f, "snapshot format version {v}, this build reads {VERSION}")
            }
            SnapshotError::Checksum => f.write_str("snapshot checksum mismatch (corrupted)"),
            SnapshotError::Malformed => f.write_str("snapshot payload malformed"),
            SnapshotError::Mismatch => {
                f.write_str("snapshot does not fit this controller (capacities, scene or setup)")
            }
            SnapshotError::Unsupported => f.write_str("backend cannot be checkpointed"),
            SnapshotError::TrailingBytes => f.write_str("snapshot has trailing bytes"),
        }
    }
}

impl core::error::Error for SnapshotError {}

/// CRC-32 (IEEE, reflected, polynomial 0xEDB88320), the checksum of zlib and
/// PNG, over `data` continuing from `crc` (start with 0).
pub fn crc32(crc: u32, data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut c = !crc;
    for &b in data {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// Writes a snapshot into a caller's buffer: sections in order, then
/// [`Writer::finish`] seals the header.
pub struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    /// A writer over `buf`; fails when `buf` cannot even hold the header.
    pub fn new(buf: &'a mut [u8]) -> Result<Self, SnapshotError> {
        if buf.len() < HEADER_LEN {
            return Err(SnapshotError::BufferTooSmall);
        }
        Ok(Writer {
            buf,
            pos: HEADER_LEN,
        })
    }

    /// Bytes written so far, header included.
    pub fn len(&self) -> usize {
        self.pos
    }

    /// True when no payload has been written.
    pub fn is_empty(&self) -> bool {
        self.pos == HEADER_LEN
    }

    /// Appends a postcard-encoded value.
    pub fn put<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), SnapshotError> {
        let rest = self
            .buf
            .get_mut(self.pos..)
            .ok_or(SnapshotError::BufferTooSmall)?;
        let used = postcard::to_slice(value, rest)
            .map_err(|e| match e {
                postcard::Error::SerializeBufferFull => SnapshotError::BufferTooSmall,
                _ => SnapshotError::Malformed,
            })?
            .len();
        self.pos += used;
        Ok(())
    }

    /// Appends raw bytes.
    pub fn put_bytes(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let end = self
            .pos
            .checked_add(bytes.len())
            .ok_or(SnapshotError::BufferTooSmall)?;
        let dst = self
            .buf
            .get_mut(self.pos..end)
            .ok_or(SnapshotError::BufferTooSmall)?;
        dst.copy_from_slice(bytes);
        self.pos = end;
        Ok(())
    }

    /// Appends a `u32`, little-endian, fixed width.
    pub fn put_u32(&mut self, v: u32) -> Result<(), SnapshotError> {
        self.put_bytes(&v.to_le_bytes())
    }

    /// Appends a length (a `usize` that must fit `u32`).
    pub fn put_len(&mut self, n: usize) -> Result<(), SnapshotError> {
        let v = u32::try_from(n).map_err(|_| SnapshotError::Malformed)?;
        self.put_u32(v)
    }

    /// Seals the header; returns the snapshot's length in bytes.
    pub fn finish(self) -> Result<usize, SnapshotError> {
        let payload_len =
            u32::try_from(self.pos - HEADER_LEN).map_err(|_| SnapshotError::BufferTooSmall)?;
        let (head, payload) = self.buf.split_at_mut(HEADER_LEN);
        let crc = crc32(0, &payload[..payload_len as usize]);
        head[0..4].copy_from_slice(&MAGIC);
        head[4..6].copy_from_slice(&VERSION.to_le_bytes());
        head[6..8].copy_from_slice(&[0, 0]);
        head[8..12].copy_from_slice(&payload_len.to_le_bytes());
        head[12..16].copy_from_slice(&crc.to_le_bytes());
        Ok(self.pos)
    }
}

/// Reads a snapshot's sections back in the order they were written.
pub struct Reader<'a> {
    payload: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the header (magic, version, length, checksum) of `bytes`.
    /// Bytes after the payload are refused.
    pub fn open(bytes: &'a [u8]) -> Result<Self, SnapshotError> {
        let head = bytes.get(..HEADER_LEN).ok_or(SnapshotError::Truncated)?;
        if head[0..4] != MAGIC {
            return Err(SnapshotError::BadMagic);
        }
        let version = u16::from_le_bytes([head[4], head[5]]);
        if version != VERSION {
            return Err(SnapshotError::BadVersion(version));
        }
        if head[6..8] != [0, 0] {
            return Err(SnapshotError::Malformed);
        }
        let len = u32::from_le_bytes([head[8], head[9], head[10], head[11]]) as usize;
        let crc = u32::from_le_bytes([head[12], head[13], head[14], head[15]]);
        let end = HEADER_LEN
            .checked_add(len)
            .ok_or(SnapshotError::Truncated)?;
        let payload = bytes.get(HEADER_LEN..end).ok_or(SnapshotError::Truncated)?;
        if bytes.len() > end {
            return Err(SnapshotError::TrailingBytes);
        }
        if crc32(0, payload) != crc {
            return Err(SnapshotError::Checksum);
        }
        Ok(Reader { payload, pos: 0 })
    }

    /// Bytes of payload not yet read.
    pub fn remaining(&self) -> usize {
        self.payload.len() - self.pos
    }

    /// Reads a postcard-encoded value.
    pub fn take<T: Deserialize<'a>>(&mut self) -> Result<T, SnapshotError> {
        let rest = &self.payload[self.pos..];
        let (v, tail) = postcard::take_from_bytes(rest).map_err(|_| SnapshotError::Malformed)?;
        self.pos = self.payload.len() - tail.len();
        Ok(v)
    }

    /// Reads `n` raw bytes.
    pub fn take_bytes(&mut self, n: usize) -> Result<&'a [u8], SnapshotError> {
        let end = self.pos.checked_add(n).ok_or(SnapshotError::Malformed)?;
        let b = self
            .payload
            .get(self.pos..end)
            .ok_or(SnapshotError::Malformed)?;
        self.pos = end;
        Ok(b)
    }

    /// Reads a fixed-width little-endian `u32`.
    pub fn take_u32(&mut self) -> Result<u32, SnapshotError> {
        let b = self.take_bytes(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// Reads a length written by [`Writer::put_len`], refusing one above
    /// `max` (the reader's capacity) as a [`SnapshotError::Mismatch`].
    pub fn take_len(&mut self, max: usize) -> Result<usize, SnapshotError> {
        let n = self.take_u32()? as usize;
        if n > max {
            return Err(SnapshotError::Mismatch);
        }
        Ok(n)
    }

    /// Checks that every byte of the payload was read.
    pub fn finish(self) -> Result<(), SnapshotError> {
        if self.pos == self.payload.len() {
            Ok(())
        } else {
            Err(SnapshotError::TrailingBytes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_matches_the_published_check_value() {
        // The CRC-32/ISO-HDLC check value of "123456789".
        assert_eq!(crc32(0, b"123456789"), 0xCBF4_3926);
        // Incremental equals one shot.
        assert_eq!(crc32(crc32(0, b"1234"), b"56789"), 0xCBF4_3926);
        assert_eq!(crc32(0, b""), 0);
    }

    fn sample(buf: &mut [u8]) -> usize {
        let mut w = Writer::new(buf).unwrap();
        w.put(&(7u8, -3i32, 1.5f32)).unwrap();
        w.put_bytes(&[1, 2, 3]).unwrap();
        w.put_len(42).unwrap();
        w.put(&Some(9u64)).unwrap();
        w.finish().unwrap()
    }

    #[test]
    fn round_trip_reads_sections_in_order() {
        let mut buf = [0u8; 64];
        let n = sample(&mut buf);
        let mut r = Reader::open(&buf[..n]).unwrap();
        assert_eq!(r.take::<(u8, i32, f32)>().unwrap(), (7, -3, 1.5));
        assert_eq!(r.take_bytes(3).unwrap(), &[1, 2, 3]);
        assert_eq!(r.take_len(42).unwrap(), 42);
        assert_eq!(r.take::<Option<u64>>().unwrap(), Some(9));
        assert_eq!(r.remaining(), 0);
        r.finish().unwrap();
    }

    #[test]
    fn a_length_above_the_capacity_is_a_mismatch() {
        let mut buf = [0u8; 64];
        let n = sample(&mut buf);
        let mut r = Reader::open(&buf[..n]).unwrap();
        r.take::<(u8, i32, f32)>().unwrap();
        r.take_bytes(3).unwrap();
        assert_eq!(r.take_len(41), Err(SnapshotError::Mismatch));
    }

    #[test]
    fn refuses_damaged_images() {
        let mut buf = [0u8; 64];
        let n = sample(&mut buf);
        let good = buf;
        // Every truncation is refused.
        for cut in 0..n {
            assert!(Reader::open(&good[..cut]).is_err(), "cut at {cut}");
        }
        // Every single-bit flip is refused (header or payload).
        for i in 0..n {
            for bit in 0..8 {
                let mut b = good;
                b[i] ^= 1 << bit;
                assert!(Reader::open(&b[..n]).is_err(), "flip {i}:{bit}");
            }
        }
        let mut b = good;
        b[0] = b'X';
        assert_eq!(Reader::open(&b[..n]).err(), Some(SnapshotError::BadMagic));
        let mut b = good;
        b[4] = 9;
        assert_eq!(
            Reader::open(&b[..n]).err(),
            Some(SnapshotError::BadVersion(9))
        );
        let mut b = good;
        b[HEADER_LEN] ^= 0x40;
        assert_eq!(Reader::open(&b[..n]).err(), Some(SnapshotError::Checksum));
        assert_eq!(
            Reader::open(&good[..n + 1]).err(),
            Some(SnapshotError::TrailingBytes)
        );
    }

    #[test]
    fn reading_past_a_section_is_malformed_not_a_panic() {
        let mut buf = [0u8; 64];
        let n = sample(&mut buf);
        let mut r = Reader::open(&buf[..n]).unwrap();
        assert_eq!(r.take_bytes(1000).err(), Some(SnapshotError::Malformed));
        let mut r = Reader::open(&buf[..n]).unwrap();
        r.take::<(u8, i32, f32)>().unwrap();
        r.take_bytes(3).unwrap();
        r.take_len(100).unwrap();
        r.take::<Option<u64>>().unwrap();
        assert_eq!(r.take::<u8>().err(), Some(SnapshotError::Malformed));
        // A reader that stops early is refused at finish.
        let mut r = Reader::open(&buf[..n]).unwrap();
        r.take::<(u8, i32, f32)>().unwrap();
        assert_eq!(r.finish().err(), Some(SnapshotError::TrailingBytes));
    }

    #[test]
    fn a_small_buffer_is_a_typed_error() {
        let mut tiny = [0u8; 8];
        assert!(matches!(
            Writer::new(&mut tiny),
            Err(SnapshotError::BufferTooSmall)
        ));
        let mut small = [0u8; HEADER_LEN + 2];
        let mut w = Writer::new(&mut small).unwrap();
        assert_eq!(w.put_bytes(&[0; 3]), Err(SnapshotError::BufferTooSmall));
        assert_eq!(w.put(&[7u64; 4]), Err(SnapshotError::BufferTooSmall));
        w.put_bytes(&[1, 2]).unwrap();
        assert_eq!(w.finish(), Ok(HEADER_LEN + 2));
    }
}
