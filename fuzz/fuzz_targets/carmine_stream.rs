//! Arbitrary bytes from the depth endpoint through the packet parser and the
//! frame assembler, and through the whole Carmine driver over a replay.
//!
//! The first bytes choose the format, the policy, the packet size limit and
//! the read size; the rest is the stream (the seed corpus holds real encoded
//! frames, so mutations start from valid packets).
//!
//! Oracles: no panic; the parser consumes everything it is given across
//! calls; a delivered frame never claims more pixels than it has, a complete
//! one has them all, the pixels past `pixels_decoded` are 0 and every shift
//! is below `MAX_SHIFT`; the counters agree with the frames delivered; frame
//! indices never decrease; the driver's depths all come from its table.
#![no_main]

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_hal::camera::DepthCamera;
use gazegrasp_hal::carmine::format::{DepthFormat, MAX_SHIFT};
use gazegrasp_hal::carmine::frame::{FrameAssembler, IncompletePolicy};
use gazegrasp_hal::carmine::packet::PacketParser;
use gazegrasp_hal::carmine::replay::ReplaySource;
use gazegrasp_hal::carmine::{Carmine, CarmineConfig};
use libfuzzer_sys::fuzz_target;

const FORMATS: [DepthFormat; 4] = [
    DepthFormat::Uncompressed16,
    DepthFormat::Packed11,
    DepthFormat::Packed12,
    DepthFormat::PsCompressed,
];

/// Frame size of the corpus (small, so mutations reach frame ends).
pub const W: u16 = 8;
/// Frame height.
pub const H: u16 = 6;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let (cfg, stream) = data.split_at(4);
    let format = FORMATS[(cfg[0] & 3) as usize];
    let policy = if cfg[0] & 4 == 0 {
        IncompletePolicy::Deliver
    } else {
        IncompletePolicy::Drop
    };
    let max_packet = u16::from_le_bytes([cfg[1], cfg[2]]);
    let chunk = (cfg[3] as usize).max(1);
    let pixels = (W * H) as usize;

    // Parser + assembler, fed in chunks.
    let mut parser = PacketParser::new(max_packet);
    let mut asm: FrameAssembler<Vec<u16>, 64> =
        FrameAssembler::new(vec![0u16; pixels], format, policy);
    let mut delivered = 0u32;
    let mut last_index = 0u32;
    for c in stream.chunks(chunk) {
        let mut c = c;
        while !c.is_empty() {
            let used = parser.feed(c, &mut asm);
            assert!(used <= c.len());
            assert!(used > 0, "the parser made no progress");
            c = &c[used..];
            if let Some(f) = asm.take_ready() {
                delivered += 1;
                assert!(f.index >= last_index, "frame index went back");
                assert!(f.index <= asm.frames_started());
                last_index = f.index;
                assert!(f.pixels_decoded <= pixels);
                if f.complete {
                    assert_eq!(f.pixels_decoded, pixels);
                } else {
                    assert_eq!(policy, IncompletePolicy::Deliver);
                }
                let s = asm.shifts();
                assert!(s.iter().all(|&v| v < MAX_SHIFT));
                assert!(s[f.pixels_decoded..].iter().all(|&v| v == 0));
            }
        }
    }
    asm.end_of_stream(parser.at_packet_boundary());
    assert!(!asm.frame_waiting());
    if let Some(f) = asm.take_ready() {
        delivered += 1;
        assert!(f.index >= last_index, "frame index went back");
        assert!(f.pixels_decoded <= pixels);
        assert!(f.complete || policy == IncompletePolicy::Deliver);
        assert!(asm.shifts()[f.pixels_decoded..].iter().all(|&v| v == 0));
    }
    let st = asm.stats();
    assert_eq!(st.frames_complete + st.frames_incomplete, delivered);
    let ps = parser.stats();
    assert!(st.depth_packets + st.foreign_packets == ps.packets);

    // The whole driver over a replay of the same bytes.
    let config = CarmineConfig {
        intrinsics: Intrinsics::ideal(W, H, 10.0),
        format,
        incomplete: policy,
        max_packet,
        reads_per_poll: 4,
        ..CarmineConfig::CARMINE_1_09
    };
    let source = ReplaySource::new(stream, chunk);
    let Ok(mut cam) = Carmine::new(source, vec![0u16; pixels], config) else {
        panic!("a valid configuration was refused");
    };
    let mut depth = vec![0u16; pixels];
    let mut last_id = 0u32;
    // Each poll reads at least one byte; the replay ends with Disconnected.
    for _ in 0..=stream.len() {
        let _ = cam.start_capture();
        match cam.poll_capture(&mut depth) {
            Ok(Some(meta)) => {
                assert!(meta.frame_id > last_id, "a frame delivered twice");
                last_id = meta.frame_id;
                let table = cam.table().table();
                assert!(depth.iter().all(|&d| d == 0 || table.contains(&d)));
            }
            Ok(None) => {}
            Err(_) => break,
        }
    }
});
