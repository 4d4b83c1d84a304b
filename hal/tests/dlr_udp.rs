//! The DLR/HIT II driver against a fake hand on 127.0.0.1 over real UDP
//! sockets. Time is virtual (the driver takes `now`), so the watchdog is
//! tested without sleeping; only datagram delivery waits, with a generous
//! bound, never asserting on wall-clock time.
#![cfg(feature = "std")]

use gazegrasp_hal::dlr::udp::UdpTransport;
use gazegrasp_hal::dlr::{DlrConfig, DlrHand};
use gazegrasp_hal::hand::{Error as _, ErrorKind, Hand, JointTargets};
use gazegrasp_hal::time::Instant;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

const LEN: usize = 1012;

/// The fake controller box: its own socket and an independent codec.
struct FakeHand {
    socket: UdpSocket,
    driver: SocketAddr,
}

fn be_f32(b: &[u8], idx: usize) -> f32 {
    let o = 12 + 4 * idx;
    f32::from_be_bytes(b[o..o + 4].try_into().unwrap())
}

impl FakeHand {
    fn recv_command(&self) -> Vec<u8> {
        let mut buf = [0u8; 2048];
        let (n, from) = self
            .socket
            .recv_from(&mut buf)
            .expect("a command within the timeout");
        assert_eq!(from, self.driver);
        buf[..n].to_vec()
    }

    /// Drains commands, returning the last.
    fn last_command(&self) -> Vec<u8> {
        let mut last = self.recv_command();
        self.socket.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 2048];
        while let Ok((n, _)) = self.socket.recv_from(&mut buf) {
            last = buf[..n].to_vec();
        }
        self.socket.set_nonblocking(false).unwrap();
        last
    }

    /// Feedback with positions `deg` given in wire order (degrees).
    fn feedback_bytes(wire_deg: &[f32; 15], comm: f32) -> Vec<u8> {
        let mut b = vec![0u8; LEN];
        b[0..4].copy_from_slice(&7u32.to_be_bytes());
        let mut put =
            |idx: usize, v: f32| b[12 + 4 * idx..16 + 4 * idx].copy_from_slice(&v.to_be_bytes());
        for (i, &d) in wire_deg.iter().enumerate() {
            put(i, d); // position
            put(15 + i, 0.01 * i as f32); // torque
            put(30 + i, 2.0 * d); // velocity, deg/s
        }
        for f in 0..5 {
            put(45 + f, 1.0);
        }
        put(51, 1.0); // hand config: a hand is there
        put(53, comm);
        b
    }

    fn send(&self, bytes: &[u8]) {
        self.socket.send_to(bytes, self.driver).unwrap();
    }
}

fn setup() -> (DlrHand<UdpTransport>, FakeHand) {
    let fake = UdpSocket::bind("127.0.0.1:0").unwrap();
    fake.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let t = UdpTransport::bind("127.0.0.1:0".parse().unwrap(), fake.local_addr().unwrap()).unwrap();
    let driver = t.local_addr().unwrap();
    let config = DlrConfig {
        watchdog: Duration::from_millis(20),
        stiffness: [300.0; 15],
        ..DlrConfig::default()
    };
    (
        DlrHand::new(t, config),
        FakeHand {
            socket: fake,
            driver,
        },
    )
}

/// Cycles the driver at `now` until it has taken in `n` more valid datagrams
/// (delivery on loopback is quick but not synchronous).
fn cycle_until_received(hand: &mut DlrHand<UdpTransport>, now: Instant, n: u32) {
    let want = hand.stats().received + n;
    for _ in 0..100_000 {
        hand.cycle(now).unwrap();
        if hand.stats().received >= want {
            return;
        }
        std::thread::yield_now();
    }
    panic!("feedback never arrived");
}

