//! `gazegrasp_core::console::parse` on arbitrary lines.
//!
//! Oracles: no panic; an accepted command respects the documented ranges;
//! file names are one non-empty ASCII word taken from the line; and the
//! command written back out as a console line parses to the same command.
#![no_main]

use std::fmt::Write;

use gazegrasp_core::console::{ConsoleCommand, MAX_STEP, Setting, parse};
use gazegrasp_core::controller::MAX_VIEWS;
use libfuzzer_sys::fuzz_target;

/// The canonical console line of a command.
fn format(c: &ConsoleCommand<'_>) -> String {
    let mut s = String::new();
    let _ = match c {
        ConsoleCommand::Help => write!(s, "help"),
        ConsoleCommand::Status => write!(s, "status"),
        ConsoleCommand::Step(n) => write!(s, "step {n}"),
        ConsoleCommand::Run => write!(s, "run"),
        ConsoleCommand::Views => write!(s, "views"),
        ConsoleCommand::Map => write!(s, "map"),
        // `{}` of an f32 is the shortest text that parses back to it.
        ConsoleCommand::Set(Setting::Alpha(v)) => write!(s, "set alpha {v}"),
        ConsoleCommand::Set(Setting::Beta(v)) => write!(s, "set beta {v}"),
        ConsoleCommand::Set(Setting::MaxViews(v)) => write!(s, "set max-views {v}"),
        ConsoleCommand::Reset(None) => write!(s, "reset"),
        ConsoleCommand::Reset(Some(seed)) => write!(s, "reset {seed}"),
        ConsoleCommand::Trace(on) => write!(s, "trace {}", if *on { "on" } else { "off" }),
        ConsoleCommand::Stop => write!(s, "stop"),
        ConsoleCommand::Save(f) => write!(s, "save {f}"),
        ConsoleCommand::Load(f) => write!(s, "load {f}"),
    };
    s
}

fn check_ranges(line: &str, c: &ConsoleCommand<'_>) {
    match *c {
        ConsoleCommand::Step(n) => assert!((1..=MAX_STEP).contains(&n), "step {n}"),
        ConsoleCommand::Set(Setting::Alpha(v)) => assert!(v > 0.0 && v <= 1.0, "alpha {v}"),
        ConsoleCommand::Set(Setting::Beta(v)) => assert!(v.is_finite() && v >= 0.0, "beta {v}"),
        ConsoleCommand::Set(Setting::MaxViews(v)) => {
            assert!(v >= 1 && v as usize <= MAX_VIEWS, "max-views {v}")
        }
        ConsoleCommand::Save(f) | ConsoleCommand::Load(f) => {
            assert!(!f.is_empty());
            assert!(f.is_ascii());
            assert!(!f.bytes().any(|b| b.is_ascii_whitespace()), "{f:?}");
            // Borrowed from the line, not made up.
            let (lo, hi) = (line.as_ptr() as usize, line.as_ptr() as usize + line.len());
            let p = f.as_ptr() as usize;
            assert!(p >= lo && p + f.len() <= hi);
        }
        _ => {}
    }
}

fuzz_target!(|data: &[u8]| {
    // Lines reach the parser as text (LineAssembler rejects the rest), but
    // parse takes any &str: feed it non-ASCII UTF-8 too.
    let line = match std::str::from_utf8(data) {
        Ok(s) => s,
        Err(_) => return,
    };
    let Ok(c) = parse(line) else {
        return;
    };
    assert!(line.is_ascii(), "accepted a non-ASCII line");
    check_ranges(line, &c);
    let again = format(&c);
    assert_eq!(parse(&again), Ok(c), "{line:?} -> {again:?}");
    // Trailing CR (a CRLF terminal) and extra spaces change nothing.
    let padded = format!("  {again}  \r");
    assert_eq!(parse(&padded), Ok(c), "{padded:?}");
});
