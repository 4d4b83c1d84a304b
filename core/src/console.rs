//! The operator console: a line protocol to inspect and step the controller
//! over a serial line (or stdin/stdout), parsed and answered without a heap.
//!
//! Lines are ASCII words separated by spaces; replies are lines too. A reply
//! that starts with `error:` means the command was refused and changed
//! nothing. Commands:
//!
//! | command | effect |
//! |---|---|
//! | `help` | lists the commands |
//! | `status` | one line: `phase=<Phase> views=<n> …` |
//! | `step [N]` | advance N transitions (default 1) |
//! | `run` | run to the end of the trial |
//! | `views` | the utility of every candidate view under the next rule |
//! | `map` | map and cloud statistics |
//! | `set alpha\|beta\|max-views VALUE` | change a threshold |
//! | `reset [SEED]` | start a new trial |
//! | `trace on\|off` | print trace events as they happen |
//! | `stop` | stop all motion; the trial fails as stopped |
//! | `save FILE` / `load FILE` | checkpoint and resume |
//!
//! [`parse`] turns a line into a [`ConsoleCommand`]; [`LineAssembler`] turns a
//! byte stream into lines with a fixed buffer; [`apply`] carries out the
//! commands that concern the controller itself and formats the reply, leaving
//! stepping, tracing and files to the firmware that owns the devices.

use core::fmt::Write;

use crate::controller::{Backend, Config, Controller, MAX_VIEWS};

/// The help text, one command per line.
pub const HELP: &str = "\
help                         this list
status                       phase, views, best grasp, p_collision
step [N]                     advance N transitions (default 1)
run                          run to the end of the trial
views                        utilities of every candidate view
map                          map and cloud statistics
set alpha|beta|max-views V   change a threshold
reset [SEED]                 start a new trial
trace on|off                 print trace events
stop                         stop all motion now
save FILE                    write a checkpoint
load FILE                    resume from a checkpoint";

/// A threshold the console may change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Setting {
    /// α (collision threshold), in (0, 1].
    Alpha(f32),
    /// β (information-gain threshold), ≥ 0.
    Beta(f32),
    /// CHECKSTOP's view limit, 1..=64.
    MaxViews(u8),
}

/// A parsed console command. File names borrow from the input line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConsoleCommand<'a> {
    /// `help`
    Help,
    /// `status`
    Status,
    /// `step [N]`
    Step(u32),
    /// `run`
    Run,
    /// `views`
    Views,
    /// `map`
    Map,
    /// `set …`
    Set(Setting),
    /// `reset [SEED]`
    Reset(Option<u64>),
    /// `trace on|off`
    Trace(bool),
    /// `stop`
    Stop,
    /// `save FILE`
    Save(&'a str),
    /// `load FILE`
    Load(&'a str),
}

/// Why a line was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParseError {
    /// The line is empty or only spaces.
    Empty,
    /// The first word is not a command.
    UnknownCommand,
    /// A required argument is missing.
    MissingArgument,
    /// There are more arguments than the command takes.
    TooManyArguments,
    /// A number did not parse.
    BadNumber,
    /// A number is outside the allowed range.
    OutOfRange,
    /// `set` names an unknown setting, or `trace` is not `on`/`off`.
    BadArgument,
    /// The line is not ASCII text.
    NotText,
    /// The line was longer than the buffer.
    TooLong,
}

impl core::fmt::Display for ParseError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ParseError::Empty => "empty line",
            ParseError::UnknownCommand => "unknown command (try help)",
            ParseError::MissingArgument => "missing argument",
            ParseError::TooManyArguments => "too many arguments",
            ParseError::BadNumber => "not a number",
            ParseError::OutOfRange => "value out of range",
            ParseError::BadArgument => "bad argument",
            ParseError::NotText => "line is not ASCII text",
            ParseError::TooLong => "line too long",
        })
    }
}

impl core::error::Error for ParseError {}

/// Largest `step N`.
pub const MAX_STEP: u32 = 1_000_000;

fn parse_f32(s: &str) -> Result<f32, ParseError> {
    let v: f32 = s.parse().map_err(|_| ParseError::BadNumber)?;
    if !v.is_finite() {
        return Err(ParseError::BadNumber);
    }
    Ok(v)
}

