//! The DLR/HIT II feedback datagram decoder on arbitrary bytes.
//!
//! Oracles: no panic; a datagram is accepted exactly when it is
//! `PACKET_LEN` bytes and the first hand's 54 floats are finite; an accepted
//! one holds only finite values, each equal to the wire float at its
//! reversed-finger position (degrees converted to radians for positions and
//! speeds); bytes outside the header and the first hand's block do not
//! change the result.
#![no_main]

use gazegrasp_hal::dlr::protocol::{DecodeError, Feedback, HEADER_LEN, PACKET_LEN, fb, wire_index};
use gazegrasp_hal::hand::DOF;
use libfuzzer_sys::fuzz_target;

fn wire(b: &[u8], idx: usize) -> f32 {
    let o = HEADER_LEN + 4 * idx;
    f32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

fuzz_target!(|data: &[u8]| {
    // Short inputs are padded to a datagram so the fuzzer reaches the
    // decoder proper; the raw input is tried too.
    let raw = Feedback::decode(data);
    if data.len() != PACKET_LEN {
        assert_eq!(raw, Err(DecodeError::Length));
    }
    let mut b = [0u8; PACKET_LEN];
    let n = data.len().min(PACKET_LEN);
    b[..n].copy_from_slice(&data[..n]);
    let all_finite = (0..fb::BLOCK).all(|i| wire(&b, i).is_finite());
    let r = Feedback::decode(&b);
    match r {
        Err(e) => {
            assert_eq!(e, DecodeError::NonFinite);
            assert!(!all_finite);
        }
        Ok(f) => {
            assert!(all_finite);
            for i in 0..DOF {
                let w = wire_index(i);
                assert_eq!(f.position[i], wire(&b, fb::POSITION + w).to_radians());
                assert_eq!(f.torque[i], wire(&b, fb::TORQUE + w));
                assert_eq!(f.velocity[i], wire(&b, fb::VELOCITY + w).to_radians());
                assert!(f.position[i].is_finite() && f.velocity[i].is_finite());
            }
            for (k, &e) in f.enabled.iter().enumerate() {
                assert_eq!(e, wire(&b, fb::ENABLED + k) == 1.0);
            }
            assert_eq!(f.header.packet_number.to_be_bytes(), b[0..4]);
        }
    }
    // The second hand's block and the reserved floats are not read.
    let mut other = b;
    for x in other[HEADER_LEN + 4 * fb::BLOCK..].iter_mut() {
        *x = !*x;
    }
    assert_eq!(Feedback::decode(&other), r);
});
