//! Monotonic time: the [`Instant`] every driver and the firmware's runner
//! pass around, and the [`Clock`] trait that produces it.
//!
//! Drivers in this crate never read a clock themselves (sans-IO, like the
//! core): the caller reads its [`Clock`] once per cycle and hands the instant
//! to `poll`/`cycle` calls. An instant is a count of microseconds since an
//! arbitrary epoch (power-on, the start of a simulation); `u64` microseconds
//! last 584 000 years, so arithmetic saturates instead of wrapping.

use core::time::Duration;

/// A point in monotonic time, microseconds since the clock's epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Instant(u64);

impl Instant {
    /// The epoch.
    pub const ZERO: Instant = Instant(0);

    /// The instant `us` microseconds after the epoch.
    pub const fn from_micros(us: u64) -> Instant {
        Instant(us)
    }

    /// The instant `ms` milliseconds after the epoch (saturating).
    pub const fn from_millis(ms: u64) -> Instant {
        Instant(ms.saturating_mul(1000))
    }

    /// Microseconds since the epoch.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// Time from `earlier` to `self`; zero when `earlier` is later.
    pub fn saturating_duration_since(self, earlier: Instant) -> Duration {
        Duration::from_micros(self.0.saturating_sub(earlier.0))
    }

    /// `self + d`, saturating at the end of time.
    pub fn saturating_add(self, d: Duration) -> Instant {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        Instant(self.0.saturating_add(us))
    }
}

impl core::ops::Add<Duration> for Instant {
    type Output = Instant;
    fn add(self, d: Duration) -> Instant {
        self.saturating_add(d)
    }
}

impl core::fmt::Display for Instant {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}.{:06} s", self.0 / 1_000_000, self.0 % 1_000_000)
    }
}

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
        self.now = self.now + d;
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
    fn instant_arithmetic_saturates() {
        let a = Instant::from_millis(5);
        let b = a + Duration::from_micros(250);
        assert_eq!(b.as_micros(), 5_250);
        assert_eq!(b.saturating_duration_since(a), Duration::from_micros(250));
        assert_eq!(a.saturating_duration_since(b), Duration::ZERO);
        let end = Instant::from_micros(u64::MAX - 1) + Duration::from_secs(10);
        assert_eq!(end.as_micros(), u64::MAX);
    }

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
