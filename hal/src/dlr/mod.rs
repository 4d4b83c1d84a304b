//! The DLR/HIT II hand driver behind [`Hand`]: the UDP protocol of
//! [`protocol`], a 1 kHz control cycle driven by the caller's clock, limits
//! enforced before anything is sent, and a feedback watchdog.
//!
//! The driver is sans-IO in time: [`DlrHand::cycle`] takes `now`, drains the
//! received datagrams (bounded), checks the watchdog, and sends one command
//! per period. Before a command leaves, every target is finite (non-finite
//! ones were rejected by [`Hand::set_targets`]), clamped to the joint limits
//! and the speed limit; the distal joint's coupling to the middle one is
//! structural (the wire carries three values per finger; [`DlrHand::set_full_targets`]
//! enforces it from a 20-joint configuration). When no valid feedback has
//! arrived for longer than [`DlrConfig::watchdog`], the driver latches a
//! [`ErrorKind::Watchdog`] fault, commands a hold at the last measured
//! position, and refuses motion until [`Hand::reset`]. Communication-status
//! codes in the feedback map to [`ErrorKind::NoHand`] and
//! [`ErrorKind::WrongPort`]. Corrupt and short datagrams are counted and
//! ignored (they do not feed the watchdog).
//!
//! The transport is a [`DatagramTransport`]; [`udp`] (feature `std`) is the
//! real one.

pub mod protocol;
#[cfg(feature = "std")]
pub mod udp;

use crate::hand::{
    DOF, ErrorKind, ErrorType, FINGERS, Hand, HandFeedback, JointTargets, Joints, MAX_VELOCITY,
    couple, limits,
};
use crate::time::Instant;
use core::time::Duration;
use protocol::{COMM_NO_HAND, COMM_WRONG_PORT, Command, Feedback, Header, PACKET_LEN};

/// Transport failures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TransportError {
    /// The socket failed.
    Io,
}

/// A datagram link to the hand's controller.
pub trait DatagramTransport {
    /// Sends one datagram.
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError>;
    /// Receives one datagram if one is waiting (never blocks); its length.
    /// Longer datagrams are truncated to `buf` (and then fail to decode).
    fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError>;
}

impl<T: DatagramTransport + ?Sized> DatagramTransport for &mut T {
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError> {
        T::send(self, datagram)
    }
    fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError> {
        T::try_recv(self, buf)
    }
}

/// Errors of the hand driver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DlrError {
    /// A device-level condition (watchdog, no hand, invalid target, …).
    Hand(ErrorKind),
    /// The transport failed.
    Transport(TransportError),
}

impl core::fmt::Display for DlrError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DlrError::Hand(k) => write!(f, "{k}"),
            DlrError::Transport(TransportError::Io) => f.write_str("hand socket failed"),
        }
    }
}

impl core::error::Error for DlrError {}

impl crate::hand::Error for DlrError {
    fn kind(&self) -> ErrorKind {
        match self {
            DlrError::Hand(k) => *k,
            DlrError::Transport(_) => ErrorKind::Communication,
        }
    }
}

/// Configuration of the driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlrConfig {
    /// Command period (1 ms: 1 kHz).
    pub period: Duration,
    /// Longest silence of the feedback before the watchdog trips.
    pub watchdog: Duration,
    /// Joint stiffness sent with every command.
    pub stiffness: Joints,
    /// Joint damping sent with every command.
    pub damping: Joints,
    /// Position gains sent with every command.
    pub kp: Joints,
    /// Speed used for holds, rad/s.
    pub hold_velocity: f32,
    /// Fingers to enable.
    pub enable: [bool; FINGERS],
    /// Datagrams drained per cycle at most.
    pub max_datagrams_per_cycle: usize,
}

impl Default for DlrConfig {
    /// 1 kHz, a 50 ms watchdog, moderate impedance (*approx.*: keep in
    /// configuration), every finger enabled.
    fn default() -> Self {
        DlrConfig {
            period: Duration::from_millis(1),
            watchdog: Duration::from_millis(50),
            stiffness: [500.0; DOF],
            damping: [0.7; DOF],
            kp: [1.0; DOF],
            hold_velocity: 0.5,
            enable: [true; FINGERS],
            max_datagrams_per_cycle: 32,
        }
    }
}

/// Counters of the driver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DlrStats {
    /// Commands sent.
    pub sent: u32,
    /// Valid feedback datagrams.
    pub received: u32,
    /// Datagrams of the wrong length, ignored.
    pub short_or_long: u32,
    /// Datagrams with non-finite values, ignored.
    pub corrupt: u32,
    /// Watchdog trips.
    pub watchdog_trips: u32,
}

