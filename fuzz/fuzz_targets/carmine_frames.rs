//! Frame assembly under transport faults: a stream of encoded frames, each
//! pixel tagged with its frame and position, with packets dropped,
//! duplicated, swapped, cut short, renumbered (a high bit of the id flipped),
//! and garbage or foreign packets inserted, fed to the packet parser and the
//! frame assembler in arbitrary chunks.
//!
//! Oracles (besides no panic and the counters): the assembler never yields a
//! frame mixing the packets of two frames nor misplacing a pixel — every
//! non-zero pixel `i` of a delivered frame is pixel `i` of one and the same
//! sent frame; a frame delivered complete is exactly one sent frame; frames
//! come out in the order they were sent, none twice; with no fault at all
//! every frame comes out complete.
//!
//! What the protocol cannot tell apart is not asked of it: inserted garbage
//! never holds the magic's first byte, and a pixel value `tag << 7 | i`
//! never puts the magic in a 16-bit payload, so every header the parser
//! finds is a real one; a renumbered id is far from every real id. A packet
//! cut short swallows what follows it; the assembler's defence is that the
//! next in-sequence header goes missing, so the content oracles apply when
//! every cut packet is directly followed by its real successor and no id
//! repeats (a cut followed by garbage, a foreign packet or a duplicate, or a
//! successor that arrives twice, leaves an in-sequence header intact: that
//! cannot be detected without a checksum).
//!
//! End packets are cut too: the assembler stages them like the others and
//! settles the frame at the next header. At the end of the stream the
//! last end packet has no successor to vouch for it, only the parser's word
//! that every byte after it parsed as whole packets (bytes skipped to find
//! a foreign packet void it); a cut packet whose declared length reaches
//! exactly the end of the stream, or exactly the start of a later packet
//! with no depth packet after it, is the case left undetectable, and also
//! outside the content oracles.
#![no_main]

use gazegrasp_hal::carmine::encode::{encode_shifts, write_frame_packets};
use gazegrasp_hal::carmine::format::DepthFormat;
use gazegrasp_hal::carmine::frame::{FrameAssembler, IncompletePolicy};
use gazegrasp_hal::carmine::packet::{HEADER_LEN, PacketHeader, PacketParser};
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;

const W: usize = 8;
const H: usize = 6;
const PIXELS: usize = W * H;
/// Staging capacity of the assembler; payloads stay within it.
const STAGE: usize = 64;

#[derive(Arbitrary, Debug)]
enum Fault {
    /// Packet `k` is lost.
    Drop(u8),
    /// Packet `k` arrives twice.
    Duplicate(u8),
    /// Packets `k` and `k + 1` arrive swapped.
    Swap(u8),
    /// Packet `k` loses its last `n` bytes (the header too when `n` is large).
    Cut(u8, u8),
    /// A bit from 10 up of packet `k`'s id flips.
    Renumber(u8, u8),
    /// Bytes without the magic before packet `k`.
    Garbage(u8, Vec<u8>),
    /// A packet of another stream (not a depth type) before packet `k`.
    Foreign(u8, u16, u16, u8),
}

#[derive(Arbitrary, Debug)]
struct Input {
    format: u8,
    drop_incomplete: bool,
    frames: u8,
    max_payload: u8,
    first_id: u16,
    chunk: u8,
    faults: Vec<Fault>,
}

const FORMATS: [DepthFormat; 4] = [
    DepthFormat::Uncompressed16,
    DepthFormat::Packed11,
    DepthFormat::Packed12,
    DepthFormat::PsCompressed,
];

/// A piece of the stream.
#[derive(Clone, Debug)]
struct Segment {
    bytes: Vec<u8>,
    /// Type and id of a depth packet's header.
    depth: Option<(u16, u16)>,
    cut: bool,
    /// Length the header declares.
    declared: usize,
}

fn frame_pixels(k: usize) -> Vec<u16> {
    let tag = (k % 14 + 1) as u16;
    (0..PIXELS as u16).map(|i| tag << 7 | i).collect()
}

