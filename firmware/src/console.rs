//! The serial console session: the core's line protocol
//! ([`gazegrasp_core::console`]) served over any byte stream (stdin/stdout,
//! a serial port, a pipe in a test) on a simulated trial.
//!
//! The firmware handles what the core leaves to it: `step` and `run` advance
//! the [`Trial`] one controller input at a time, `trace on` prints every
//! trace event as a JSON line after `trace `, `reset [SEED]` rebuilds the
//! trial (scene jitter and noise follow the seed), `stop` stops it, and
//! `save FILE` / `load FILE` write and resume checkpoints. Everything else
//! (`help`, `status`, `views`, `map`, `set`) is answered by
//! [`gazegrasp_core::console::apply`]. Every refused line gets one reply line
//! starting `error:` and changes nothing.

use std::io::{self, Read, Write};

use anyhow::Context;
use gazegrasp_core::clock::Instant;
use gazegrasp_core::console::{
    self as proto, Action, ConsoleCommand, Line, LineAssembler, parse, write_error,
};
use gazegrasp_core::controller::{Config, TraceEvent};
use gazegrasp_sim::faults::FaultPlan;

use crate::trial::{
    CheckpointInfo, HostStorage, Model, NoObserver, Progress, SimDevices, Trial, TrialSetup,
};

/// Longest accepted line, bytes.
pub const LINE_CAPACITY: usize = 256;

/// Why a [`serve`] loop returned.
enum End {
    /// The input ended.
    Quit,
    /// `reset SEED`: rebuild the trial with this seed, keeping the
    /// configuration the console has set.
    Reset(u64, Config),
    /// `load FILE` of another seed: rebuild with it, then resume.
    Load {
        file: String,
        bytes: Vec<u8>,
        seed: u64,
    },
}

/// Reads one byte; `None` at the end of the input. Read timeouts (a serial
/// port with nothing to say) are waited out.
fn read_byte(input: &mut impl Read) -> io::Result<Option<u8>> {
    let mut b = [0u8; 1];
    loop {
        match input.read(&mut b) {
            Ok(0) => return Ok(None),
            Ok(_) => return Ok(Some(b[0])),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                        | io::ErrorKind::WouldBlock
                ) => {}
            Err(e) => return Err(e),
        }
    }
}

/// Runs a console session on `input`/`output` until the input ends. Trials
/// are built from `setup` (its seed changes with `reset SEED`).
pub fn session(
    setup: &TrialSetup,
    models: &[Model],
    input: &mut impl Read,
    output: &mut impl Write,
) -> anyhow::Result<()> {
    let mut setup = setup.clone();
    let mut storage = HostStorage::new(&setup.capacities, setup.pixels());
    let mut lines = LineAssembler::<LINE_CAPACITY>::new();
    let mut trace_on = false;
    let mut greeting = Some(format!(
        "gazegrasp console: scene {} seed {}; type help",
        setup.scene.name, setup.seed
    ));
    let mut pending: Option<(String, Vec<u8>)> = None;
    loop {
        let observer = std::cell::RefCell::new(NoObserver);
        let mut devices = SimDevices::new(FaultPlan::none(), &observer);
        let mut trial = Trial::new(&setup, models, &mut storage, &mut devices)?;
        if let Some(g) = greeting.take() {
            writeln!(output, "{g}")?;
        }
        if let Some((file, bytes)) = pending.take() {
            reply_resume(&mut trial, &file, &bytes, output)?;
        }
        output.flush()?;
        match serve(&mut trial, input, output, &mut lines, &mut trace_on)? {
            End::Quit => return Ok(()),
            End::Reset(seed, config) => {
                setup.seed = seed;
                setup.controller = config;
                drop(trial);
                writeln!(output, "ok reset seed={seed}")?;
            }
            End::Load { file, bytes, seed } => {
                setup.seed = seed;
                pending = Some((file, bytes));
            }
        }
    }
}

fn reply_resume(
    trial: &mut Trial<'_, '_, SimDevices<'_, NoObserver>>,
    file: &str,
    bytes: &[u8],
    out: &mut impl Write,
) -> io::Result<()> {
    match trial.resume(bytes) {
        Ok(()) => {
            let mut s = String::new();
            let _ = proto::write_status(trial.controller(), &mut s);
            writeln!(out, "ok loaded {file} {s}")
        }
        Err(e) => writeln!(
            out,
            "error: {file}: {e}; the trial starts fresh (seed {})",
            trial.controller().seed()
        ),
    }
}