/// Parses one line (without its line ending; trailing `\r` is ignored).
pub fn parse(line: &str) -> Result<ConsoleCommand<'_>, ParseError> {
    if !line.is_ascii() {
        return Err(ParseError::NotText);
    }
    let mut words = line.split_ascii_whitespace();
    let cmd = words.next().ok_or(ParseError::Empty)?;
    let a1 = words.next();
    let a2 = words.next();
    let rest = words.next();
    let no_more = |w: Option<&str>| {
        if w.is_some() {
            Err(ParseError::TooManyArguments)
        } else {
            Ok(())
        }
    };
    let c = match cmd {
        "help" | "?" => {
            no_more(a1)?;
            ConsoleCommand::Help
        }
        "status" => {
            no_more(a1)?;
            ConsoleCommand::Status
        }
        "run" => {
            no_more(a1)?;
            ConsoleCommand::Run
        }
        "views" => {
            no_more(a1)?;
            ConsoleCommand::Views
        }
        "map" => {
            no_more(a1)?;
            ConsoleCommand::Map
        }
        "stop" => {
            no_more(a1)?;
            ConsoleCommand::Stop
        }
        "step" => {
            no_more(a2)?;
            let n = match a1 {
                None => 1,
                Some(s) => s.parse::<u32>().map_err(|_| ParseError::BadNumber)?,
            };
            if n == 0 || n > MAX_STEP {
                return Err(ParseError::OutOfRange);
            }
            ConsoleCommand::Step(n)
        }
        "reset" => {
            no_more(a2)?;
            match a1 {
                None => ConsoleCommand::Reset(None),
                Some(s) => ConsoleCommand::Reset(Some(
                    s.parse::<u64>().map_err(|_| ParseError::BadNumber)?,
                )),
            }
        }
        "trace" => {
            no_more(a2)?;
            match a1 {
                Some("on") => ConsoleCommand::Trace(true),
                Some("off") => ConsoleCommand::Trace(false),
                Some(_) => return Err(ParseError::BadArgument),
                None => return Err(ParseError::MissingArgument),
            }
        }
        "set" => {
            no_more(rest)?;
            let name = a1.ok_or(ParseError::MissingArgument)?;
            let value = a2.ok_or(ParseError::MissingArgument)?;
            let s = match name {
                "alpha" => {
                    let v = parse_f32(value)?;
                    if !(v > 0.0 && v <= 1.0) {
                        return Err(ParseError::OutOfRange);
                    }
                    Setting::Alpha(v)
                }
                "beta" => {
                    let v = parse_f32(value)?;
                    if v < 0.0 {
                        return Err(ParseError::OutOfRange);
                    }
                    Setting::Beta(v)
                }
                "max-views" => {
                    let v = value.parse::<u8>().map_err(|_| ParseError::BadNumber)?;
                    if v == 0 || v as usize > MAX_VIEWS {
                        return Err(ParseError::OutOfRange);
                    }
                    Setting::MaxViews(v)
                }
                _ => return Err(ParseError::BadArgument),
            };
            ConsoleCommand::Set(s)
        }
        "save" | "load" => {
            no_more(a2)?;
            let f = a1.ok_or(ParseError::MissingArgument)?;
            if cmd == "save" {
                ConsoleCommand::Save(f)
            } else {
                ConsoleCommand::Load(f)
            }
        }
        _ => return Err(ParseError::UnknownCommand),
    };
    Ok(c)
}

/// Assembles lines from a byte stream in a fixed buffer of `N` bytes. A line
/// longer than `N` is reported once as [`ParseError::TooLong`] and discarded
/// up to its end.
pub struct LineAssembler<const N: usize> {
    buf: heapless::Vec<u8, N>,
    overflow: bool,
    done: bool,
}

impl<const N: usize> Default for LineAssembler<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// What one byte completed.
#[derive(Debug, PartialEq, Eq)]
pub enum Line<'a> {
    /// A complete line (without `\n` or `\r`).
    Text(&'a str),
    /// A line that was not valid text or overflowed the buffer.
    Bad(ParseError),
}

impl<const N: usize> LineAssembler<N> {
    /// An empty assembler.
    pub const fn new() -> Self {
        LineAssembler {
            buf: heapless::Vec::new(),
            overflow: false,
            done: false,
        }
    }

    /// Feeds one byte; returns a line when `\n` ends one. The returned line
    /// borrows the buffer until the next call.
    pub fn push(&mut self, byte: u8) -> Option<Line<'_>> {
        if self.done {
            self.buf.clear();
            self.done = false;
        }
        if byte != b'\n' {
            if !self.overflow && self.buf.push(byte).is_err() {
                self.overflow = true;
                self.buf.clear();
            }
            return None;
        }
        self.done = true;
        if core::mem::replace(&mut self.overflow, false) {
            return Some(Line::Bad(ParseError::TooLong));
        }
        let bytes = match self.buf.split_last() {
            Some((b'\r', head)) => head,
            _ => &self.buf[..],
        };
        Some(match core::str::from_utf8(bytes) {
            Ok(s) if s.is_ascii() => Line::Text(s),
            _ => Line::Bad(ParseError::NotText),
        })
    }
}

