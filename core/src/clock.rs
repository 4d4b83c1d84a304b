//! Time as the core sees it: an [`Instant`] handed in by the caller.
//!
//! The core never reads a clock. Every `handle_*` and `poll_*` call takes `now`;
//! deadlines are computed from it and reported back (quinn-proto's habit), so a
//! simulation with a virtual clock reproduces a trace bit for bit.

use core::time::Duration;

/// A point in time, in microseconds since an arbitrary epoch chosen by the
/// caller (boot, or the start of a simulated trial).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct Instant(pub u64);

impl Instant {
    /// The epoch.
    pub const ZERO: Instant = Instant(0);

    /// From microseconds since the epoch.
    pub const fn from_micros(us: u64) -> Instant {
        Instant(us)
    }

    /// From milliseconds since the epoch (saturating).
    pub const fn from_millis(ms: u64) -> Instant {
        Instant(ms.saturating_mul(1000))
    }

    /// Microseconds since the epoch.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// `self + d`, saturating at the end of time.
    pub fn saturating_add(self, d: Duration) -> Instant {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        Instant(self.0.saturating_add(us))
    }

    /// Time elapsed from `earlier` to `self`, zero if `earlier` is later.
    pub fn saturating_duration_since(self, earlier: Instant) -> Duration {
        Duration::from_micros(self.0.saturating_sub(earlier.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_saturates() {
        let t = Instant::from_millis(5);
        assert_eq!(t.as_micros(), 5000);
        assert_eq!(t.saturating_add(Duration::from_millis(2)), Instant(7000));
        assert_eq!(
            Instant(u64::MAX).saturating_add(Duration::from_secs(1)),
            Instant(u64::MAX)
        );
        assert_eq!(
            Instant(3).saturating_duration_since(Instant(10)),
            Duration::ZERO
        );
    }
}
