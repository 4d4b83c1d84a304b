//! The PS1080's USB data packets and the parser that finds them in the byte
//! stream of the depth endpoint.
//!
//! Facts from OpenNI2's PS1080 driver (`XnSensorProtocolResponseHeader` and
//! the endpoint callback): every packet starts with a 12-byte header —
//! magic `0x4252` (bytes `52 42`), type, packet id, size, timestamp — all
//! little-endian except the size, which is big-endian and counts the header
//! itself. Depth frames are a start packet (type `0x7100`), buffer packets
//! (`0x7200`) and an end packet (`0x7500`). The packet id rises by one per
//! packet on a stream (16-bit, wrapping); the timestamp is the device's
//! 32-bit tick counter. Packets may be split across USB transfers and the
//! parser resynchronises on the magic after garbage.

/// The device's packet magic.
pub const MAGIC: u16 = 0x4252;
/// Header length in bytes.
pub const HEADER_LEN: usize = 12;

/// Packet type: first packet of a depth frame.
pub const TYPE_DEPTH_START: u16 = 0x7100;
/// Packet type: middle packet of a depth frame.
pub const TYPE_DEPTH_BUFFER: u16 = 0x7200;
/// Packet type: last packet of a depth frame.
pub const TYPE_DEPTH_END: u16 = 0x7500;

/// A parsed packet header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketHeader {
    /// Packet type (see the `TYPE_*` constants).
    pub kind: u16,
    /// Sequence number on the stream.
    pub packet_id: u16,
    /// Payload bytes after the header.
    pub payload_len: u16,
    /// Device ticks.
    pub timestamp: u32,
}

/// Why a header was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeaderError {
    /// The first two bytes are not the magic.
    BadMagic,
    /// The size field is smaller than the header.
    SizeTooSmall,
    /// The size field exceeds the configured largest packet.
    SizeTooLarge,
}

impl core::fmt::Display for HeaderError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            HeaderError::BadMagic => "packet magic is wrong",
            HeaderError::SizeTooSmall => "packet size is smaller than its header",
            HeaderError::SizeTooLarge => "packet size exceeds the limit",
        })
    }
}

impl core::error::Error for HeaderError {}

impl PacketHeader {
    /// Parses and validates 12 header bytes; `max_packet` bounds the size
    /// field (header included).
    pub fn parse(b: &[u8; HEADER_LEN], max_packet: u16) -> Result<PacketHeader, HeaderError> {
        let magic = u16::from_le_bytes([b[0], b[1]]);
        if magic != MAGIC {
            return Err(HeaderError::BadMagic);
        }
        let size = u16::from_be_bytes([b[6], b[7]]);
        if (size as usize) < HEADER_LEN {
            return Err(HeaderError::SizeTooSmall);
        }
        if size > max_packet {
            return Err(HeaderError::SizeTooLarge);
        }
        Ok(PacketHeader {
            kind: u16::from_le_bytes([b[2], b[3]]),
            packet_id: u16::from_le_bytes([b[4], b[5]]),
            payload_len: size - HEADER_LEN as u16,
            timestamp: u32::from_le_bytes([b[8], b[9], b[10], b[11]]),
        })
    }

    /// The header's wire bytes. `payload_len` must leave room for the header
    /// in the 16-bit size field (it saturates otherwise).
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let size = self.payload_len.saturating_add(HEADER_LEN as u16);
        let mut b = [0u8; HEADER_LEN];
        b[0..2].copy_from_slice(&MAGIC.to_le_bytes());
        b[2..4].copy_from_slice(&self.kind.to_le_bytes());
        b[4..6].copy_from_slice(&self.packet_id.to_le_bytes());
        b[6..8].copy_from_slice(&size.to_be_bytes());
        b[8..12].copy_from_slice(&self.timestamp.to_le_bytes());
        b
    }

    /// True for the three depth packet types.
    pub fn is_depth(&self) -> bool {
        matches!(
            self.kind,
            TYPE_DEPTH_START | TYPE_DEPTH_BUFFER | TYPE_DEPTH_END
        )
    }
}

