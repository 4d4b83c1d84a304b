//! The inverse of the driver: depth images to PS1080 packet streams, so a
//! capture for replay can be generated from the simulator and tests can
//! exercise the whole receive path.
//!
//! [`encode_shifts`] writes shifts in any [`DepthFormat`]; for PS-compressed
//! it chooses, per pixel, a run (`0xE n`), a small delta, a 7-bit delta or an
//! absolute value, and pads the last byte with `0xD`. [`depth_to_shifts`]
//! inverts the shift-to-depth table. [`write_frame_packets`] splits one
//! frame's bytes into start/buffer/end packets with consecutive ids. No heap:
//! everything writes into caller-owned slices.

use super::format::{DepthFormat, MAX_SHIFT};
use super::packet::{
    HEADER_LEN, PacketHeader, TYPE_DEPTH_BUFFER, TYPE_DEPTH_END, TYPE_DEPTH_START,
};
use super::shift::ShiftToDepth;

/// The output buffer is too small.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferFull;

impl core::fmt::Display for BufferFull {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("encoder output buffer is full")
    }
}

impl core::error::Error for BufferFull {}

struct ByteWriter<'a> {
    out: &'a mut [u8],
    len: usize,
    half: Option<u8>,
}

impl ByteWriter<'_> {
    fn byte(&mut self, b: u8) -> Result<(), BufferFull> {
        let slot = self.out.get_mut(self.len).ok_or(BufferFull)?;
        *slot = b;
        self.len += 1;
        Ok(())
    }

    fn nibble(&mut self, n: u8) -> Result<(), BufferFull> {
        match self.half.take() {
            None => {
                self.half = Some(n & 0xF);
                Ok(())
            }
            Some(h) => self.byte((h << 4) | (n & 0xF)),
        }
    }
}

/// Encodes shifts (values ≥ 2047 are written as 0, "no depth") in `format`;
/// returns the number of bytes written.
pub fn encode_shifts(
    format: DepthFormat,
    shifts: &[u16],
    out: &mut [u8],
) -> Result<usize, BufferFull> {
    let clamp = |s: u16| if s < MAX_SHIFT { s } else { 0 };
    let mut w = ByteWriter {
        out,
        len: 0,
        half: None,
    };
    match format {
        DepthFormat::Uncompressed16 => {
            for &s in shifts {
                let [lo, hi] = clamp(s).to_le_bytes();
                w.byte(lo)?;
                w.byte(hi)?;
            }
        }
        DepthFormat::Packed11 | DepthFormat::Packed12 => {
            let width = if format == DepthFormat::Packed11 {
                11
            } else {
                12
            };
            let (mut acc, mut bits) = (0u32, 0u32);
            for &s in shifts {
                acc = (acc << width) | clamp(s) as u32;
                bits += width;
                while bits >= 8 {
                    bits -= 8;
                    w.byte((acc >> bits) as u8)?;
                }
                acc &= (1 << bits) - 1;
            }
            if bits > 0 {
                w.byte((acc << (8 - bits)) as u8)?;
            }
        }
        DepthFormat::PsCompressed => {
            let mut last: u16 = 0;
            let mut i = 0;
            while i < shifts.len() {
                let v = clamp(shifts[i]);
                if v == last {
                    // A run of up to 16 repeats of the last value.
                    let mut n = 1;
                    while n < 16 && i + n < shifts.len() && clamp(shifts[i + n]) == last {
                        n += 1;
                    }
                    w.nibble(0xE)?;
                    w.nibble((n - 1) as u8)?;
                    i += n;
                    continue;
                }
                let d = v as i32 - last as i32;
                if (-6..=6).contains(&d) {
                    w.nibble((d + 6) as u8)?;
                } else if (-64..=63).contains(&d) {
                    let code = (d + 64) as u8;
                    w.nibble(0xF)?;
                    w.nibble(0x8 | (code >> 4))?;
                    w.nibble(code & 0xF)?;
                } else {
                    w.nibble(0xF)?;
                    w.nibble(((v >> 12) & 0x7) as u8)?;
                    w.nibble(((v >> 8) & 0xF) as u8)?;
                    w.nibble(((v >> 4) & 0xF) as u8)?;
                    w.nibble((v & 0xF) as u8)?;
                }
                last = v;
                i += 1;
            }
            if w.half.is_some() {
                w.nibble(0xD)?;
            }
        }
    }
    Ok(w.len)
}

/// Converts a depth image (100 µm units, 0 = none) to the shifts whose table
/// depth is nearest at or above each value; depths outside the table's range
/// become shift 0 (no depth).
pub fn depth_to_shifts(table: &ShiftToDepth, depth: &[u16], shifts: &mut [u16]) {
    let range = table.depth_range();
    for (s, &d) in shifts.iter_mut().zip(depth) {
        *s = match range {
            Some((near, far)) if d != 0 && d >= near && d <= far => table.shift_for(d).unwrap_or(0),
            _ => 0,
        };
    }
}

/// What [`write_frame_packets`] produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketsWritten {
    /// Bytes written.
    pub len: usize,
    /// Packets written.
    pub packets: u16,
    /// The id the next packet should carry.
    pub next_id: u16,
}

/// Splits one frame's encoded bytes into depth packets of at most
/// `max_payload` payload bytes each: a start packet, buffer packets, an end
/// packet (at least two packets, so the start and end types both appear).
/// Ids count up from `first_id`; every packet carries `timestamp`.
pub fn write_frame_packets(
    payload: &[u8],
    first_id: u16,
    timestamp: u32,
    max_payload: usize,
    out: &mut [u8],
) -> Result<PacketsWritten, BufferFull> {
    let max_payload = max_payload.clamp(1, u16::MAX as usize - HEADER_LEN);
    let chunks = payload.chunks(max_payload).count().max(2);
    let mut len = 0;
    let mut id = first_id;
    let mut rest = payload;
    for k in 0..chunks {
        let take = if k + 1 == chunks {
            rest.len()
        } else {
            rest.len().min(max_payload)
        };
        let (chunk, tail) = rest.split_at(take);
        rest = tail;
        let kind = if k == 0 {
            TYPE_DEPTH_START
        } else if k + 1 == chunks {
            TYPE_DEPTH_END
        } else {
            TYPE_DEPTH_BUFFER
        };
        let h = PacketHeader {
            kind,
            packet_id: id,
            payload_len: chunk.len() as u16,
            timestamp,
        };
        let end = len + HEADER_LEN + chunk.len();
        let dst = out.get_mut(len..end).ok_or(BufferFull)?;
        dst[..HEADER_LEN].copy_from_slice(&h.encode());
        dst[HEADER_LEN..].copy_from_slice(chunk);
        len = end;
        id = id.wrapping_add(1);
    }
    Ok(PacketsWritten {
        len,
        packets: chunks as u16,
        next_id: id,
    })
}