#[test]
fn position_command_reaches_the_hand_in_wire_encoding() {
    let (mut hand, fake) = setup();
    let mut q = [0.0f32; 15];
    // Thumb: J1 +10°, J2 30°, J3 20°; index J2 beyond its limit; ring J1 −12°.
    q[0] = 10f32.to_radians();
    q[1] = 30f32.to_radians();
    q[2] = 20f32.to_radians();
    q[4] = 100f32.to_radians();
    q[9] = (-12f32).to_radians();
    let mut t = JointTargets::new(q, 1.0);
    t.velocity[5] = 50.0; // beyond 360°/s
    hand.set_targets(&t).unwrap();
    hand.cycle(Instant::from_millis(1)).unwrap();
    let c = fake.recv_command();
    assert_eq!(c.len(), LEN);
    assert_eq!(be_f32(&c, 0), 1.0, "position control on");
    for f in 0..5 {
        assert_eq!(be_f32(&c, 1 + f), 1.0, "finger {f} enabled");
    }
    let pos = |w: usize| be_f32(&c, 6 + w);
    // Thumb on the wire: J3, J2, −J1.
    assert!((pos(0) - 20.0).abs() < 1e-4);
    assert!((pos(1) - 30.0).abs() < 1e-4);
    assert!(
        (pos(2) + 10.0).abs() < 1e-4,
        "abduction sign flipped: {}",
        pos(2)
    );
    // Index J2 clamped to 85° (wire slot 3 + 1).
    assert!((pos(4) - 85.0).abs() < 1e-2, "{}", pos(4));
    // Ring J1 −12° goes out as +12° in wire slot 9 + 2.
    assert!((pos(11) - 12.0).abs() < 1e-4);
    // Stiffness from the configuration; velocities in degrees, clamped to 360.
    assert_eq!(be_f32(&c, 21), 300.0);
    assert!((be_f32(&c, 51 + 3 + 1) - 57.29578).abs() < 1e-3); // index J2: 1 rad/s
    assert!(
        (be_f32(&c, 51 + 3) - 360.0).abs() < 1e-3,
        "index J3 (DOF 5) speed clamped"
    );
    assert_eq!(be_f32(&c, 162), 0.0, "no emergency");
    // Non-finite targets are rejected and change nothing.
    let mut bad = t;
    bad.position[7] = f32::NAN;
    assert_eq!(
        hand.set_targets(&bad).unwrap_err().kind(),
        ErrorKind::InvalidTarget
    );
    hand.cycle(Instant::from_millis(2)).unwrap();
    let c2 = fake.recv_command();
    assert_eq!(&c2[12..], &c[12..], "the same targets went out");
}

#[test]
fn feedback_is_decoded_into_radians_in_joint_order() {
    let (mut hand, fake) = setup();
    hand.cycle(Instant::ZERO).unwrap();
    assert_eq!(hand.feedback().unwrap_err().kind(), ErrorKind::NoFeedback);
    let wire: [f32; 15] = std::array::from_fn(|w| w as f32);
    fake.send(&FakeHand::feedback_bytes(&wire, 0.0));
    cycle_until_received(&mut hand, Instant::from_millis(1), 1);
    let fb = hand.feedback().unwrap();
    // Joint i of finger f is wire slot f*3 + (2 - j), in degrees.
    for i in 0..15 {
        let (f, j) = (i / 3, i % 3);
        let w = f * 3 + (2 - j);
        assert!(
            (fb.position[i] - (w as f32).to_radians()).abs() < 1e-6,
            "joint {i}"
        );
        assert!((fb.velocity[i] - (2.0 * w as f32).to_radians()).abs() < 1e-6);
        assert!((fb.torque[i] - 0.01 * w as f32).abs() < 1e-6);
    }
    assert_eq!(fb.enabled, [true; 5]);
}