/// Receives the pieces of packets as the parser finds them.
pub trait PacketHandler {
    /// A header was parsed; its payload follows.
    fn packet_start(&mut self, header: &PacketHeader);
    /// Part of the current packet's payload.
    fn packet_data(&mut self, chunk: &[u8]);
    /// The current packet's payload is complete. Returning `true` makes the
    /// parser return at once (e.g. a frame is ready and must be taken before
    /// more data overwrites it).
    fn packet_end(&mut self) -> bool;
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ParseState {
    /// Looking for the magic; `true` when the last byte seen was `0x52`.
    Magic(bool),
    /// Collecting header bytes.
    Header(usize),
    /// Inside a payload, this many bytes to go.
    Payload(usize),
}

/// Counters of the byte-stream parser.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Packets whose header parsed.
    pub packets: u32,
    /// Headers rejected (bad size), each followed by a resynchronisation.
    pub bad_headers: u32,
    /// Bytes skipped while looking for the magic.
    pub skipped_bytes: u32,
}

/// Finds packets in a byte stream.
#[derive(Clone, Debug)]
pub struct PacketParser {
    state: ParseState,
    header: [u8; HEADER_LEN],
    max_packet: u16,
    /// No byte skipped, no header rejected since the last packet ended.
    clean: bool,
    /// No byte skipped, no header rejected since the last depth packet
    /// ended: every byte after it was parsed as whole packets.
    vouched: bool,
    /// The packet being parsed is a depth packet.
    in_depth: bool,
    stats: ParserStats,
}

impl PacketParser {
    /// A parser accepting packets of at most `max_packet` bytes (header
    /// included).
    pub const fn new(max_packet: u16) -> PacketParser {
        PacketParser {
            state: ParseState::Magic(false),
            header: [0; HEADER_LEN],
            max_packet,
            clean: true,
            vouched: true,
            in_depth: false,
            stats: ParserStats {
                packets: 0,
                bad_headers: 0,
                skipped_bytes: 0,
            },
        }
    }

    /// The counters.
    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Forgets any partial packet (after a transport restart).
    pub fn reset(&mut self) {
        self.state = ParseState::Magic(false);
        self.clean = true;
        self.vouched = true;
        self.in_depth = false;
    }

    /// True when the bytes fed so far end exactly where a packet ended (no
    /// partial header or payload) and every byte since the last depth packet
    /// ended was parsed as whole packets: nothing skipped, no header
    /// rejected. Foreign packets after the last depth packet vouch for the
    /// bytes they cover; bytes skipped to find them mean its declared length
    /// did not end at a header, as when a transfer cut short made it
    /// swallow its successor's header. What the frame assembler needs to
    /// trust a last end packet at the end of a stream
    /// ([`super::frame::FrameAssembler::end_of_stream`]).
    pub fn at_packet_boundary(&self) -> bool {
        self.clean && self.vouched && self.state == ParseState::Magic(false)
    }

    /// A packet's payload is complete.
    fn packet_done(&mut self) {
        self.state = ParseState::Magic(false);
        self.clean = true;
        self.vouched |= self.in_depth;
    }

    /// Bytes were skipped or a header rejected.
    fn lost_sync(&mut self) {
        self.clean = false;
        self.vouched = false;
    }

