//! The PS1080's USB depth formats, decoded into *shift* values (the raw
//! disparity code, 0 = no depth) as the bytes arrive.
//!
//! Facts from OpenNI2's PS1080 driver (read for the formats only):
//! - **16-bit uncompressed**: one little-endian `u16` per pixel.
//! - **packed 11-bit**: a continuous most-significant-bit-first bit stream,
//!   8 values in 11 bytes.
//! - **packed 12-bit**: the same with 12 bits, 2 values in 3 bytes
//!   (`b0<<4 | b1>>4`, `(b1&0xF)<<8 | b2`).
//! - **PS-compressed**: 4-bit codes, high nibble of each byte first.
//!   `0x0`–`0xC`: delta −6…+6 from the last value; `0xD`: padding; `0xE n`:
//!   the last value repeated n + 1 times; `0xF` then a nibble with bit 3 set:
//!   a 7-bit delta (−64…+63) over that nibble's low 3 bits and the next
//!   nibble; `0xF` then a nibble with bit 3 clear: a 15-bit absolute value
//!   over that nibble and three more. The running value is 16-bit and wraps;
//!   a value ≥ 2048 becomes 0 (no depth) *and resets the running value to 0*.
//!
//! In every format a shift ≥ 2047 is "no depth" and comes out as 0.
//!
//! Each decoder is a small state machine fed arbitrary chunks (a packet may
//! end in the middle of a value or a code), so frames are decoded in place
//! without buffering a packet.

/// Shifts at or above this are "no depth".
pub const MAX_SHIFT: u16 = 2047;

/// Shift values of the PS-compressed stream at or above this reset to 0.
pub const PS_RESET: u16 = 2048;

/// A USB depth input format of the PS1080.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DepthFormat {
    /// One little-endian `u16` per pixel.
    Uncompressed16,
    /// 11-bit values packed MSB first, 8 in 11 bytes.
    Packed11,
    /// 12-bit values packed MSB first, 2 in 3 bytes.
    Packed12,
    /// PrimeSense's nibble-coded delta compression.
    PsCompressed,
}

impl DepthFormat {
    /// Bytes needed for `pixels` values (exact for the fixed-size formats; an
    /// upper bound for PS-compressed, whose worst case is an absolute code —
    /// 5 nibbles — for every pixel, plus a padding nibble).
    pub fn max_encoded_len(self, pixels: usize) -> usize {
        match self {
            DepthFormat::Uncompressed16 => pixels * 2,
            DepthFormat::Packed11 => (pixels * 11).div_ceil(8),
            DepthFormat::Packed12 => (pixels * 12).div_ceil(8),
            DepthFormat::PsCompressed => (pixels * 5).div_ceil(2),
        }
    }
}

/// Clamps a raw code to a shift: ≥ [`MAX_SHIFT`] is no depth.
#[inline]
fn shift_of(v: u16) -> u16 {
    if v < MAX_SHIFT { v } else { 0 }
}

/// Where decoded shifts go: a slice and a cursor. Values past the end are
/// counted, not written.
#[derive(Debug)]
pub struct ShiftSink<'a> {
    out: &'a mut [u16],
    pos: usize,
    overflow: usize,
}

impl<'a> ShiftSink<'a> {
    /// A sink writing `out` from index `pos`.
    pub fn new(out: &'a mut [u16], pos: usize) -> ShiftSink<'a> {
        ShiftSink {
            out,
            pos,
            overflow: 0,
        }
    }

    #[inline]
    fn push(&mut self, shift: u16) {
        match self.out.get_mut(self.pos) {
            Some(slot) => {
                *slot = shift;
                self.pos += 1;
            }
            None => self.overflow += 1,
        }
    }

    /// Index of the next value.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// Values that did not fit.
    pub fn overflow(&self) -> usize {
        self.overflow
    }
}

/// PS-compressed decoder state between chunks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PsState {
    /// Expecting a code nibble.
    Code,
    /// After `0xE`: expecting the run count.
    Run,
    /// After `0xF`: expecting the nibble that tells delta from absolute.
    Escape,
    /// 7-bit delta: high 3 bits known, expecting the low nibble.
    Delta7 { high: u8 },
    /// Absolute value: `got` nibbles read so far.
    Absolute { acc: u16, got: u8 },
}

