//! Trace events (`gazegrasp_core::controller::TraceEvent`, postcard) decoded
//! from arbitrary bytes.
//!
//! Oracles: no panic; any event that decodes re-encodes within
//! `TraceEvent::MAX_ENCODED` bytes (the buffer size every writer uses), and
//! decoding that encoding and encoding again gives the same bytes.
#![no_main]

use gazegrasp_core::controller::TraceEvent;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(ev) = TraceEvent::decode(data) else {
        return;
    };
    let mut buf = [0u8; TraceEvent::MAX_ENCODED];
    let e1 = ev
        .encode(&mut buf)
        .unwrap_or_else(|_| panic!("decoded event does not fit MAX_ENCODED: {ev:?}"))
        .to_vec();
    let again = TraceEvent::decode(&e1).expect("our own encoding is refused");
    let mut buf2 = [0u8; TraceEvent::MAX_ENCODED];
    let e2 = again.encode(&mut buf2).expect("fits").to_vec();
    assert_eq!(e1, e2, "{ev:?}");
});