#[test]
fn watchdog_trips_holds_and_refuses_motion_until_reset() {
    let (mut hand, fake) = setup();
    let wire: [f32; 15] = std::array::from_fn(|w| 5.0 + w as f32);
    fake.send(&FakeHand::feedback_bytes(&wire, 0.0));
    cycle_until_received(&mut hand, Instant::from_millis(1), 1);
    let measured = hand.feedback().unwrap().position;
    hand.set_targets(&JointTargets::new([0.3; 15], 1.0))
        .unwrap();
    // The fake goes silent. 20 ms is allowed; at 22 ms the watchdog trips.
    hand.cycle(Instant::from_millis(20)).unwrap();
    let e = hand.cycle(Instant::from_millis(22)).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Watchdog);
    assert_eq!(hand.stats().watchdog_trips, 1);
    // The command sent now holds the last measured position.
    let c = fake.last_command();
    for (i, m) in measured.iter().enumerate() {
        let (f, j) = (i / 3, i % 3);
        let w = f * 3 + (2 - j);
        let sign = if j == 0 { -1.0 } else { 1.0 };
        let lo_hi = gazegrasp_hal::hand::limits(i);
        let expect = m.clamp(lo_hi.0, lo_hi.1).to_degrees() * sign;
        assert!((be_f32(&c, 6 + w) - expect).abs() < 1e-3, "joint {i}");
    }
    // Motion refused, fault reported, until reset.
    let move_err = hand
        .set_targets(&JointTargets::new([0.3; 15], 1.0))
        .unwrap_err();
    assert_eq!(move_err.kind(), ErrorKind::Watchdog);
    assert_eq!(hand.feedback().unwrap_err().kind(), ErrorKind::Watchdog);
    hand.cycle(Instant::from_millis(30)).unwrap(); // latched: no second trip
    assert_eq!(hand.stats().watchdog_trips, 1);
    hand.reset().unwrap();
    hand.set_targets(&JointTargets::new([0.3; 15], 1.0))
        .unwrap();
    // Still silent: the watchdog trips again a period after the reset.
    hand.cycle(Instant::from_millis(31)).unwrap();
    assert!(hand.cycle(Instant::from_millis(60)).is_err());
    assert_eq!(hand.stats().watchdog_trips, 2);
}

#[test]
fn corrupted_and_short_datagrams_are_counted_and_ignored() {
    let (mut hand, fake) = setup();
    let good: [f32; 15] = [10.0; 15];
    fake.send(&FakeHand::feedback_bytes(&good, 0.0));
    cycle_until_received(&mut hand, Instant::from_millis(1), 1);
    let before = hand.feedback().unwrap();
    fake.send(&[0u8; 100]); // short
    let mut long = FakeHand::feedback_bytes(&good, 0.0);
    long.push(0);
    fake.send(&long); // long
    let mut nan = FakeHand::feedback_bytes(&[40.0; 15], 0.0);
    nan[12 + 4 * 3..12 + 4 * 4].copy_from_slice(&f32::NAN.to_be_bytes());
    fake.send(&nan); // corrupt
    // A marker datagram behind them, so we know all three were processed.
    fake.send(&FakeHand::feedback_bytes(&good, 0.0));
    cycle_until_received(&mut hand, Instant::from_millis(2), 1);
    let s = hand.stats();
    assert_eq!(s.short_or_long, 2);
    assert_eq!(s.corrupt, 1);
    assert_eq!(
        hand.feedback().unwrap(),
        before,
        "bad datagrams changed nothing"
    );
    // Bad datagrams do not feed the watchdog: only they arrive for 30 ms.
    for k in 0..5 {
        fake.send(&[1u8; 50]);
        let _ = hand.cycle(Instant::from_millis(10 + 5 * k));
    }
    let _ = hand.cycle(Instant::from_millis(40));
    assert_eq!(hand.fault(), Some(ErrorKind::Watchdog));
}

#[test]
fn comm_status_codes_map_to_error_kinds() {
    for (code, kind) in [(5.0, ErrorKind::NoHand), (13.0, ErrorKind::WrongPort)] {
        let (mut hand, fake) = setup();
        fake.send(&FakeHand::feedback_bytes(&[0.0; 15], code));
        cycle_until_received(&mut hand, Instant::from_millis(1), 1);
        assert_eq!(hand.feedback().unwrap_err().kind(), kind);
        assert_eq!(
            hand.set_targets(&JointTargets::new([0.1; 15], 1.0))
                .unwrap_err()
                .kind(),
            kind
        );
        // Status back to normal: accepted again.
        fake.send(&FakeHand::feedback_bytes(&[0.0; 15], 0.0));
        cycle_until_received(&mut hand, Instant::from_millis(2), 1);
        assert!(hand.set_targets(&JointTargets::new([0.1; 15], 1.0)).is_ok());
    }
}

#[test]
fn one_command_per_period_at_1_khz() {
    let (mut hand, _fake) = setup();
    // 10 ms of cycles every 250 µs: exactly one command per millisecond.
    for k in 0..40u64 {
        let _ = hand.cycle(Instant::from_micros(k * 250));
    }
    assert_eq!(hand.stats().sent, 10);
}
