//! A fake DLR/HIT II controller box on a UDP socket: a thread that answers
//! every command datagram with a feedback datagram, moves its joints towards
//! the commanded positions at the commanded speeds (one command period per
//! command), and logs what it received.
//!
//! Its codec is written from DOMAIN.md's layout, independently of the hal's
//! `dlr::protocol`: the 12-byte header and 250 big-endian floats; the command
//! block (mode, enable ×5, position ×15, stiffness ×15, damping ×15,
//! velocity ×15, Kp ×15, then after both hands' blocks the emergency flag);
//! the feedback block (position ×15, torque ×15, velocity ×15, enabled ×5,
//! brake, config ×2, comm status). Values stay in *wire order and units*
//! (degrees, each finger's joints reversed, the commanded abduction
//! sign-flipped): the fake turns a commanded abduction back into the
//! measured sign, and the log keeps the raw wire values for tests to check.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// Datagram length.
pub const LEN: usize = 12 + 4 * 250;
/// Float index of the control mode.
pub const MODE: usize = 0;
/// Float index of the enables.
pub const ENABLE: usize = 1;
/// Float index of the positions.
pub const POSITION: usize = 6;
/// Float index of the stiffnesses.
pub const STIFFNESS: usize = 21;
/// Float index of the dampings.
pub const DAMPING: usize = 36;
/// Float index of the speeds.
pub const VELOCITY: usize = 51;
/// Float index of the gains.
pub const KP: usize = 66;
/// Float index of the emergency flag.
pub const EMERGENCY: usize = 2 * 81;

/// One command as it travelled: wire order, wire units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WireCommand {
    /// Control mode.
    pub mode: f32,
    /// Finger enables.
    pub enable: [f32; 5],
    /// Positions, degrees.
    pub position: [f32; 15],
    /// Stiffnesses.
    pub stiffness: [f32; 15],
    /// Dampings.
    pub damping: [f32; 15],
    /// Speeds, degrees per second.
    pub velocity: [f32; 15],
    /// Gains.
    pub kp: [f32; 15],
    /// Emergency flag.
    pub emergency: f32,
}

fn float(b: &[u8], idx: usize) -> f32 {
    let o = 12 + 4 * idx;
    f32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

impl WireCommand {
    /// Decodes a command datagram (`LEN` bytes).
    pub fn decode(b: &[u8]) -> Option<WireCommand> {
        if b.len() != LEN {
            return None;
        }
        let block = |base: usize| -> [f32; 15] { std::array::from_fn(|w| float(b, base + w)) };
        Some(WireCommand {
            mode: float(b, MODE),
            enable: std::array::from_fn(|f| float(b, ENABLE + f)),
            position: block(POSITION),
            stiffness: block(STIFFNESS),
            damping: block(DAMPING),
            velocity: block(VELOCITY),
            kp: block(KP),
            emergency: float(b, EMERGENCY),
        })
    }
}

/// A run of identical consecutive commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandRun {
    /// Packet number of the first.
    pub first_packet: u32,
    /// How many.
    pub count: u32,
    /// The command.
    pub command: WireCommand,
}

/// What the fake received.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FakeLog {
    /// Datagrams received.
    pub datagrams: u64,
    /// Datagrams of the wrong length (not answered).
    pub bad_length: u64,
    /// Commands whose packet number did not follow the previous one.
    pub packet_gaps: u64,
    /// Every command, runs of identical ones collapsed.
    pub runs: Vec<CommandRun>,
    /// The address the commands came from.
    pub driver: Option<SocketAddr>,
}

impl FakeLog {
    /// Commands received.
    pub fn commands(&self) -> u64 {
        self.runs.iter().map(|r| r.count as u64).sum()
    }
}

struct Joints {
    /// Measured positions, wire order, degrees (abduction not flipped).
    position: [f32; 15],
    velocity: [f32; 15],
}

