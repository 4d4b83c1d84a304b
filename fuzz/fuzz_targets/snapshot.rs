//! Controller checkpoints (`gazegrasp_core::snapshot`, `Controller::restore`)
//! on arbitrary bytes, for a controller over the production backend
//! (`ActiveVision`) with small storage.
//!
//! The first byte picks the mode: raw snapshot bytes, or a payload that the
//! target frames with the magic, version, length and a correct CRC-32 —
//! without that, nearly every mutation dies at the checksum and the postcard
//! sections behind it are never reached. Its upper bits choose how the
//! driver below answers the restored controller's commands.
//!
//! Oracles: no panic, on any path; a refused snapshot leaves nothing behind
//! — the controller then saves exactly what a fresh controller saves; an
//! accepted one is a fixed point: saved again and restored into a second
//! fresh controller it is accepted and saves the same bytes; and the
//! accepted state is usable: driving the controller for a bounded number of
//! steps (decisions over the restored Γ, Λ and grasps, utilities,
//! p_collision) neither panics nor runs away, and it still saves and
//! restores.
#![no_main]

use std::sync::Mutex;
use std::time::Duration;

use gazegrasp_core::active::ActiveVision;
use gazegrasp_core::clock::Instant;
use gazegrasp_core::controller::{Command, Config, Controller, DeviceFault};
use gazegrasp_core::snapshot::{HEADER_LEN, MAGIC, VERSION, crc32};
use libfuzzer_sys::fuzz_target;

#[path = "../common/snapshot_store.rs"]
mod store;
use store::SEED;

/// Steps the driver runs a restored controller for.
const STEPS: usize = 24;
/// Room for any snapshot of the store's capacities.
const SAVE_BUF: usize = 1 << 20;

fn framed(payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(payload.len() + HEADER_LEN);
    f.extend_from_slice(&MAGIC);
    f.extend_from_slice(&VERSION.to_le_bytes());
    f.extend_from_slice(&[0, 0]);
    f.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    f.extend_from_slice(&crc32(0, payload).to_le_bytes());
    f.extend_from_slice(payload);
    f
}

fn save(c: &Controller<ActiveVision<'_>>, buf: &mut [u8]) -> Vec<u8> {
    let n = c.save(buf).expect("a restored controller saves");
    buf[..n].to_vec()
}

/// Runs the controller for a bounded number of steps, answering every
/// command from `answers` (bit pairs), never with a depth frame.
fn drive(c: &mut Controller<ActiveVision<'_>>, mut answers: u8) {
    let mut now = Instant::from_millis(1);
    for _ in 0..STEPS {
        while c.poll_event().is_some() {}
        now = now.saturating_add(Duration::from_millis(100));
        let Some(cmd) = c.poll_command(now) else {
            if let Some(t) = c.poll_timeout() {
                c.handle_timeout(t);
            } else if !c.is_idle() {
                break;
            }
            continue;
        };
        let a = answers & 3;
        answers = answers.rotate_right(2);
        // Inputs the controller does not expect are typed errors; ignored.
        match cmd {
            Command::MoveCamera { view, .. } => {
                let r = match a {
                    0 => Ok(()),
                    1 => Err(DeviceFault::Unreachable),
                    2 => Err(DeviceFault::Timeout),
                    _ => Err(DeviceFault::Error),
                };
                let _ = c.handle_camera_arrived(now, view, r);
            }
            Command::Capture { view } => {
                let _ = c.handle_capture_failed(now, view, DeviceFault::Timeout);
            }
            Command::Execute { .. } => {
                let r = if a == 0 {
                    Ok(())
                } else {
                    Err(DeviceFault::Error)
                };
                let _ = c.handle_execution_done(now, r);
            }
            Command::Stop => {}
        }
    }
    while c.poll_event().is_some() {}
}

/// Two controllers (A restores the input, B checks round trips), built
/// once — construction costs milliseconds — and brought back to the start
/// state before every input; and what a fresh controller saves.
struct Rig {
    a: Controller<ActiveVision<'static>>,
    b: Controller<ActiveVision<'static>>,
    fresh: Vec<u8>,
    buf: Vec<u8>,
}

impl Rig {
    fn new() -> Rig {
        let a = store::controller();
        let b = store::controller();
        let mut buf = vec![0u8; SAVE_BUF];
        let fresh = save(&a, &mut buf);
        Rig { a, b, fresh, buf }
    }
}

/// Back to the start of a trial with the default configuration and seed;
/// this must be indistinguishable from a fresh controller.
fn restart(c: &mut Controller<ActiveVision<'static>>, fresh: &[u8], buf: &mut [u8]) {
    c.set_config(Config::default())
        .expect("default configuration");
    c.reset(Instant::ZERO, SEED);
    assert!(save(c, buf) == fresh, "reset is not a fresh start");
}

/// A static, never dropped: the leaked stores stay reachable (no leak
/// report at exit).
static RIG: Mutex<Option<Rig>> = Mutex::new(None);

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let bytes = if mode & 1 == 0 {
        rest.to_vec()
    } else {
        framed(rest)
    };
    let mut guard = RIG.lock().unwrap_or_else(|e| e.into_inner());
    let Rig { a, b, fresh, buf } = guard.get_or_insert_with(Rig::new);
    {
        restart(a, fresh, buf);
        restart(b, fresh, buf);
        match a.restore(&bytes) {
            Err(_) => {
                assert!(
                    save(a, buf) == *fresh,
                    "a refused snapshot left state behind"
                );
            }
            Ok(()) => {
                let s1 = save(a, buf);
                b.restore(&s1).expect("a saved snapshot restores");
                assert!(save(b, buf) == s1, "save ∘ restore is not a fixed point");
                drive(a, mode >> 1);
                let s3 = save(a, buf);
                b.restore(&s3)
                    .expect("a driven controller's snapshot restores");
                assert!(save(b, buf) == s3, "save ∘ restore after driving");
            }
        }
    }
});