/// What the firmware must do after [`apply`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action<'a> {
    /// Nothing more: the reply is complete.
    Done,
    /// Advance this many transitions.
    Step(u32),
    /// Run to the end of the trial.
    Run,
    /// Turn trace printing on or off.
    Trace(bool),
    /// Write a checkpoint to this file.
    Save(&'a str),
    /// Resume from this file.
    Load(&'a str),
}

fn opt_f32(o: Option<f32>) -> OptF32 {
    OptF32(o)
}

struct OptF32(Option<f32>);

impl core::fmt::Display for OptF32 {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{v:.6}"),
            None => f.write_str("none"),
        }
    }
}

/// Writes the one-line status: `phase=<Phase> views=<n> trajectories=<|T|>
/// grasp=<id|none> p_collision=<p|none> …`.
pub fn write_status<B: Backend, W: Write>(c: &Controller<B>, out: &mut W) -> core::fmt::Result {
    let s = c.state();
    let cfg = c.config();
    write!(
        out,
        "phase={} views={} trajectories={} grasp=",
        c.phase(),
        s.visited.len(),
        s.trajectories.len()
    )?;
    match s.chosen.or(s.latest) {
        Some(g) => write!(out, "{}", g.0)?,
        None => out.write_str("none")?,
    }
    write!(
        out,
        " p_collision={} phase1_views={} phase2_views={} rejections={} alpha={} beta={} max_views={} strategy={} seed={}",
        opt_f32(s.p_collision),
        s.views_phase1,
        s.views_phase2,
        s.rejections,
        cfg.alpha,
        cfg.beta,
        cfg.max_views,
        cfg.strategy.name(),
        c.seed()
    )
}

/// Carries out `cmd` as far as it concerns the controller, writing the reply
/// (one or more lines, each ended by `\n`) to `out`. Commands about stepping,
/// tracing and files come back as an [`Action`] for the firmware.
pub fn apply<'a, B: Backend, W: Write>(
    c: &mut Controller<B>,
    now: crate::clock::Instant,
    cmd: ConsoleCommand<'a>,
    out: &mut W,
) -> Result<Action<'a>, core::fmt::Error> {
    match cmd {
        ConsoleCommand::Help => {
            out.write_str(HELP)?;
            out.write_char('\n')?;
        }
        ConsoleCommand::Status => {
            write_status(c, out)?;
            out.write_char('\n')?;
        }
        ConsoleCommand::Views => {
            let mut u = [f32::NAN; MAX_VIEWS];
            match c.view_utilities(&mut u) {
                Ok(Some(rule)) => {
                    let cands = c.candidates();
                    writeln!(out, "rule={} candidates={}", rule.as_str(), cands.len())?;
                    for v in cands.iter() {
                        writeln!(out, "view={v} utility={:.6}", u[v as usize])?;
                    }
                }
                Ok(None) => writeln!(out, "no view choice pending in phase {}", c.phase())?,
                Err(e) => writeln!(out, "error: {e}")?,
            }
        }
        ConsoleCommand::Map => {
            let m = c.backend().map_stats();
            writeln!(
                out,
                "nodes={} bytes={} capacity={} cloud_points={} resolution={}",
                m.nodes, m.bytes, m.capacity, m.cloud_points, m.resolution
            )?;
        }
        ConsoleCommand::Set(s) => {
            let mut cfg: Config = *c.config();
            match s {
                Setting::Alpha(v) => cfg.alpha = v,
                Setting::Beta(v) => cfg.beta = v,
                Setting::MaxViews(v) => cfg.max_views = v,
            }
            match c.set_config(cfg) {
                Ok(()) => writeln!(
                    out,
                    "ok alpha={} beta={} max_views={}",
                    cfg.alpha, cfg.beta, cfg.max_views
                )?,
                Err(e) => writeln!(out, "error: {e}")?,
            }
        }
        ConsoleCommand::Reset(seed) => {
            let seed = seed.unwrap_or(c.seed());
            c.reset(now, seed);
            writeln!(out, "ok reset seed={seed}")?;
        }
        ConsoleCommand::Stop => {
            c.stop(now);
            writeln!(out, "ok stopped")?;
        }
        ConsoleCommand::Step(n) => return Ok(Action::Step(n)),
        ConsoleCommand::Run => return Ok(Action::Run),
        ConsoleCommand::Trace(on) => {
            writeln!(out, "ok trace {}", if on { "on" } else { "off" })?;
            return Ok(Action::Trace(on));
        }
        ConsoleCommand::Save(f) => return Ok(Action::Save(f)),
        ConsoleCommand::Load(f) => return Ok(Action::Load(f)),
    }
    Ok(Action::Done)
}

