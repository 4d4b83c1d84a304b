//! Frame assembly: turns the depth packets of the stream into whole frames
//! of shift values, never mixing two frames.
//!
//! A frame is a start packet, buffer packets and an end packet with
//! consecutive packet ids. Sequence numbers are checked on every depth
//! packet: a repeated id is a duplicate and ignored; an id behind the
//! expected one arrived out of order and is ignored (its place was already
//! counted as lost) — unless it is more than [`REORDER_WINDOW`] behind,
//! which means the count restarted (or an id was corrupted) and the new
//! sequence is followed; an id ahead means packets were lost — the gap is
//! counted and the frame in progress is *corrupt*: nothing more is decoded
//! into it (with PS-compression the data after a gap cannot be placed), so
//! it holds only its own pixels before the gap and zeros after.
//!
//! A transfer cut short makes the parser read the next packet's header as
//! payload, so a packet's data is only trusted once the *next* header
//! arrives in sequence: every depth packet — start, buffer and end alike —
//! is staged (up to `P` bytes) and decoded when its successor validates it,
//! discarded when a gap follows. A frame is therefore ready when the header
//! after its end packet arrives (the next frame's start packet, a blanking
//! interval later on a live stream); a gap there delivers it without the end
//! packet's pixels, marked incomplete. When the stream ends,
//! [`FrameAssembler::end_of_stream`] settles a frame still waiting: its end
//! packet is taken only if the parser stopped exactly at a packet boundary.
//! A corrupt or short frame is delivered marked incomplete, or dropped, as
//! configured; a frame whose end packet never comes (the next start packet
//! arrives first) is always dropped.

use super::format::{DepthFormat, ShiftDecoder, ShiftSink};
use super::packet::{PacketHandler, PacketHeader, TYPE_DEPTH_END, TYPE_DEPTH_START};

/// How far behind the expected id a packet counts as reordered (and is
/// ignored); farther behind, the sequence restarts there.
pub const REORDER_WINDOW: u16 = 64;

/// What to do with a frame that lost data.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IncompletePolicy {
    /// Deliver it with `complete = false`; lost pixels are 0.
    Deliver,
    /// Drop it and wait for the next one.
    Drop,
}

/// Counters of the frame assembler.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Depth packets seen (duplicates and late ones included).
    pub depth_packets: u32,
    /// Packets of other types, ignored.
    pub foreign_packets: u32,
    /// Sequence gaps (each a run of lost packets).
    pub sequence_gaps: u32,
    /// Packets lost in those gaps.
    pub packets_lost: u32,
    /// Packets whose id repeated the previous one.
    pub duplicates: u32,
    /// Packets that arrived behind the sequence (within
    /// [`REORDER_WINDOW`]), ignored.
    pub out_of_order: u32,
    /// Packets far behind the sequence, taken as a new sequence.
    pub resyncs: u32,
    /// Data packets outside any frame (before the first start packet).
    pub orphan_packets: u32,
    /// Frames delivered complete.
    pub frames_complete: u32,
    /// Frames delivered marked incomplete.
    pub frames_incomplete: u32,
    /// Frames dropped (by policy, or without an end packet).
    pub frames_dropped: u32,
    /// Pixels beyond the frame size, discarded.
    pub overflow_pixels: u32,
}

/// A frame ready in the assembler's buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AssembledFrame {
    /// Ordinal of the frame's start packet on the stream (1 for the first).
    pub index: u32,
    /// Device ticks at the end packet, unwrapped to 64 bits.
    pub device_ticks: u64,
    /// False when data was lost, the frame was short or overran.
    pub complete: bool,
    /// Pixels decoded before any loss.
    pub pixels_decoded: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FrameState {
    /// Between frames.
    Idle,
    /// Inside a frame; `corrupt` once data was lost.
    InFrame { corrupt: bool, overran: bool },
}

/// Default staging capacity: the largest packet payload accepted.
pub const DEFAULT_STAGING: usize = 8192;

