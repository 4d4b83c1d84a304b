//! The PS1080 shift decoders (16-bit, packed 11-bit, packed 12-bit,
//! PS-compressed) on arbitrary bytes.
//!
//! Oracles: no panic; every shift is "no depth" (0) or below `MAX_SHIFT`;
//! written + overflowed values equal what an unbounded buffer receives; and
//! feeding the bytes in arbitrary chunks gives exactly the values, count and
//! end state of one whole call (packets end mid-value in the real stream).
#![no_main]

use gazegrasp_hal::carmine::format::{DepthFormat, MAX_SHIFT, ShiftDecoder, ShiftSink, decode};
use libfuzzer_sys::fuzz_target;

const FORMATS: [DepthFormat; 4] = [
    DepthFormat::Uncompressed16,
    DepthFormat::Packed11,
    DepthFormat::Packed12,
    DepthFormat::PsCompressed,
];

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let Some((&cut, bytes)) = rest.split_first() else {
        return;
    };
    let format = FORMATS[(sel & 3) as usize];
    // Worst case: PS runs give 16 values per byte.
    let cap = 16 * bytes.len() + 1;
    let mut whole = vec![0xFFFFu16; cap];
    let (n, over) = decode(format, bytes, &mut whole);
    assert_eq!(over, 0, "{format:?}: the unbounded buffer overflowed");
    assert!(whole[..n].iter().all(|&s| s < MAX_SHIFT), "{format:?}");
    assert!(
        whole[n..].iter().all(|&s| s == 0xFFFF),
        "{format:?} wrote past its count"
    );
    match format {
        DepthFormat::Uncompressed16 => assert_eq!(n, bytes.len() / 2),
        DepthFormat::Packed11 => assert_eq!(n, bytes.len() * 8 / 11),
        DepthFormat::Packed12 => assert_eq!(n, bytes.len() * 8 / 12),
        DepthFormat::PsCompressed => assert!(n <= 16 * bytes.len()),
    }

    // A small buffer: the first values are written, the rest counted.
    let small = (cut as usize).min(n);
    let mut part = vec![0xFFFFu16; small];
    let (m, over) = decode(format, bytes, &mut part);
    assert_eq!((m, m + over), (small, n), "{format:?}");
    assert_eq!(part[..], whole[..small]);

    // Chunked: split points taken from the cut byte and the data itself.
    let mut d = ShiftDecoder::new(format);
    let mut chunked = vec![0xFFFFu16; cap];
    let mut sink = ShiftSink::new(&mut chunked, 0);
    let mut i = 0;
    let mut step = (cut as usize % 7) + 1;
    while i < bytes.len() {
        let j = (i + step).min(bytes.len());
        d.feed(&bytes[i..j], &mut sink);
        step = (bytes[i] as usize % 5) + (cut as usize % 3) + 1;
        i = j;
    }
    assert_eq!((sink.pos(), sink.overflow()), (n, 0), "{format:?}");
    assert_eq!(chunked, whole, "{format:?}");
    let mut d_whole = ShiftDecoder::new(format);
    let mut sink = ShiftSink::new(&mut whole, 0);
    d_whole.feed(bytes, &mut sink);
    assert_eq!(d.at_boundary(), d_whole.at_boundary(), "{format:?}");
});
