//! The Carmine encoder against its decoders: for arbitrary shift images,
//! decode(encode(x)) == x for each PS1080 format (values ≥ 2047 are "no
//! depth" and come back as 0), the byte count stays within
//! `max_encoded_len`, and the packets of `write_frame_packets` reassemble
//! through the packet parser and frame assembler into the same frame,
//! complete. Also the shift-to-depth table's `shift_for` against `depth`.
#![no_main]

use gazegrasp_hal::carmine::encode::{encode_shifts, write_frame_packets};
use gazegrasp_hal::carmine::format::{DepthFormat, MAX_SHIFT, decode};
use gazegrasp_hal::carmine::frame::{FrameAssembler, IncompletePolicy};
use gazegrasp_hal::carmine::packet::{HEADER_LEN, PacketParser};
use gazegrasp_hal::carmine::shift::{ShiftToDepth, ShiftToDepthParams};
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;

#[derive(Arbitrary, Debug)]
struct Input {
    format: u8,
    shifts: Vec<u16>,
    max_payload: u8,
    first_id: u16,
    timestamp: u32,
    chunk: u8,
    depth: u16,
}

const FORMATS: [DepthFormat; 4] = [
    DepthFormat::Uncompressed16,
    DepthFormat::Packed11,
    DepthFormat::Packed12,
    DepthFormat::PsCompressed,
];

fuzz_target!(|inp: Input| {
    let format = FORMATS[(inp.format & 3) as usize];
    // Small values and repeats reach the delta and run codes more often.
    let shifts: Vec<u16> = inp
        .shifts
        .iter()
        .map(|&s| if s & 0x8000 != 0 { s & 0x7 } else { s })
        .collect();
    let expect: Vec<u16> = shifts
        .iter()
        .map(|&s| if s < MAX_SHIFT { s } else { 0 })
        .collect();
    let bound = format.max_encoded_len(shifts.len());
    let mut bytes = vec![0u8; bound];
    let len = encode_shifts(format, &shifts, &mut bytes).expect("max_encoded_len is enough");
    assert!(len <= bound);
    if format != DepthFormat::PsCompressed {
        assert_eq!(len, bound, "fixed-size formats are exact");
    }
    let bytes = &bytes[..len];
    let mut out = vec![0xFFFFu16; shifts.len() + 4];
    let (n, over) = decode(format, bytes, &mut out);
    assert_eq!((n, over), (shifts.len(), 0), "{format:?}");
    assert_eq!(&out[..n], &expect[..], "{format:?}");
    // Too small an output buffer is an error, not a panic or a short write.
    if len > 0 {
        let mut short = vec![0u8; len - 1];
        assert!(encode_shifts(format, &shifts, &mut short).is_err());
    }

    // Through packets, the parser and the assembler.
    if shifts.is_empty() {
        return;
    }
    let max_payload = (inp.max_payload as usize).max(1);
    let packets = bytes.len().div_ceil(max_payload).max(2);
    let mut wire = vec![0u8; bytes.len() + packets * HEADER_LEN];
    let w = write_frame_packets(bytes, inp.first_id, inp.timestamp, max_payload, &mut wire)
        .expect("room for every header");
    assert_eq!(w.len, wire.len());
    assert_eq!(w.packets as usize, packets);
    assert_eq!(w.next_id, inp.first_id.wrapping_add(packets as u16));
    let mut parser = PacketParser::new(8192);
    let mut asm: FrameAssembler<Vec<u16>, 256> =
        FrameAssembler::new(vec![0u16; shifts.len()], format, IncompletePolicy::Drop);
    let chunk = (inp.chunk as usize).max(1);
    let mut frame = None;
    for c in wire.chunks(chunk) {
        let mut c = c;
        while !c.is_empty() {
            let used = parser.feed(c, &mut asm);
            c = &c[used..];
            if let Some(f) = asm.take_ready() {
                assert!(frame.is_none(), "one frame sent, two delivered");
                frame = Some((f, asm.shifts().to_vec()));
            }
        }
    }
    // The stream ends right after the end packet: no header follows to
    // validate it, the parser's boundary does.
    assert!(frame.is_none(), "delivered before its end was validated");
    assert!(parser.at_packet_boundary());
    asm.end_of_stream(true);
    if let Some(f) = asm.take_ready() {
        frame = Some((f, asm.shifts().to_vec()));
    }
    let (f, got) = frame.expect("the frame was delivered");
    assert!(f.complete, "{:?}", asm.stats());
    assert_eq!(f.index, 1);
    assert_eq!(f.device_ticks, inp.timestamp as u64);
    assert_eq!(got, expect);

    // shift_for inverts depth on the reference table.
    let table = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).expect("reference table");
    if let Some(s) = table.shift_for(inp.depth) {
        assert!(table.depth(s) >= inp.depth);
        assert!(s == 0 || table.depth(s - 1) < inp.depth || table.depth(s - 1) == 0);
    }
});