/// Writes the reply for a refused line: `error: <why>`.
pub fn write_error<W: Write>(e: ParseError, out: &mut W) -> core::fmt::Result {
    writeln!(out, "error: {e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_command() {
        assert_eq!(parse("help"), Ok(ConsoleCommand::Help));
        assert_eq!(parse("  status  "), Ok(ConsoleCommand::Status));
        assert_eq!(parse("step"), Ok(ConsoleCommand::Step(1)));
        assert_eq!(parse("step 12"), Ok(ConsoleCommand::Step(12)));
        assert_eq!(parse("run"), Ok(ConsoleCommand::Run));
        assert_eq!(parse("views"), Ok(ConsoleCommand::Views));
        assert_eq!(parse("map"), Ok(ConsoleCommand::Map));
        assert_eq!(
            parse("set alpha 0.2"),
            Ok(ConsoleCommand::Set(Setting::Alpha(0.2)))
        );
        assert_eq!(
            parse("set beta 0"),
            Ok(ConsoleCommand::Set(Setting::Beta(0.0)))
        );
        assert_eq!(
            parse("set max-views 9"),
            Ok(ConsoleCommand::Set(Setting::MaxViews(9)))
        );
        assert_eq!(parse("reset"), Ok(ConsoleCommand::Reset(None)));
        assert_eq!(parse("reset 77"), Ok(ConsoleCommand::Reset(Some(77))));
        assert_eq!(parse("trace on"), Ok(ConsoleCommand::Trace(true)));
        assert_eq!(parse("trace off"), Ok(ConsoleCommand::Trace(false)));
        assert_eq!(parse("stop"), Ok(ConsoleCommand::Stop));
        assert_eq!(parse("save a.snap"), Ok(ConsoleCommand::Save("a.snap")));
        assert_eq!(parse("load b"), Ok(ConsoleCommand::Load("b")));
    }

    #[test]
    fn refuses_malformed_lines() {
        assert_eq!(parse(""), Err(ParseError::Empty));
        assert_eq!(parse("   "), Err(ParseError::Empty));
        assert_eq!(parse("jump"), Err(ParseError::UnknownCommand));
        assert_eq!(parse("status now"), Err(ParseError::TooManyArguments));
        assert_eq!(parse("step x"), Err(ParseError::BadNumber));
        assert_eq!(parse("step 0"), Err(ParseError::OutOfRange));
        assert_eq!(parse("step -1"), Err(ParseError::BadNumber));
        assert_eq!(parse("set alpha"), Err(ParseError::MissingArgument));
        assert_eq!(parse("set alpha 1.5"), Err(ParseError::OutOfRange));
        assert_eq!(parse("set alpha nan"), Err(ParseError::BadNumber));
        assert_eq!(parse("set alpha inf"), Err(ParseError::BadNumber));
        assert_eq!(parse("set beta -0.1"), Err(ParseError::OutOfRange));
        assert_eq!(parse("set gamma 1"), Err(ParseError::BadArgument));
        assert_eq!(parse("set max-views 0"), Err(ParseError::OutOfRange));
        assert_eq!(parse("set max-views 300"), Err(ParseError::BadNumber));
        assert_eq!(parse("trace maybe"), Err(ParseError::BadArgument));
        assert_eq!(parse("trace"), Err(ParseError::MissingArgument));
        assert_eq!(parse("save"), Err(ParseError::MissingArgument));
        assert_eq!(parse("stätus"), Err(ParseError::NotText));
    }

    #[test]
    fn assembles_lines_and_reports_overflow_once() {
        let mut a = LineAssembler::<8>::new();
        for &b in b"step" {
            assert_eq!(a.push(b), None);
        }
        assert_eq!(a.push(b'\r'), None);
        assert_eq!(a.push(b'\n'), Some(Line::Text("step")));
        for &b in b"0123456789abc" {
            assert_eq!(a.push(b), None);
        }
        assert_eq!(a.push(b'\n'), Some(Line::Bad(ParseError::TooLong)));
        for &b in b"run" {
            assert_eq!(a.push(b), None);
        }
        assert_eq!(a.push(b'\n'), Some(Line::Text("run")));
        assert_eq!(a.push(b'\n'), Some(Line::Text("")));
        assert_eq!(a.push(0xff), None);
        assert_eq!(a.push(b'\n'), Some(Line::Bad(ParseError::NotText)));
    }
}