fn print_events(out: &mut impl Write, events: &[TraceEvent]) -> io::Result<()> {
    for e in events {
        let json = serde_json::to_string(e).unwrap_or_else(|_| "{}".into());
        writeln!(out, "trace {json}")?;
    }
    Ok(())
}

fn serve(
    trial: &mut Trial<'_, '_, SimDevices<'_, NoObserver>>,
    input: &mut impl Read,
    out: &mut impl Write,
    lines: &mut LineAssembler<LINE_CAPACITY>,
    trace_on: &mut bool,
) -> anyhow::Result<End> {
    let mut events: Vec<TraceEvent> = Vec::new();
    loop {
        out.flush()?;
        let Some(byte) = read_byte(input).context("reading the console")? else {
            return Ok(End::Quit);
        };
        let text = match lines.push(byte) {
            None => continue,
            Some(Line::Bad(e)) => {
                write_err(out, e)?;
                continue;
            }
            Some(Line::Text(t)) => t.to_string(),
        };
        if text.trim().is_empty() {
            continue;
        }
        let cmd = match parse(&text) {
            Ok(c) => c,
            Err(e) => {
                write_err(out, e)?;
                continue;
            }
        };
        let now = Instant::from_micros(trial.clock().now().as_micros());
        match cmd {
            ConsoleCommand::Reset(seed) => {
                let c = trial.controller();
                return Ok(End::Reset(seed.unwrap_or(c.seed()), *c.config()));
            }
            ConsoleCommand::Stop => {
                trial.stop(&mut |e| events.push(*e))?;
                if *trace_on {
                    print_events(out, &events)?;
                }
                events.clear();
                writeln!(out, "ok stopped")?;
            }
            ConsoleCommand::Step(n) => {
                let mut done = 0;
                while done < n {
                    if trial.advance(&mut |e| events.push(*e))? == Progress::Ended {
                        break;
                    }
                    done += 1;
                }
                if *trace_on {
                    print_events(out, &events)?;
                }
                events.clear();
                let mut s = String::new();
                let _ = proto::write_status(trial.controller(), &mut s);
                writeln!(out, "{s}")?;
            }
            ConsoleCommand::Run => {
                while trial.advance(&mut |e| events.push(*e))? != Progress::Ended {
                    if *trace_on {
                        print_events(out, &events)?;
                        out.flush()?;
                    }
                    events.clear();
                }
                if *trace_on {
                    print_events(out, &events)?;
                }
                events.clear();
                let mut s = String::new();
                let _ = proto::write_status(trial.controller(), &mut s);
                writeln!(out, "{s}")?;
                let (verdict, reason) = trial.verdict()?;
                writeln!(out, "verdict={verdict} reason={reason}")?;
            }
            ConsoleCommand::Save(file) => match trial.checkpoint() {
                Ok(bytes) => match std::fs::write(file, &bytes) {
                    Ok(()) => writeln!(out, "ok saved {file} bytes={}", bytes.len())?,
                    Err(e) => writeln!(out, "error: cannot write {file}: {e}")?,
                },
                Err(e) => writeln!(out, "error: {e}")?,
            },
            ConsoleCommand::Load(file) => {
                let bytes = match std::fs::read(file) {
                    Ok(b) => b,
                    Err(e) => {
                        writeln!(out, "error: cannot read {file}: {e}")?;
                        continue;
                    }
                };
                match CheckpointInfo::read(&bytes) {
                    // Refused: the trial starts fresh, and the reply says why.
                    Err(_) => reply_resume(trial, file, &bytes, out)?,
                    Ok(info) if info.scene != trial.scene().name => {
                        reply_resume(trial, file, &bytes, out)?;
                        writeln!(
                            out,
                            "error: {file} is a checkpoint of scene {}, this console runs {}",
                            info.scene,
                            trial.scene().name
                        )?;
                    }
                    Ok(info) if info.seed != trial.controller().seed() => {
                        return Ok(End::Load {
                            file: file.to_string(),
                            bytes,
                            seed: info.seed,
                        });
                    }
                    Ok(_) => reply_resume(trial, file, &bytes, out)?,
                }
            }
            other => {
                let mut s = String::new();
                let action = proto::apply(trial.runner_mut().controller_mut(), now, other, &mut s)
                    .unwrap_or(Action::Done);
                out.write_all(s.as_bytes())?;
                if let Action::Trace(on) = action {
                    *trace_on = on;
                }
            }
        }
    }
}

fn write_err(out: &mut impl Write, e: proto::ParseError) -> io::Result<()> {
    let mut s = String::new();
    let _ = write_error(e, &mut s);
    out.write_all(s.as_bytes())
}