/// Clamps targets to the joint and speed limits (targets must be finite).
pub fn clamp_targets(t: &JointTargets) -> JointTargets {
    JointTargets {
        position: core::array::from_fn(|i| {
            let (lo, hi) = limits(i);
            t.position[i].clamp(lo, hi)
        }),
        velocity: core::array::from_fn(|i| t.velocity[i].clamp(0.0, MAX_VELOCITY)),
    }
}

/// The DLR/HIT II driver over a datagram transport.
pub struct DlrHand<T> {
    transport: T,
    config: DlrConfig,
    targets: JointTargets,
    holding: bool,
    fault: Option<ErrorKind>,
    comm: Option<ErrorKind>,
    feedback: Option<HandFeedback>,
    /// Last valid feedback, or the start/reset instant (watchdog reference).
    last_rx: Option<Instant>,
    next_send: Option<Instant>,
    packet_number: u32,
    rx: [u8; PACKET_LEN + 1],
    stats: DlrStats,
}

impl<T: DatagramTransport> DlrHand<T> {
    /// A driver that holds the open hand until told otherwise.
    pub fn new(transport: T, config: DlrConfig) -> DlrHand<T> {
        DlrHand {
            transport,
            config,
            targets: JointTargets::new([0.0; DOF], config.hold_velocity),
            holding: true,
            fault: None,
            comm: None,
            feedback: None,
            last_rx: None,
            next_send: None,
            packet_number: 0,
            rx: [0; PACKET_LEN + 1],
            stats: DlrStats::default(),
        }
    }

    /// The counters.
    pub fn stats(&self) -> DlrStats {
        self.stats
    }

    /// The targets the next command carries (clamped).
    pub fn commanded(&self) -> &JointTargets {
        &self.targets
    }

