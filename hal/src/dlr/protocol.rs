//! The DLR/HIT II hand's UDP datagrams (DOMAIN.md, after Golem's driver).
//!
//! Every datagram is a 12-byte header — packet number, packet id, status,
//! three big-endian `u32` — then 250 big-endian `f32` (1000 bytes).
//!
//! Command (float index): per hand a block of 81 — control mode (1 =
//! position control on), enable ×5, position ×15, stiffness ×15,
//! damping ×15, velocity ×15, Kp ×15 — the block again for a second hand,
//! then the emergency flag (1 = stop), then reserved zeros.
//!
//! Feedback: per hand a block of 54 — position ×15, torque ×15,
//! velocity ×15, enabled ×5, brake status, hand config ×2, comm status
//! (5 = no hand, 13 = wrong port) — a second-hand copy, then reserved.
//!
//! Angles and speeds travel in degrees. On the wire each finger's three
//! values are in reverse order (J3, J2, J1), and the commanded abduction J1
//! has its sign flipped (the measured one does not). Flags are 0.0 / 1.0.
//! Encoding and decoding are pure functions on byte arrays, no I/O.
//!
//! The float offsets below follow DOMAIN.md's field order with no padding;
//! Golem's packet structs themselves could not be checked, so the offsets
//! are named constants ([`cmd`], [`fb`]) to adjust in one place if a real
//! controller disagrees. The joint mapping, degrees and the abduction sign
//! flip match Golem's driver code.

use crate::hand::{DOF, DOF_PER_FINGER, FINGERS, Joints};

/// Header bytes.
pub const HEADER_LEN: usize = 12;
/// Floats after the header.
pub const FLOATS: usize = 250;
/// Datagram length.
pub const PACKET_LEN: usize = HEADER_LEN + 4 * FLOATS;

/// Command block of one hand, float offsets.
pub mod cmd {
    /// Control mode.
    pub const MODE: usize = 0;
    /// Enable flags, one per finger.
    pub const ENABLE: usize = 1;
    /// Target positions, degrees.
    pub const POSITION: usize = 6;
    /// Joint stiffness.
    pub const STIFFNESS: usize = 21;
    /// Joint damping.
    pub const DAMPING: usize = 36;
    /// Largest speeds, degrees per second.
    pub const VELOCITY: usize = 51;
    /// Position gains.
    pub const KP: usize = 66;
    /// Floats per hand.
    pub const BLOCK: usize = 81;
    /// The emergency flag, after both hands.
    pub const EMERGENCY: usize = 2 * BLOCK;
}

/// Feedback block of one hand, float offsets.
pub mod fb {
    /// Measured positions, degrees.
    pub const POSITION: usize = 0;
    /// Measured torques.
    pub const TORQUE: usize = 15;
    /// Measured speeds, degrees per second.
    pub const VELOCITY: usize = 30;
    /// Enabled flags, one per finger.
    pub const ENABLED: usize = 45;
    /// Brake status.
    pub const BRAKE: usize = 50;
    /// Hand configuration (2 values; 0 = no hand).
    pub const CONFIG: usize = 51;
    /// Communication status.
    pub const COMM: usize = 53;
    /// Floats per hand.
    pub const BLOCK: usize = 54;
}

/// Communication status: no hand connected.
pub const COMM_NO_HAND: i32 = 5;
/// Communication status: the hand is connected to the wrong port.
pub const COMM_WRONG_PORT: i32 = 13;

/// The datagram header.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// Packet counter.
    pub packet_number: u32,
    /// Packet id.
    pub packet_id: u32,
    /// Status word.
    pub status: u32,
}

/// The wire position of DOF `i` of [`Joints`] (finger order kept, the three
/// values of a finger reversed).
pub const fn wire_index(i: usize) -> usize {
    let (f, j) = (i / DOF_PER_FINGER, i % DOF_PER_FINGER);
    f * DOF_PER_FINGER + (DOF_PER_FINGER - 1 - j)
}

/// A command for the first hand (the second-hand block is sent as zeros).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// The header.
    pub header: Header,
    /// Control mode (1 = position control on).
    pub mode: f32,
    /// Finger enables.
    pub enable: [bool; FINGERS],
    /// Targets, radians, [`Joints`] order.
    pub position: Joints,
    /// Stiffness per joint.
    pub stiffness: Joints,
    /// Damping per joint.
    pub damping: Joints,
    /// Largest speeds, rad/s.
    pub velocity: Joints,
    /// Position gains.
    pub kp: Joints,
    /// Emergency stop.
    pub emergency: bool,
}

fn put(buf: &mut [u8; PACKET_LEN], idx: usize, v: f32) {
    let o = HEADER_LEN + 4 * idx;
    buf[o..o + 4].copy_from_slice(&v.to_be_bytes());
}

fn get(buf: &[u8], idx: usize) -> f32 {
    let o = HEADER_LEN + 4 * idx;
    f32::from_be_bytes([buf[o], buf[o + 1], buf[o + 2], buf[o + 3]])
}

fn flag(b: bool) -> f32 {
    if b { 1.0 } else { 0.0 }
}