/// A streaming decoder for one frame in one [`DepthFormat`].
#[derive(Clone, Copy, Debug)]
pub struct ShiftDecoder {
    format: DepthFormat,
    /// Bit accumulator (packed formats) or the pending low byte (16-bit).
    acc: u32,
    bits: u32,
    last: u16,
    ps: PsState,
}

impl ShiftDecoder {
    /// A decoder at the start of a frame.
    pub const fn new(format: DepthFormat) -> ShiftDecoder {
        ShiftDecoder {
            format,
            acc: 0,
            bits: 0,
            last: 0,
            ps: PsState::Code,
        }
    }

    /// The format decoded.
    pub fn format(&self) -> DepthFormat {
        self.format
    }

    /// Back to the start of a frame.
    pub fn reset(&mut self) {
        *self = ShiftDecoder::new(self.format);
    }

    /// True when no value is half-read (the frame may end here). In the
    /// packed formats fewer than 8 bits left over are the padding of the
    /// frame's last byte (a frame whose size times the width is not a
    /// multiple of 8 ends with them).
    pub fn at_boundary(&self) -> bool {
        match self.format {
            DepthFormat::PsCompressed => self.ps == PsState::Code,
            DepthFormat::Uncompressed16 => self.bits == 0,
            DepthFormat::Packed11 | DepthFormat::Packed12 => self.bits < 8,
        }
    }

    /// Decodes `bytes` into `sink`.
    pub fn feed(&mut self, bytes: &[u8], sink: &mut ShiftSink<'_>) {
        match self.format {
            DepthFormat::Uncompressed16 => {
                for &b in bytes {
                    if self.bits == 0 {
                        self.acc = b as u32;
                        self.bits = 8;
                    } else {
                        let v = (self.acc as u16) | ((b as u16) << 8);
                        self.bits = 0;
                        sink.push(shift_of(v));
                    }
                }
            }
            DepthFormat::Packed11 => self.feed_packed(bytes, 11, sink),
            DepthFormat::Packed12 => self.feed_packed(bytes, 12, sink),
            DepthFormat::PsCompressed => {
                for &b in bytes {
                    self.nibble(b >> 4, sink);
                    self.nibble(b & 0x0F, sink);
                }
            }
        }
    }

    fn feed_packed(&mut self, bytes: &[u8], width: u32, sink: &mut ShiftSink<'_>) {
        let mask = (1u32 << width) - 1;
        for &b in bytes {
            self.acc = (self.acc << 8) | b as u32;
            self.bits += 8;
            if self.bits >= width {
                self.bits -= width;
                let v = (self.acc >> self.bits) & mask;
                // Keep only the bits not yet consumed.
                self.acc &= (1u32 << self.bits) - 1;
                sink.push(shift_of(v as u16));
            }
        }
    }

    /// Emits the running value, applying the ≥ 2048 reset.
    #[inline]
    fn emit_last(&mut self, sink: &mut ShiftSink<'_>) {
        if self.last >= PS_RESET {
            self.last = 0;
        }
        sink.push(shift_of(self.last));
    }

    fn nibble(&mut self, n: u8, sink: &mut ShiftSink<'_>) {
        match self.ps {
            PsState::Code => match n {
                0x0..=0xC => {
                    self.last = self.last.wrapping_add_signed(n as i16 - 6);
                    self.emit_last(sink);
                }
                0xD => {}
                0xE => self.ps = PsState::Run,
                _ => self.ps = PsState::Escape,
            },
            PsState::Run => {
                for _ in 0..=n {
                    self.emit_last(sink);
                }
                self.ps = PsState::Code;
            }
            PsState::Escape => {
                if n & 0x8 != 0 {
                    self.ps = PsState::Delta7 { high: n & 0x7 };
                } else {
                    self.ps = PsState::Absolute {
                        acc: n as u16,
                        got: 1,
                    };
                }
            }
            PsState::Delta7 { high } => {
                let code = ((high as i16) << 4) | n as i16;
                self.last = self.last.wrapping_add_signed(code - 64);
                self.emit_last(sink);
                self.ps = PsState::Code;
            }
            PsState::Absolute { acc, got } => {
                let acc = (acc << 4) | n as u16;
                if got == 3 {
                    self.last = acc;
                    self.emit_last(sink);
                    self.ps = PsState::Code;
                } else {
                    self.ps = PsState::Absolute { acc, got: got + 1 };
                }
            }
        }
    }
}