/// Assembles frames of `width · height` shifts into a caller-owned buffer,
/// staging up to `P` payload bytes of one packet.
#[derive(Debug)]
pub struct FrameAssembler<B, const P: usize = DEFAULT_STAGING> {
    shifts: B,
    staged: [u8; P],
    staged_len: usize,
    pixels: usize,
    decoder: ShiftDecoder,
    policy: IncompletePolicy,
    state: FrameState,
    /// Whether the packet being received is to be decoded.
    accept_data: bool,
    /// The frame's end packet has arrived; its staged data waits for the
    /// next header to validate it.
    end_pending: bool,
    /// Device ticks of the end packet.
    end_ts: u32,
    /// The last depth header was a start packet: none of its frame's data
    /// is committed yet.
    fresh_start: bool,
    /// Type of the packet being received.
    current_kind: u16,
    current_ts: u32,
    last_id: Option<u16>,
    frames_started: u32,
    ts_high: u64,
    last_ts: Option<u32>,
    decoded: usize,
    ready: Option<AssembledFrame>,
    stats: StreamStats,
}

impl<B: AsMut<[u16]> + AsRef<[u16]>, const P: usize> FrameAssembler<B, P> {
    /// An assembler decoding `format` into `shifts` (its length is the frame
    /// size).
    pub fn new(shifts: B, format: DepthFormat, policy: IncompletePolicy) -> Self {
        let pixels = shifts.as_ref().len();
        FrameAssembler {
            shifts,
            staged: [0; P],
            staged_len: 0,
            pixels,
            decoder: ShiftDecoder::new(format),
            policy,
            state: FrameState::Idle,
            accept_data: false,
            end_pending: false,
            end_ts: 0,
            fresh_start: false,
            current_kind: 0,
            current_ts: 0,
            last_id: None,
            frames_started: 0,
            ts_high: 0,
            last_ts: None,
            decoded: 0,
            ready: None,
            stats: StreamStats::default(),
        }
    }

    /// The counters.
    pub fn stats(&self) -> StreamStats {
        self.stats
    }

    /// Frames whose start packet has been seen.
    pub fn frames_started(&self) -> u32 {
        self.frames_started
    }

    /// The start index a capture requested now must exceed to be fresh:
    /// [`FrameAssembler::frames_started`], less the frame whose start packet
    /// is the last header seen (none of its data is committed; its header is
    /// what settled the frame before it, so a consumer asking right after
    /// that frame gets the next one).
    pub fn capture_mark(&self) -> u32 {
        self.frames_started.wrapping_sub(u32::from(
            self.fresh_start && self.state != FrameState::Idle,
        ))
    }

    /// Takes the frame that is ready, if any; its shifts are in
    /// [`FrameAssembler::shifts`] until more data is fed.
    pub fn take_ready(&mut self) -> Option<AssembledFrame> {
        self.ready.take()
    }

    /// The shift buffer.
    pub fn shifts(&self) -> &[u16] {
        self.shifts.as_ref()
    }

    /// Forgets the frame in progress and the sequence (after a transport
    /// restart); counters are kept.
    pub fn reset(&mut self) {
        self.staged_len = 0;
        self.state = FrameState::Idle;
        self.accept_data = false;
        self.end_pending = false;
        self.fresh_start = false;
        self.last_id = None;
        self.ready = None;
    }

    /// True while a frame's end packet has arrived but not yet been
    /// validated by the header after it.
    pub fn frame_waiting(&self) -> bool {
        self.end_pending
    }

    /// The stream ended (the source disconnected or the recording is over).
    /// A frame waiting for its end packet's validation is settled:
    /// `at_boundary` is the parser's word that the stream stopped exactly
    /// where the end packet's declared length did (no partial packet, no
    /// skipped bytes after it, see
    /// [`super::packet::PacketParser::at_packet_boundary`]); then the end
    /// packet is taken as it is, the one case no header can vouch for.
    /// Otherwise its data is discarded and the frame is incomplete. A frame
    /// still short of its end packet is dropped. Afterwards the frame, if
    /// delivered, is in [`FrameAssembler::take_ready`].
    pub fn end_of_stream(&mut self, at_boundary: bool) {
        if self.end_pending {
            if at_boundary {
                self.commit_staged();
            } else {
                self.mark_corrupt();
            }
            self.finish_frame();
        } else if matches!(self.state, FrameState::InFrame { .. }) {
            self.stats.frames_dropped += 1;
        }
        self.staged_len = 0;
        self.state = FrameState::Idle;
        self.accept_data = false;
        self.current_kind = 0;
    }

    /// Decodes the first `len` staged bytes into the frame.
    fn decode_staged(&mut self, len: usize) {
        let mut sink = ShiftSink::new(self.shifts.as_mut(), self.decoded);
        if let Some(bytes) = self.staged.get(..len) {
            self.decoder.feed(bytes, &mut sink);
        }
        self.decoded = sink.pos();
        let overflow = sink.overflow();
        if overflow > 0 {
            self.stats.overflow_pixels = self.stats.overflow_pixels.saturating_add(overflow as u32);
            if let FrameState::InFrame { corrupt, .. } = self.state {
                self.state = FrameState::InFrame {
                    corrupt,
                    overran: true,
                };
            }
        }
    }