/// True for the wire slots that carry a finger's abduction (J1, the last of
/// each reversed triple).
pub fn is_abduction_slot(w: usize) -> bool {
    w % 3 == 2
}

impl Joints {
    fn step(&mut self, c: &WireCommand, dt: f32) {
        for w in 0..15 {
            let target = if is_abduction_slot(w) {
                -c.position[w]
            } else {
                c.position[w]
            };
            let max = c.velocity[w].abs() * dt;
            let d = (target - self.position[w]).clamp(-max, max);
            self.position[w] += d;
            self.velocity[w] = d / dt;
        }
    }

    fn feedback(&self, packet: u32, enable: &[f32; 5]) -> [u8; LEN] {
        let mut b = [0u8; LEN];
        b[0..4].copy_from_slice(&packet.to_be_bytes());
        let mut put = |idx: usize, v: f32| {
            let o = 12 + 4 * idx;
            b[o..o + 4].copy_from_slice(&v.to_be_bytes());
        };
        for w in 0..15 {
            put(w, self.position[w]);
            put(15 + w, 0.0);
            put(30 + w, self.velocity[w]);
        }
        for (f, e) in enable.iter().enumerate() {
            put(45 + f, *e);
        }
        put(50, 0.0); // brake released
        put(51, 1.0); // hand configuration: a hand is connected
        put(52, 0.0);
        put(53, 0.0); // comm status: fine
        b
    }
}

/// The fake hand: a thread serving one socket. Stops when dropped.
pub struct FakeHand {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<FakeLog>>,
    thread: Option<JoinHandle<()>>,
}

impl FakeHand {
    /// Binds `addr` and starts answering; each command moves the joints by
    /// one `period` at the commanded speeds.
    pub fn spawn(addr: SocketAddr, period: Duration) -> std::io::Result<FakeHand> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_read_timeout(Some(Duration::from_millis(20)))?;
        let addr = socket.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let log = Arc::new(Mutex::new(FakeLog::default()));
        let (s, l) = (stop.clone(), log.clone());
        let dt = period.as_secs_f32().max(1e-6);
        let thread = std::thread::Builder::new()
            .name("fake-hand".into())
            .spawn(move || serve(&socket, &s, &l, dt))?;
        Ok(FakeHand {
            addr,
            stop,
            log,
            thread: Some(thread),
        })
    }

    /// The fake's address (send commands here).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A copy of the log so far.
    pub fn log(&self) -> FakeLog {
        match self.log.lock() {
            Ok(l) => l.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }
}

impl Drop for FakeHand {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(socket: &UdpSocket, stop: &AtomicBool, log: &Mutex<FakeLog>, dt: f32) {
    let mut joints = Joints {
        position: [0.0; 15],
        velocity: [0.0; 15],
    };
    let mut buf = [0u8; 2048];
    let mut last_packet: Option<u32> = None;
    while !stop.load(Ordering::SeqCst) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(e) => {
                log::warn!("fake hand: receive failed: {e}");
                continue;
            }
        };
        let mut l = match log.lock() {
            Ok(l) => l,
            Err(p) => p.into_inner(),
        };
        l.datagrams += 1;
        let Some(c) = WireCommand::decode(&buf[..n]) else {
            l.bad_length += 1;
            continue;
        };
        let packet = u32::from_be_bytes([buf[0], buf[1], buf[2], buf[3]]);
        if last_packet.is_some_and(|p| p.wrapping_add(1) != packet) {
            l.packet_gaps += 1;
        }
        last_packet = Some(packet);
        l.driver = Some(from);
        match l.runs.last_mut() {
            Some(r) if r.command == c => r.count += 1,
            _ => l.runs.push(CommandRun {
                first_packet: packet,
                count: 1,
                command: c,
            }),
        }
        drop(l);
        joints.step(&c, dt);
        let reply = joints.feedback(packet, &c.enable);
        if let Err(e) = socket.send_to(&reply, from) {
            log::warn!("fake hand: send failed: {e}");
        }
    }
}