/// Decodes a whole buffer in one call; returns the number of values written
/// and the number that did not fit.
pub fn decode(format: DepthFormat, bytes: &[u8], out: &mut [u16]) -> (usize, usize) {
    let mut d = ShiftDecoder::new(format);
    let mut sink = ShiftSink::new(out, 0);
    d.feed(bytes, &mut sink);
    (sink.pos(), sink.overflow())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunked_equals_whole_for_every_format() {
        // Values with every bit pattern class; PS bytes are a hand-made stream.
        let ps: [u8; 9] = [0xF0, 0x32, 0x06, 0x7E, 0x2F, 0x9A, 0xDC, 0xF0, 0x12];
        let raw: [u8; 33] = core::array::from_fn(|i| (i as u8).wrapping_mul(37).wrapping_add(11));
        for (fmt, bytes) in [
            (DepthFormat::Uncompressed16, &raw[..32]),
            (DepthFormat::Packed11, &raw[..]),
            (DepthFormat::Packed12, &raw[..]),
            (DepthFormat::PsCompressed, &ps[..]),
        ] {
            let mut whole = [0u16; 40];
            let (n, _) = decode(fmt, bytes, &mut whole);
            for split in 0..bytes.len() {
                let mut part = [0u16; 40];
                let mut d = ShiftDecoder::new(fmt);
                let mut sink = ShiftSink::new(&mut part, 0);
                d.feed(&bytes[..split], &mut sink);
                d.feed(&bytes[split..], &mut sink);
                assert_eq!(sink.pos(), n, "{fmt:?} split {split}");
                assert_eq!(part, whole, "{fmt:?} split {split}");
            }
        }
    }

    #[test]
    fn padded_packed_frames_end_at_a_boundary() {
        // 20 values: 220 bits in 28 bytes (11-bit), 240 in 30 (12-bit) — and
        // 21 12-bit values leave 4 bits of padding. Found by fuzzing: the
        // assembler called such frames incomplete.
        for (fmt, n, len) in [
            (DepthFormat::Packed11, 20, 28),
            (DepthFormat::Packed12, 21, 32),
        ] {
            let mut bytes = [0u8; 40];
            let vals: [u16; 21] = core::array::from_fn(|i| 100 + i as u16);
            let written = super::super::encode::encode_shifts(fmt, &vals[..n], &mut bytes).unwrap();
            assert_eq!(written, len);
            let mut d = ShiftDecoder::new(fmt);
            let mut out = [0u16; 24];
            let mut sink = ShiftSink::new(&mut out, 0);
            d.feed(&bytes[..len], &mut sink);
            assert_eq!(sink.pos(), n);
            assert!(d.at_boundary(), "{fmt:?}");
            // A whole byte of a value is not padding.
            let mut d = ShiftDecoder::new(fmt);
            let mut sink = ShiftSink::new(&mut out, 0);
            d.feed(&bytes[..1], &mut sink);
            assert_eq!(sink.pos(), 0);
            assert!(!d.at_boundary(), "{fmt:?} one byte");
        }
    }

    #[test]
    fn max_encoded_len_holds_the_worst_ps_stream() {
        // Found by fuzzing: jumps of more than 64 between neighbours make
        // every pixel an absolute code (5 nibbles), more than the old bound
        // of 4 nibbles a pixel plus one.
        let vals: [u16; 7] = [100, 1000, 100, 1000, 100, 1000, 100];
        let fmt = DepthFormat::PsCompressed;
        let bound = fmt.max_encoded_len(vals.len());
        assert_eq!(bound, 18);
        let mut bytes = [0u8; 18];
        let n = super::super::encode::encode_shifts(fmt, &vals, &mut bytes).unwrap();
        assert_eq!(n, bound, "35 nibbles and a pad");
        let mut out = [0u16; 7];
        assert_eq!(decode(fmt, &bytes[..n], &mut out), (7, 0));
        assert_eq!(out, vals);
    }

    #[test]
    fn overflow_is_counted_not_written() {
        let bytes = [1u8, 0, 2, 0, 3, 0];
        let mut out = [9u16; 2];
        assert_eq!(
            decode(DepthFormat::Uncompressed16, &bytes, &mut out),
            (2, 1)
        );
        assert_eq!(out, [1, 2]);
    }
}