    /// The staged packet was validated by its successor: decode it.
    fn commit_staged(&mut self) {
        let len = core::mem::take(&mut self.staged_len);
        if len > 0 && matches!(self.state, FrameState::InFrame { corrupt: false, .. }) {
            self.decode_staged(len);
        }
    }

    fn mark_corrupt(&mut self) {
        self.staged_len = 0;
        if let FrameState::InFrame { overran, .. } = self.state {
            self.state = FrameState::InFrame {
                corrupt: true,
                overran,
            };
        }
        self.accept_data = false;
    }

    fn unwrap_ticks(&mut self, ts: u32) -> u64 {
        if let Some(last) = self.last_ts {
            if ts < last && last - ts > 0x8000_0000 {
                self.ts_high += 1 << 32;
            }
        }
        self.last_ts = Some(ts);
        self.ts_high + ts as u64
    }

    fn finish_frame(&mut self) {
        self.end_pending = false;
        let FrameState::InFrame { corrupt, overran } = self.state else {
            return;
        };
        self.state = FrameState::Idle;
        self.accept_data = false;
        let complete =
            !corrupt && !overran && self.decoded == self.pixels && self.decoder.at_boundary();
        let ticks = self.unwrap_ticks(self.end_ts);
        if !complete && self.policy == IncompletePolicy::Drop {
            self.stats.frames_dropped += 1;
            return;
        }
        let decoded = self.decoded.min(self.pixels);
        if let Some(rest) = self.shifts.as_mut().get_mut(decoded..) {
            rest.fill(0);
        }
        if complete {
            self.stats.frames_complete += 1;
        } else {
            self.stats.frames_incomplete += 1;
        }
        self.ready = Some(AssembledFrame {
            index: self.frames_started,
            device_ticks: ticks,
            complete,
            pixels_decoded: decoded,
        });
    }
}

impl<B: AsMut<[u16]> + AsRef<[u16]>, const P: usize> PacketHandler for FrameAssembler<B, P> {
    fn packet_start(&mut self, h: &PacketHeader) {
        self.accept_data = false;
        self.current_kind = 0;
        if !h.is_depth() {
            self.stats.foreign_packets += 1;
            return;
        }
        self.stats.depth_packets += 1;
        if let Some(last) = self.last_id {
            let ahead = h.packet_id.wrapping_sub(last.wrapping_add(1));
            if h.packet_id == last {
                self.stats.duplicates += 1;
                return;
            } else if ahead >= 0x8000 && last.wrapping_sub(h.packet_id) <= REORDER_WINDOW {
                self.stats.out_of_order += 1;
                return;
            } else if ahead >= 0x8000 {
                // Far behind: the device restarted its count, or an id was
                // corrupted. Follow the new sequence rather than ignore
                // everything until the ids catch up.
                self.stats.resyncs += 1;
                self.mark_corrupt();
            } else if ahead > 0 {
                self.stats.sequence_gaps += 1;
                self.stats.packets_lost += ahead as u32;
                self.mark_corrupt();
            }
        }
        // In sequence (or the first packet seen): the staged packet is good.
        self.fresh_start = false;
        self.commit_staged();
        if self.end_pending {
            // The header after the end packet: the frame is settled (a
            // gap just above made it incomplete, without the end's data).
            self.finish_frame();
        }
        self.last_id = Some(h.packet_id);
        self.current_kind = h.kind;
        self.current_ts = h.timestamp;
        if h.kind == TYPE_DEPTH_START {
            if self.state != FrameState::Idle {
                // The previous frame never ended.
                self.stats.frames_dropped += 1;
            }
            self.frames_started = self.frames_started.wrapping_add(1);
            self.fresh_start = true;
            self.decoder.reset();
            self.decoded = 0;
            self.state = FrameState::InFrame {
                corrupt: false,
                overran: false,
            };
        }
        match self.state {
            FrameState::Idle => self.stats.orphan_packets += 1,
            FrameState::InFrame { corrupt, .. } => self.accept_data = !corrupt,
        }
    }