impl Command {
    /// The datagram.
    pub fn encode(&self) -> [u8; PACKET_LEN] {
        let mut b = [0u8; PACKET_LEN];
        b[0..4].copy_from_slice(&self.header.packet_number.to_be_bytes());
        b[4..8].copy_from_slice(&self.header.packet_id.to_be_bytes());
        b[8..12].copy_from_slice(&self.header.status.to_be_bytes());
        put(&mut b, cmd::MODE, self.mode);
        for (f, &e) in self.enable.iter().enumerate() {
            put(&mut b, cmd::ENABLE + f, flag(e));
        }
        for i in 0..DOF {
            let w = wire_index(i);
            let mut deg = self.position[i].to_degrees();
            if i % DOF_PER_FINGER == 0 {
                deg = -deg;
            }
            put(&mut b, cmd::POSITION + w, deg);
            put(&mut b, cmd::STIFFNESS + w, self.stiffness[i]);
            put(&mut b, cmd::DAMPING + w, self.damping[i]);
            put(&mut b, cmd::VELOCITY + w, self.velocity[i].to_degrees());
            put(&mut b, cmd::KP + w, self.kp[i]);
        }
        put(&mut b, cmd::EMERGENCY, flag(self.emergency));
        b
    }
}

/// Decoded feedback of the first hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// The header.
    pub header: Header,
    /// Positions, radians, [`Joints`] order.
    pub position: Joints,
    /// Torques, [`Joints`] order.
    pub torque: Joints,
    /// Speeds, rad/s, [`Joints`] order.
    pub velocity: Joints,
    /// Finger enabled flags.
    pub enabled: [bool; FINGERS],
    /// Brake status (rounded).
    pub brake: i32,
    /// Hand configuration (rounded).
    pub config: [i32; 2],
    /// Communication status (rounded).
    pub comm_status: i32,
}

/// Why a datagram was not accepted as feedback.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Not [`PACKET_LEN`] bytes.
    Length,
    /// A value of the first hand's block is NaN or infinite.
    NonFinite,
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            DecodeError::Length => "hand datagram has the wrong length",
            DecodeError::NonFinite => "hand datagram holds a non-finite value",
        })
    }
}

impl core::error::Error for DecodeError {}

impl Feedback {
    /// Decodes a feedback datagram.
    pub fn decode(b: &[u8]) -> Result<Feedback, DecodeError> {
        if b.len() != PACKET_LEN {
            return Err(DecodeError::Length);
        }
        if (0..fb::BLOCK).any(|i| !get(b, i).is_finite()) {
            return Err(DecodeError::NonFinite);
        }
        let word = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let joints = |base: usize, to_rad: bool| -> Joints {
            core::array::from_fn(|i| {
                let v = get(b, base + wire_index(i));
                if to_rad { v.to_radians() } else { v }
            })
        };
        let round = |v: f32| libm::roundf(v) as i32;
        Ok(Feedback {
            header: Header {
                packet_number: word(0),
                packet_id: word(4),
                status: word(8),
            },
            position: joints(fb::POSITION, true),
            torque: joints(fb::TORQUE, false),
            velocity: joints(fb::VELOCITY, true),
            enabled: core::array::from_fn(|f| get(b, fb::ENABLED + f) == 1.0),
            brake: round(get(b, fb::BRAKE)),
            config: [round(get(b, fb::CONFIG)), round(get(b, fb::CONFIG + 1))],
            comm_status: round(get(b, fb::COMM)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_index_reverses_within_a_finger() {
        assert_eq!([wire_index(0), wire_index(1), wire_index(2)], [2, 1, 0]);
        assert_eq!(
            [wire_index(12), wire_index(13), wire_index(14)],
            [14, 13, 12]
        );
        let mut seen = [false; DOF];
        for i in 0..DOF {
            seen[wire_index(i)] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn random_datagrams_decode_or_are_rejected() {
        let mut rng = gazegrasp_core::rng::Prng::new(3);
        let mut b = [0u8; PACKET_LEN];
        let (mut ok, mut bad) = (0, 0);
        for _ in 0..2000 {
            b.iter_mut().for_each(|x| *x = rng.next_u32() as u8);
            match Feedback::decode(&b) {
                Ok(f) => {
                    ok += 1;
                    assert!(f.position.iter().all(|p| p.is_finite()));
                }
                Err(e) => {
                    bad += 1;
                    assert_eq!(e, DecodeError::NonFinite);
                }
            }
        }
        // Random floats are NaN/inf with probability 1/256 each; 54 of them.
        assert!(ok > 0 && bad > 0, "{ok} {bad}");
        assert_eq!(
            Feedback::decode(&b[..PACKET_LEN - 1]),
            Err(DecodeError::Length)
        );
    }

    #[test]
    fn command_round_trip_through_the_wire_layout() {
        let position: Joints = core::array::from_fn(|i| 0.01 * i as f32);
        let c = Command {
            header: Header {
                packet_number: 9,
                packet_id: 1,
                status: 2,
            },
            mode: 1.0,
            enable: [true, false, true, false, true],
            position,
            stiffness: [3.0; DOF],
            damping: [0.5; DOF],
            velocity: [1.0; DOF],
            kp: [2.0; DOF],
            emergency: true,
        };
        let b = c.encode();
        assert_eq!(&b[0..4], &9u32.to_be_bytes());
        assert_eq!(get(&b, cmd::ENABLE + 1), 0.0);
        assert_eq!(get(&b, cmd::EMERGENCY), 1.0);
        for (i, p) in position.iter().enumerate() {
            let sign = if i % 3 == 0 { -1.0 } else { 1.0 };
            let w = get(&b, cmd::POSITION + wire_index(i));
            assert!((w - sign * p.to_degrees()).abs() < 1e-5);
        }
        // Second-hand block and reserved words are zero.
        assert!((cmd::BLOCK..cmd::EMERGENCY).all(|k| get(&b, k) == 0.0));
        assert!((cmd::EMERGENCY + 1..FLOATS).all(|k| get(&b, k) == 0.0));
    }

    #[test]
    fn layout_fits_in_250_floats() {
        const { assert!(cmd::EMERGENCY < FLOATS) };
        const { assert!(2 * fb::BLOCK <= FLOATS) };
        assert_eq!(PACKET_LEN, 1012);
    }
}
