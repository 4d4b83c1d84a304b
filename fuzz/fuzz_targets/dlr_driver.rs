//! The DLR/HIT II driver fed arbitrary datagrams (as a hostile or broken
//! controller would send), interleaved with cycles, targets, holds and
//! resets.
//!
//! Oracles (besides no panic): every command the driver sends is a
//! `PACKET_LEN` datagram whose positions are finite and inside the joint
//! limits and whose speeds are in [0, MAX_VELOCITY], whatever the feedback
//! said; at most one command per cycle; a latched fault refuses targets.
#![no_main]

use core::time::Duration;
use std::collections::VecDeque;

use gazegrasp_hal::dlr::protocol::{HEADER_LEN, PACKET_LEN, cmd, wire_index};
use gazegrasp_hal::dlr::{DatagramTransport, DlrConfig, DlrHand, TransportError};
use gazegrasp_hal::hand::{DOF, DOF_PER_FINGER, Hand, JointTargets, MAX_VELOCITY, limits};
use gazegrasp_hal::time::Instant;
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;

#[derive(Arbitrary, Debug)]
enum Op {
    /// A datagram arrives: the bytes, over a feedback-shaped base (all
    /// zeros, config 1) so that mutations reach the accepted path.
    Datagram {
        patch: Vec<(u16, u8)>,
        len: Option<u16>,
    },
    /// The socket fails once.
    RecvError,
    /// A cycle after this many microseconds.
    Cycle(u16),
    /// The caller sets targets.
    Targets([f32; DOF], f32),
    /// The caller holds.
    Hold,
    /// The caller resets.
    Reset,
}

#[derive(Default)]
struct Fake {
    inbox: VecDeque<Result<Vec<u8>, TransportError>>,
    sent: Vec<Vec<u8>>,
}

impl DatagramTransport for Fake {
    fn send(&mut self, d: &[u8]) -> Result<(), TransportError> {
        self.sent.push(d.to_vec());
        Ok(())
    }
    fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError> {
        match self.inbox.pop_front() {
            None => Ok(None),
            Some(Err(e)) => Err(e),
            Some(Ok(d)) => {
                let n = d.len().min(buf.len());
                buf[..n].copy_from_slice(&d[..n]);
                Ok(Some(n))
            }
        }
    }
}

fn wire(b: &[u8], idx: usize) -> f32 {
    let o = HEADER_LEN + 4 * idx;
    f32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

fn check_command(b: &[u8]) {
    assert_eq!(b.len(), PACKET_LEN);
    for i in 0..DOF {
        let w = wire_index(i);
        let mut deg = wire(b, cmd::POSITION + w);
        if i % DOF_PER_FINGER == 0 {
            deg = -deg;
        }
        let rad = deg.to_radians();
        let (lo, hi) = limits(i);
        assert!(rad.is_finite(), "joint {i}: {deg}°");
        // Degrees there and back lose an ulp or two.
        assert!(
            rad >= lo - 1e-5 && rad <= hi + 1e-5,
            "joint {i}: {rad} not in [{lo}, {hi}]"
        );
        let v = wire(b, cmd::VELOCITY + w).to_radians();
        assert!(v >= 0.0 && v <= MAX_VELOCITY + 1e-5, "joint {i}: speed {v}");
    }
}

fuzz_target!(|ops: Vec<Op>| {
    let mut hand = DlrHand::new(Fake::default(), DlrConfig::default());
    let mut now = Instant::ZERO;
    for op in ops.iter().take(64) {
        match op {
            Op::Datagram { patch, len } => {
                let mut d = vec![0u8; PACKET_LEN + 1];
                // Feedback config[0] = 1.0: a hand is connected.
                let o = HEADER_LEN + 4 * 51;
                d[o..o + 4].copy_from_slice(&1.0f32.to_be_bytes());
                for &(at, b) in patch.iter().take(32) {
                    let at = at as usize % d.len();
                    d[at] = b;
                }
                d.truncate(len.map_or(PACKET_LEN, |l| l as usize % (PACKET_LEN + 2)));
                hand.transport_mut().inbox.push_back(Ok(d));
            }
            Op::RecvError => hand
                .transport_mut()
                .inbox
                .push_back(Err(TransportError::Io)),
            Op::Cycle(us) => {
                now = now.saturating_add(Duration::from_micros(*us as u64));
                let before = hand.transport_mut().sent.len();
                let _ = hand.cycle(now);
                let after = hand.transport_mut().sent.len();
                assert!(after - before <= 1, "a burst of commands");
                if let Some(c) = hand.transport_mut().sent.last() {
                    check_command(c);
                }
            }
            Op::Targets(p, speed) => {
                let faulted = hand.fault().is_some();
                let r = hand.set_targets(&JointTargets::new(*p, *speed));
                if faulted {
                    assert!(r.is_err(), "targets accepted under a fault");
                }
            }
            Op::Hold => {
                let _ = hand.hold();
            }
            Op::Reset => {
                let _ = hand.reset();
            }
        }
        let t = hand.commanded();
        for i in 0..DOF {
            let (lo, hi) = limits(i);
            assert!(t.position[i] >= lo && t.position[i] <= hi, "{t:?}");
            assert!(
                t.velocity[i] >= 0.0 && t.velocity[i] <= MAX_VELOCITY,
                "{t:?}"
            );
        }
    }
});