    /// True while the driver holds position (after [`Hand::hold`], a reset
    /// or a watchdog trip, until the next accepted [`Hand::set_targets`]).
    pub fn is_holding(&self) -> bool {
        self.holding
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<ErrorKind> {
        self.fault.or(self.comm)
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Sets targets from a full 20-joint configuration: the coupling J4 = J3
    /// is enforced by commanding J3 (J4 is ignored).
    pub fn set_full_targets(
        &mut self,
        full: &crate::hand::FullJoints,
        speed: f32,
    ) -> Result<(), DlrError> {
        self.set_targets(&JointTargets::new(couple(full), speed))
    }

    fn hold_here(&mut self) {
        let at = self
            .feedback
            .map(|f| f.position)
            .unwrap_or(self.targets.position);
        self.targets = clamp_targets(&JointTargets::new(at, self.config.hold_velocity));
        self.holding = true;
    }

    /// One control cycle at `now`: drain feedback, run the watchdog, send a
    /// command when the period has elapsed. Bounded work. Returns the fault
    /// raised in this cycle, if any, as an error.
    pub fn cycle(&mut self, now: Instant) -> Result<(), DlrError> {
        let reference = *self.last_rx.get_or_insert(now);
        let mut reference = reference;
        for _ in 0..self.config.max_datagrams_per_cycle.max(1) {
            let Some(n) = self
                .transport
                .try_recv(&mut self.rx)
                .map_err(DlrError::Transport)?
            else {
                break;
            };
            match Feedback::decode(&self.rx[..n]) {
                Ok(f) => {
                    self.stats.received += 1;
                    reference = now;
                    self.last_rx = Some(now);
                    self.comm = match f.comm_status {
                        COMM_NO_HAND => Some(ErrorKind::NoHand),
                        COMM_WRONG_PORT => Some(ErrorKind::WrongPort),
                        _ if f.config[0] == 0 => Some(ErrorKind::NoHand),
                        _ => None,
                    };
                    self.feedback = Some(HandFeedback {
                        position: f.position,
                        velocity: f.velocity,
                        torque: f.torque,
                        enabled: f.enabled,
                    });
                }
                Err(protocol::DecodeError::Length) => self.stats.short_or_long += 1,
                Err(protocol::DecodeError::NonFinite) => self.stats.corrupt += 1,
            }
        }
        let mut raised = None;
        if self.fault.is_none() && now.saturating_duration_since(reference) > self.config.watchdog {
            self.fault = Some(ErrorKind::Watchdog);
            self.stats.watchdog_trips += 1;
            self.hold_here();
            raised = Some(ErrorKind::Watchdog);
            log::warn!("dlr: no feedback for {:?}; holding", self.config.watchdog);
        }
        let due = self.next_send.is_none_or(|t| now >= t);
        if due {
            self.send_command()?;
            let next = self
                .next_send
                .unwrap_or(now)
                .saturating_add(self.config.period);
            // Never burst to catch up: at most one command per call.
            self.next_send = Some(if next <= now {
                now.saturating_add(self.config.period)
            } else {
                next
            });
        }
        match raised {
            Some(k) => Err(DlrError::Hand(k)),
            None => Ok(()),
        }
    }

    fn send_command(&mut self) -> Result<(), DlrError> {
        let c = Command {
            header: Header {
                packet_number: self.packet_number,
                packet_id: 0,
                status: 0,
            },
            mode: 1.0,
            enable: self.config.enable,
            position: self.targets.position,
            stiffness: self.config.stiffness,
            damping: self.config.damping,
            velocity: self.targets.velocity,
            kp: self.config.kp,
            emergency: false,
        };
        self.packet_number = self.packet_number.wrapping_add(1);
        self.transport
            .send(&c.encode())
            .map_err(DlrError::Transport)?;
        self.stats.sent += 1;
        Ok(())
    }
}

impl<T> ErrorType for DlrHand<T> {
    type Error = DlrError;
}

impl<T: DatagramTransport> Hand for DlrHand<T> {
    fn set_targets(&mut self, targets: &JointTargets) -> Result<(), Self::Error> {
        if let Some(k) = self.fault() {
            return Err(DlrError::Hand(k));
        }
        if !targets.is_valid() {
            return Err(DlrError::Hand(ErrorKind::InvalidTarget));
        }
        self.targets = clamp_targets(targets);
        self.holding = false;
        Ok(())
    }

    fn hold(&mut self) -> Result<(), Self::Error> {
        self.hold_here();
        Ok(())
    }

    fn feedback(&mut self) -> Result<HandFeedback, Self::Error> {
        if let Some(k) = self.fault() {
            return Err(DlrError::Hand(k));
        }
        self.feedback.ok_or(DlrError::Hand(ErrorKind::NoFeedback))
    }

    fn reset(&mut self) -> Result<(), Self::Error> {
        self.fault = None;
        // The watchdog restarts from the next cycle.
        self.last_rx = None;
        self.hold_here();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A transport that records what is sent and never receives.
    #[derive(Default)]
    struct Sink {
        sent: heapless::Vec<[u8; PACKET_LEN], 4>,
    }

    impl DatagramTransport for Sink {
        fn send(&mut self, d: &[u8]) -> Result<(), TransportError> {
            let mut b = [0u8; PACKET_LEN];
            b.copy_from_slice(d);
            let _ = self.sent.push(b);
            Ok(())
        }
        fn try_recv(&mut self, _: &mut [u8]) -> Result<Option<usize>, TransportError> {
            Ok(None)
        }
    }

    #[test]
    fn full_targets_enforce_the_coupling() {
        let mut hand = DlrHand::new(Sink::default(), DlrConfig::default());
        let mut full = [[0.0f32; 4]; 5];
        full[2] = [0.1, 0.5, 0.4, 0.9]; // middle finger, J4 ≠ J3
        hand.set_full_targets(&full, 1.0).unwrap();
        assert!(!hand.is_holding());
        let t = hand.commanded();
        assert_eq!(
            &t.position[6..9],
            &[0.1, 0.5, 0.4],
            "J3 commanded, J4 follows it"
        );
        hand.cycle(Instant::ZERO).unwrap();
        let c = &hand.transport_mut().sent[0];
        let middle_j3_deg =
            f32::from_be_bytes(c[12 + 4 * (6 + 6)..12 + 4 * (6 + 7)].try_into().unwrap());
        assert!((middle_j3_deg - 0.4f32.to_degrees()).abs() < 1e-4);
        hand.hold().unwrap();
        assert!(hand.is_holding());
    }

    #[test]
    fn clamping_to_joint_and_speed_limits() {
        let mut p = [0.0; DOF];
        p[0] = 1.0; // thumb abduction beyond +15°
        p[1] = -0.5; // proximal below 0
        p[5] = 2.0; // index middle beyond 65°
        p[9] = -0.3; // ring abduction beyond −15°
        p[4] = 0.7; // inside
        let mut v = [1.0; DOF];
        v[3] = 100.0;
        let c = clamp_targets(&JointTargets {
            position: p,
            velocity: v,
        });
        assert_eq!(c.position[0], 0.2618);
        assert_eq!(c.position[1], 0.0);
        assert_eq!(c.position[5], 1.1345);
        assert_eq!(c.position[9], -0.2618);
        assert_eq!(c.position[4], 0.7);
        assert_eq!(c.velocity[3], MAX_VELOCITY);
        assert_eq!(c.velocity[2], 1.0);
    }
}
