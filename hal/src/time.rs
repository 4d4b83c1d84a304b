//! Monotonic time: the [`Instant`] every driver and the firmware's runner
//! pass around, and the [`Clock`] trait that produces it.
//!
//! Drivers in this crate never read a clock themselves (sans-IO, like the
//! core): the caller reads its [`Clock`] once per cycle and hands the instant
//! to `poll`/`cycle` calls. An instant is a count of microseconds since an
//! arbitrary epoch (power-on, the start of a simulation); `u64` microseconds
//! last 584 000 years, so arithmetic saturates instead of wrapping. The type
//! is the core's [`gazegrasp_core::clock::Instant`].

use core::time::Duration;

/// A point in monotonic time, microseconds since the clock's epoch: the
/// core's own type, so instants pass between devices and the controller
/// unchanged.
pub use gazegrasp_core::clock::Instant;

/// Kinds of clock failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The time source is not running (not started, or stopped).
    NotRunning,
    /// Any other failure.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ErrorKind::NotRunning => "clock is not running",
            ErrorKind::Other => "clock failure",
        })
    }
}

impl core::error::Error for ErrorKind {}

device_error_type!(ErrorKind, "a clock");

/// A monotonic clock: successive readings never decrease.
pub trait Clock: ErrorType {
    /// The current instant.
    fn now(&mut self) -> Result<Instant, Self::Error>;
}

impl<T: Clock + ?Sized> Clock for &mut T {
    fn now(&mut self) -> Result<Instant, Self::Error> {
        T::now(self)
    }
}

/// A clock that only moves when told to: for tests and the simulator, so that
/// runs do not depend on wall-clock time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ManualClock {
    now: Instant,
}

impl ManualClock {
    /// A clock reading `start`.
    pub const fn new(start: Instant) -> ManualClock {
        ManualClock { now: start }
    }

    /// Moves the clock forward by `d`.
    pub fn advance(&mut self, d: Duration) {
        self.now = self.now.saturating_add(d);
    }

    /// Sets the clock to `t` if that is not in the past (monotonicity).
    pub fn set(&mut self, t: Instant) {
        self.now = self.now.max(t);
    }
}

impl ErrorType for ManualClock {
    type Error = core::convert::Infallible;
}

impl Clock for ManualClock {
    fn now(&mut self) -> Result<Instant, Self::Error> {
        Ok(self.now)
    }
}

/// The host's monotonic clock (`std::time::Instant`), epoch at construction.
#[cfg(feature = "std")]
#[derive(Clone, Copy, Debug)]
pub struct StdClock {
    epoch: std::time::Instant,
}

#[cfg(feature = "std")]
impl StdClock {
    /// A clock whose epoch is now.
    pub fn new() -> StdClock {
        StdClock {
            epoch: std::time::Instant::now(),
        }
    }
}

#[cfg(feature = "std")]
impl Default for StdClock {
    fn default() -> Self {
        StdClock::new()
    }
}

#[cfg(feature = "std")]
impl ErrorType for StdClock {
    type Error = core::convert::Infallible;
}

#[cfg(feature = "std")]
impl Clock for StdClock {
    fn now(&mut self) -> Result<Instant, Self::Error> {
        let us = self.epoch.elapsed().as_micros();
        Ok(Instant::from_micros(u64::try_from(us).unwrap_or(u64::MAX)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_is_monotonic() {
        let mut c = ManualClock::new(Instant::from_millis(10));
        c.set(Instant::from_millis(3));
        assert_eq!(c.now().unwrap(), Instant::from_millis(10));
        c.advance(Duration::from_millis(1));
        let mut r = &mut c;
        assert_eq!(Clock::now(&mut r).unwrap(), Instant::from_millis(11));
    }
}