fn no_magic(b: u8) -> u8 {
    if b == 0x52 { 0x53 } else { b }
}

fuzz_target!(|inp: Input| {
    let format = FORMATS[(inp.format & 3) as usize];
    let policy = if inp.drop_incomplete {
        IncompletePolicy::Drop
    } else {
        IncompletePolicy::Deliver
    };
    let nframes = (inp.frames % 6) as usize + 1;
    let max_payload = (inp.max_payload as usize % STAGE) + 1;
    let sent: Vec<Vec<u16>> = (0..nframes).map(frame_pixels).collect();

    // Packets of every frame, consecutive ids across frames.
    let mut segs: Vec<Segment> = Vec::new();
    let mut id = inp.first_id;
    for (k, px) in sent.iter().enumerate() {
        let mut bytes = vec![0u8; format.max_encoded_len(PIXELS)];
        let n = encode_shifts(format, px, &mut bytes).expect("bound");
        bytes.truncate(n);
        let mut wire = vec![0u8; n + (n / max_payload + 2) * HEADER_LEN];
        let w =
            write_frame_packets(&bytes, id, 1000 * k as u32, max_payload, &mut wire).expect("room");
        id = w.next_id;
        let mut rest = &wire[..w.len];
        while !rest.is_empty() {
            let size = u16::from_be_bytes([rest[6], rest[7]]) as usize;
            let kind = u16::from_le_bytes([rest[2], rest[3]]);
            let pid = u16::from_le_bytes([rest[4], rest[5]]);
            segs.push(Segment {
                bytes: rest[..size].to_vec(),
                depth: Some((kind, pid)),
                cut: false,
                declared: size,
            });
            rest = &rest[size..];
        }
    }

    let faulty = !inp.faults.is_empty();
    for f in inp.faults.iter().take(16) {
        let n = segs.len();
        if n == 0 {
            break;
        }
        let at = |k: u8| k as usize % n;
        match f {
            Fault::Drop(k) => {
                segs.remove(at(*k));
            }
            Fault::Duplicate(k) => {
                let p = segs[at(*k)].clone();
                segs.insert(at(*k), p);
            }
            Fault::Swap(k) => {
                let i = at(*k);
                if i + 1 < n {
                    segs.swap(i, i + 1);
                }
            }
            Fault::Cut(k, cut) => {
                let p = &mut segs[at(*k)];
                let cut = (*cut as usize).min(p.bytes.len());
                p.bytes.truncate(p.bytes.len() - cut);
                p.cut |= cut > 0;
            }
            Fault::Renumber(k, bit) => {
                let p = &mut segs[at(*k)];
                if let Some((kind, pid)) = p.depth
                    && p.bytes.len() >= 6
                {
                    let pid = pid ^ (1 << (10 + bit % 6));
                    p.bytes[4..6].copy_from_slice(&pid.to_le_bytes());
                    p.depth = Some((kind, pid));
                }
            }
            Fault::Garbage(k, g) => {
                let g: Vec<u8> = g.iter().take(40).map(|&b| no_magic(b)).collect();
                segs.insert(
                    at(*k),
                    Segment {
                        declared: g.len(),
                        bytes: g,
                        depth: None,
                        cut: false,
                    },
                );
            }
            Fault::Foreign(k, kind, fid, len) => {
                // Any type but the three depth ones.
                let kind = if (0x7100..=0x75FF).contains(kind) {
                    0x8100
                } else {
                    *kind
                };
                let len = *len as usize % 32;
                let h = PacketHeader {
                    kind,
                    packet_id: *fid,
                    payload_len: len as u16,
                    timestamp: 7,
                };
                let mut p = h.encode().to_vec();
                p.extend((0..len).map(|i| no_magic(i as u8 ^ 0x5A)));
                segs.insert(
                    at(*k),
                    Segment {
                        declared: p.len(),
                        bytes: p,
                        depth: None,
                        cut: false,
                    },
                );
            }
        }
    }
    // The content oracles hold when every cut depth packet is directly
    // followed by its real successor, whose header it swallows, and no copy
    // of that header comes later (see the module comment).
    let any_cut = segs.iter().any(|s| s.cut && s.depth.is_some());
    let mut ids: Vec<u16> = segs.iter().filter_map(|s| s.depth.map(|d| d.1)).collect();
    ids.sort_unstable();
    let unique_ids = ids.windows(2).all(|w| w[0] != w[1]);
    let strict = !any_cut
        || unique_ids
            && segs.iter().enumerate().all(|(i, s)| match s.depth {
                Some((_, pid)) if s.cut => match segs.get(i + 1) {
                    None => true,
                    Some(next) => next
                        .depth
                        .is_some_and(|(_, nid)| nid == pid.wrapping_add(1)),
                },
                _ => true,
            });
    let stream: Vec<u8> = segs.iter().flat_map(|s| s.bytes.iter().copied()).collect();
    // A cut packet whose declared length ends exactly at the end of the
    // stream, or exactly where a later packet starts with no depth packet
    // from there on: nothing after it can expose the cut (foreign packets
    // parse cleanly from there, and no depth header comes to show the gap).
    let mut starts = Vec::with_capacity(segs.len());
    let mut offset = 0;
    for s in &segs {
        starts.push(offset);
        offset += s.bytes.len();
    }
    let strict = strict
        && segs.iter().zip(&starts).all(|(s, &start)| {
            let end = start + s.declared;
            let undetectable = end == stream.len()
                || starts.contains(&end)
                    && segs
                        .iter()
                        .zip(&starts)
                        .all(|(t, &o)| o < end || t.depth.is_none());
            !(s.cut && s.depth.is_some() && undetectable)
        });

    let mut parser = PacketParser::new((STAGE + HEADER_LEN) as u16);
    let mut asm: FrameAssembler<Vec<u16>, STAGE> =
        FrameAssembler::new(vec![0u16; PIXELS], format, policy);
    let mut delivered = 0usize;
    let mut last_source: Option<usize> = None;
    let mut check = |asm: &mut FrameAssembler<Vec<u16>, STAGE>| {
        let Some(f) = asm.take_ready() else {
            return;
        };
        delivered += 1;
        assert!(f.pixels_decoded <= PIXELS);
        assert!(f.complete || policy == IncompletePolicy::Deliver);
        let got = asm.shifts();
        if !strict {
            return;
        }
        // The sent frames this one can be part of.
        let sources: Vec<usize> = (0..nframes)
            .filter(|&k| got.iter().zip(&sent[k]).all(|(&g, &s)| g == 0 || g == s))
            .collect();
        assert!(
            !sources.is_empty(),
            "frame {f:?} mixes frames or misplaces pixels: {got:?}\n{:?}",
            asm.stats()
        );
        if f.complete {
            assert!(
                sources.iter().any(|&k| got == &sent[k][..]),
                "complete frame {f:?} is not a sent frame: {got:?}"
            );
        }
        // All-zero frames could come from anywhere; the others are in order.
        if got.iter().any(|&g| g != 0) {
            let k = sources[0];
            assert!(
                last_source.is_none_or(|l| k > l),
                "frame {k} delivered after frame {last_source:?}"
            );
            last_source = Some(k);
        }
    };
    for c in stream.chunks((inp.chunk as usize).max(1)) {
        let mut c = c;
        while !c.is_empty() {
            let used = parser.feed(c, &mut asm);
            assert!(used > 0 && used <= c.len());
            c = &c[used..];
            check(&mut asm);
        }
    }
    asm.end_of_stream(parser.at_packet_boundary());
    check(&mut asm);
    assert!(!asm.frame_waiting());
    let st = asm.stats();
    assert_eq!(
        (st.frames_complete + st.frames_incomplete) as usize,
        delivered
    );
    if !faulty {
        assert_eq!(delivered, nframes, "{st:?}");
        assert_eq!(st.frames_complete as usize, nframes, "{st:?}");
    }
});
