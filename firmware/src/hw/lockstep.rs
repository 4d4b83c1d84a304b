//! A datagram transport that ties a hand controller's replies to the virtual
//! clock of a simulated trial.
//!
//! The DLR/HIT II driver runs its 1 kHz cycle on whatever clock the loop
//! gives it. On the simulator's virtual clock a millisecond passes in a few
//! microseconds of wall time whenever the host is quick, and not at all while
//! the controller computes a decision, so replies from a real socket would
//! land on arbitrary virtual instants and the feedback watchdog would trip or
//! not by the host's load. [`Lockstep`] removes that: after each command it
//! sends, its next receive waits (in wall time, up to a bound) for the reply,
//! so each cycle takes in exactly the feedback to the previous command, and
//! a run is the same whatever the load. A reply that has not come within the
//! bound is counted as late and the cycle goes on without it: the driver's
//! watchdog then counts virtual time as usual.

use std::time::{Duration, Instant as WallInstant};

use gazegrasp_hal::dlr::{DatagramTransport, TransportError};

/// A [`DatagramTransport`] that waits for the reply to each command. See the
/// module docs.
#[derive(Debug)]
pub struct Lockstep<T> {
    inner: T,
    wait: Duration,
    outstanding: bool,
    late: u32,
}

impl<T: DatagramTransport> Lockstep<T> {
    /// Wraps `inner`, waiting up to `wait` of wall time for each reply.
    pub fn new(inner: T, wait: Duration) -> Lockstep<T> {
        Lockstep {
            inner,
            wait,
            outstanding: false,
            late: 0,
        }
    }

    /// Replies that did not come within the bound.
    pub fn late(&self) -> u32 {
        self.late
    }

    /// The wrapped transport.
    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }
}

impl<T: DatagramTransport> DatagramTransport for Lockstep<T> {
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError> {
        self.inner.send(datagram)?;
        self.outstanding = true;
        Ok(())
    }

    fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError> {
        if !self.outstanding {
            return self.inner.try_recv(buf);
        }
        let deadline = WallInstant::now() + self.wait;
        let mut spins = 0u32;
        loop {
            if let Some(n) = self.inner.try_recv(buf)? {
                self.outstanding = false;
                return Ok(Some(n));
            }
            if WallInstant::now() >= deadline {
                self.outstanding = false;
                self.late += 1;
                return Ok(None);
            }
            spins += 1;
            if spins < 200 {
                std::thread::yield_now();
            } else {
                std::thread::sleep(Duration::from_micros(50));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// Replies to every send `delay` receive calls later (`None`: never).
    struct Echo {
        delay: Option<u32>,
        queue: VecDeque<(u32, Vec<u8>)>,
    }

    impl DatagramTransport for Echo {
        fn send(&mut self, d: &[u8]) -> Result<(), TransportError> {
            if let Some(k) = self.delay {
                self.queue.push_back((k, d.to_vec()));
            }
            Ok(())
        }
        fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError> {
            match self.queue.front_mut() {
                Some((0, d)) => {
                    let n = d.len();
                    buf[..n].copy_from_slice(d);
                    self.queue.pop_front();
                    Ok(Some(n))
                }
                Some((k, _)) => {
                    *k -= 1;
                    Ok(None)
                }
                None => Ok(None),
            }
        }
    }

    #[test]
    fn waits_for_the_reply_then_stops_waiting() {
        let mut t = Lockstep::new(
            Echo {
                delay: Some(5),
                queue: VecDeque::new(),
            },
            Duration::from_secs(5),
        );
        let mut buf = [0u8; 8];
        assert_eq!(t.try_recv(&mut buf).unwrap(), None, "nothing sent yet");
        t.send(&[1, 2, 3]).unwrap();
        // The reply comes on the 6th inner receive; one outer call gets it.
        assert_eq!(t.try_recv(&mut buf).unwrap(), Some(3));
        assert_eq!(&buf[..3], &[1, 2, 3]);
        assert_eq!(t.try_recv(&mut buf).unwrap(), None, "no second wait");
        assert_eq!(t.late(), 0);
    }

    #[test]
    fn a_missing_reply_is_late_after_the_bound() {
        let mut t = Lockstep::new(
            Echo {
                delay: None,
                queue: VecDeque::new(),
            },
            Duration::from_millis(1),
        );
        let mut buf = [0u8; 8];
        t.send(&[1]).unwrap();
        assert_eq!(t.try_recv(&mut buf).unwrap(), None);
        assert_eq!(t.late(), 1);
        assert_eq!(t.try_recv(&mut buf).unwrap(), None);
        assert_eq!(t.late(), 1, "one late reply counted once");
    }
}