    /// Feeds bytes; returns how many were consumed (all of them unless the
    /// handler asked to stop).
    pub fn feed<H: PacketHandler>(&mut self, bytes: &[u8], handler: &mut H) -> usize {
        let mut i = 0;
        while i < bytes.len() {
            match self.state {
                ParseState::Magic(seen_first) => {
                    let b = bytes[i];
                    i += 1;
                    let [m0, m1] = MAGIC.to_le_bytes();
                    if seen_first && b == m1 {
                        self.header[0] = m0;
                        self.header[1] = m1;
                        self.state = ParseState::Header(2);
                    } else {
                        // Inside a header now, or skipping: not at a
                        // boundary either way.
                        self.clean = false;
                        if seen_first {
                            self.stats.skipped_bytes += 1;
                            self.lost_sync();
                        }
                        if b == m0 {
                            self.state = ParseState::Magic(true);
                        } else {
                            self.stats.skipped_bytes += 1;
                            self.lost_sync();
                            self.state = ParseState::Magic(false);
                        }
                    }
                }
                ParseState::Header(got) => {
                    let take = (HEADER_LEN - got).min(bytes.len() - i);
                    self.header[got..got + take].copy_from_slice(&bytes[i..i + take]);
                    i += take;
                    let got = got + take;
                    if got < HEADER_LEN {
                        self.state = ParseState::Header(got);
                        continue;
                    }
                    match PacketHeader::parse(&self.header, self.max_packet) {
                        Ok(h) => {
                            self.stats.packets += 1;
                            self.in_depth = h.is_depth();
                            handler.packet_start(&h);
                            if h.payload_len == 0 {
                                self.packet_done();
                                if handler.packet_end() {
                                    return i;
                                }
                            } else {
                                self.state = ParseState::Payload(h.payload_len as usize);
                            }
                        }
                        Err(_) => {
                            self.stats.bad_headers += 1;
                            self.lost_sync();
                            self.state = ParseState::Magic(false);
                        }
                    }
                }
                ParseState::Payload(left) => {
                    let take = left.min(bytes.len() - i);
                    handler.packet_data(&bytes[i..i + take]);
                    i += take;
                    if take == left {
                        self.packet_done();
                        if handler.packet_end() {
                            return i;
                        }
                    } else {
                        self.state = ParseState::Payload(left - take);
                    }
                }
            }
        }
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_wire_layout() {
        let h = PacketHeader {
            kind: TYPE_DEPTH_START,
            packet_id: 0x0102,
            payload_len: 100,
            timestamp: 0x0A0B0C0D,
        };
        let b = h.encode();
        assert_eq!(
            b,
            [
                0x52, 0x42, 0x00, 0x71, 0x02, 0x01, 0x00, 112, 0x0D, 0x0C, 0x0B, 0x0A
            ]
        );
        assert_eq!(PacketHeader::parse(&b, 2048), Ok(h));
        let mut bad = b;
        bad[0] = 0x53;
        assert_eq!(PacketHeader::parse(&bad, 2048), Err(HeaderError::BadMagic));
        let mut small = b;
        small[7] = 11;
        assert_eq!(
            PacketHeader::parse(&small, 2048),
            Err(HeaderError::SizeTooSmall)
        );
        assert_eq!(PacketHeader::parse(&b, 100), Err(HeaderError::SizeTooLarge));
    }

    #[derive(Default)]
    struct Log {
        starts: heapless::Vec<PacketHeader, 8>,
        data: heapless::Vec<u8, 64>,
        ends: usize,
    }

    impl PacketHandler for Log {
        fn packet_start(&mut self, header: &PacketHeader) {
            self.starts.push(*header).unwrap();
        }
        fn packet_data(&mut self, chunk: &[u8]) {
            self.data.extend_from_slice(chunk).unwrap();
        }
        fn packet_end(&mut self) -> bool {
            self.ends += 1;
            false
        }
    }

    #[test]
    fn parser_resyncs_after_garbage_and_splits() {
        let h1 = PacketHeader {
            kind: TYPE_DEPTH_BUFFER,
            packet_id: 7,
            payload_len: 3,
            timestamp: 1,
        };
        let h2 = PacketHeader { packet_id: 8, ..h1 };
        let mut stream: heapless::Vec<u8, 64> = heapless::Vec::new();
        stream.extend_from_slice(&[0x00, 0x52, 0x52, 0x41]).unwrap(); // garbage incl. a false start
        stream.extend_from_slice(&h1.encode()).unwrap();
        stream.extend_from_slice(&[1, 2, 3]).unwrap();
        stream.extend_from_slice(&[0x52]).unwrap(); // lone magic byte
        stream.extend_from_slice(&h2.encode()).unwrap();
        stream.extend_from_slice(&[4, 5, 6]).unwrap();
        for split in 0..stream.len() {
            let mut p = PacketParser::new(2048);
            let mut log = Log::default();
            p.feed(&stream[..split], &mut log);
            p.feed(&stream[split..], &mut log);
            assert_eq!(log.starts.as_slice(), &[h1, h2], "split {split}");
            assert_eq!(log.data.as_slice(), &[1, 2, 3, 4, 5, 6]);
            assert_eq!(log.ends, 2);
            assert_eq!(p.stats().skipped_bytes, 5, "split {split}");
        }
    }
}