    fn packet_data(&mut self, chunk: &[u8]) {
        if !self.accept_data {
            return;
        }
        match self
            .staged
            .get_mut(self.staged_len..self.staged_len + chunk.len())
        {
            Some(dst) => {
                dst.copy_from_slice(chunk);
                self.staged_len += chunk.len();
            }
            None => {
                // Larger than the staging area: cannot be checked, so lost.
                self.stats.overflow_pixels = self.stats.overflow_pixels.saturating_add(1);
                self.mark_corrupt();
            }
        }
    }

    fn packet_end(&mut self) -> bool {
        let kind = core::mem::take(&mut self.current_kind);
        self.accept_data = false;
        if kind == TYPE_DEPTH_END && matches!(self.state, FrameState::InFrame { .. }) {
            self.end_pending = true;
            self.end_ts = self.current_ts;
        }
        // A frame settled by this packet's header is ready: stop the parser
        // before the next header commits more data into the buffer.
        self.ready.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::super::encode::{encode_shifts, write_frame_packets};
    use super::super::packet::{HEADER_LEN, PacketParser};
    use super::*;

    /// Feeds `wire` to an assembler of `n` pixels; the frames delivered.
    fn frames(wire: &[u8], n: usize, format: DepthFormat) -> heapless::Vec<AssembledFrame, 4> {
        let mut buf = [0u16; 32];
        let mut asm: FrameAssembler<&mut [u16], 64> =
            FrameAssembler::new(&mut buf[..n], format, IncompletePolicy::Deliver);
        let mut parser = PacketParser::new(76);
        let mut out = heapless::Vec::new();
        let mut rest = wire;
        let take = |asm: &mut FrameAssembler<&mut [u16], 64>,
                    out: &mut heapless::Vec<AssembledFrame, 4>| {
            if let Some(f) = asm.take_ready() {
                let k = f.pixels_decoded;
                assert_eq!(&asm.shifts()[..k], &vals(n)[..k]);
                out.push(f).unwrap();
            }
        };
        while !rest.is_empty() {
            let used = parser.feed(rest, &mut asm);
            rest = &rest[used..];
            take(&mut asm, &mut out);
        }
        asm.end_of_stream(parser.at_packet_boundary());
        take(&mut asm, &mut out);
        out
    }

    /// Two 8-pixel 16-bit frames back to back, 6 payload bytes per packet
    /// (start, buffer, end): the wire and each frame's length on it.
    fn two_frames() -> ([u8; 256], usize, usize) {
        let mut payload = [0u8; 64];
        let len = encode_shifts(DepthFormat::Uncompressed16, &vals(8), &mut payload).unwrap();
        let mut wire = [0u8; 256];
        let a = write_frame_packets(&payload[..len], 9, 0, 6, &mut wire).unwrap();
        let b = write_frame_packets(&payload[..len], a.next_id, 5, 6, &mut wire[a.len..]).unwrap();
        (wire, a.len, b.len)
    }

    #[test]
    fn a_frame_is_ready_at_the_header_after_its_end_packet() {
        let format = DepthFormat::Uncompressed16;
        let n = 8;
        let (wire, a_len, b_len) = two_frames();
        let mut buf = [0u16; 8];
        let mut asm: FrameAssembler<&mut [u16], 64> =
            FrameAssembler::new(&mut buf[..], format, IncompletePolicy::Deliver);
        let mut parser = PacketParser::new(76);
        // The whole first frame: waiting, not ready.
        let mut rest = &wire[..a_len];
        while !rest.is_empty() {
            let used = parser.feed(rest, &mut asm);
            rest = &rest[used..];
            assert!(asm.take_ready().is_none());
        }
        assert!(asm.frame_waiting() && parser.at_packet_boundary());
        assert_eq!(asm.capture_mark(), 1);
        // The next start packet's header settles it; the parser stops at the
        // end of that packet so the frame can be taken.
        let used = parser.feed(&wire[a_len..a_len + b_len], &mut asm);
        assert_eq!(used, HEADER_LEN + 6, "stopped after the start packet");
        let f = asm.take_ready().expect("settled by the next header");
        assert!(f.complete && f.index == 1 && f.pixels_decoded == n);
        assert_eq!(asm.shifts(), &vals(n)[..]);
        // A capture asked for now is served by the frame just started.
        assert_eq!((asm.frames_started(), asm.capture_mark()), (2, 1));
        // Cut short by a stream that stops inside a packet: the frame
        // waiting loses its end packet's data.
        let mut rest = &wire[a_len + used..a_len + b_len - 3];
        while !rest.is_empty() {
            let k = parser.feed(rest, &mut asm);
            rest = &rest[k..];
        }
        assert!(!parser.at_packet_boundary());
        asm.end_of_stream(parser.at_packet_boundary());
        assert_eq!(asm.take_ready(), None, "frame 2's end packet never ended");
        assert_eq!(asm.stats().frames_dropped, 1);
    }

    #[test]
    fn a_cut_end_packet_never_passes_the_next_frame_for_its_own() {
        // The end packet loses 4 bytes (2 pixels) and its declared length
        // swallows the next start packet's first 4 header bytes: the same
        // pixel count, so only the missing header can tell.
        let format = DepthFormat::Uncompressed16;
        let n = 8;
        let (two, a_len, b_len) = two_frames();
        let mut wire: heapless::Vec<u8, 256> = heapless::Vec::new();
        wire.extend_from_slice(&two[..a_len - 4]).unwrap();
        wire.extend_from_slice(&two[a_len..a_len + b_len]).unwrap();
        let got = frames(&wire, n, format);
        assert!(got.iter().all(|f| !f.complete), "{got:?}");
        assert_eq!(got.len(), 1, "frame 1 incomplete, frame 2 lost its start");
        assert_eq!(got[0].pixels_decoded, 6, "everything before the end packet");
    }

    #[test]
    fn a_cut_last_end_packet_is_not_vouched_for_by_foreign_packets_after_a_skip() {
        // Found by fuzzing: the last frame's end packet loses 4 bytes and
        // swallows the first 4 of the next start packet's header; the
        // parser skips the rest of that packet to a foreign packet, and the
        // stream ends. The foreign packet ended cleanly, but the bytes
        // skipped before it show the end packet's length did not end at a
        // header: its data must not be decoded.
        use super::super::packet::PacketHeader;
        let format = DepthFormat::Uncompressed16;
        let n = 8;
        let (two, a_len, _) = two_frames();
        let mut wire: heapless::Vec<u8, 256> = heapless::Vec::new();
        wire.extend_from_slice(&two[..a_len - 4]).unwrap();
        wire.extend_from_slice(&two[a_len..a_len + HEADER_LEN + 6])
            .unwrap();
        let foreign = PacketHeader {
            kind: 0x8100,
            packet_id: 3,
            payload_len: 3,
            timestamp: 7,
        };
        wire.extend_from_slice(&foreign.encode()).unwrap();
        wire.extend_from_slice(&[1, 2, 3]).unwrap();
        let got = frames(&wire, n, format);
        assert_eq!(got.len(), 1, "{got:?}");
        assert!(!got[0].complete, "{got:?}");
        assert_eq!(got[0].pixels_decoded, 6, "everything before the end packet");
        // With the foreign packet right after the end packet, nothing
        // skipped, the end packet is taken at the end of the stream.
        let mut clean: heapless::Vec<u8, 256> = heapless::Vec::new();
        clean.extend_from_slice(&two[..a_len]).unwrap();
        clean.extend_from_slice(&foreign.encode()).unwrap();
        clean.extend_from_slice(&[1, 2, 3]).unwrap();
        let got = frames(&clean, n, format);
        assert_eq!(got.len(), 1, "{got:?}");
        assert!(got[0].complete && got[0].pixels_decoded == n, "{got:?}");
    }

    fn vals(n: usize) -> heapless::Vec<u16, 32> {
        (0..n as u16).map(|i| 300 + 11 * i).collect()
    }

    #[test]
    fn packed_frame_with_padding_bits_is_complete() {
        // Found by fuzzing: 20 11-bit pixels end 4 bits into their last
        // byte (31 12-bit pixels too), and the assembler called such frames
        // incomplete.
        for (format, n) in [(DepthFormat::Packed11, 20), (DepthFormat::Packed12, 31)] {
            let mut payload = [0u8; 64];
            let len = encode_shifts(format, &vals(n), &mut payload).unwrap();
            let mut wire = [0u8; 128];
            let w = write_frame_packets(&payload[..len], 9, 0, 16, &mut wire).unwrap();
            let got = frames(&wire[..w.len], n, format);
            assert_eq!(got.len(), 1, "{format:?}");
            assert!(got[0].complete, "{format:?}: {:?}", got[0]);
            assert_eq!(got[0].pixels_decoded, n);
            // The same bytes for a frame one pixel larger: short, incomplete.
            let got = frames(&wire[..w.len], n + 1, format);
            assert_eq!(got.len(), 1);
            assert!(!got[0].complete, "{format:?} short frame");
        }
    }
}
