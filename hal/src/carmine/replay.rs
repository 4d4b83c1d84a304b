//! A [`PacketSource`] over recorded bytes of the depth endpoint: for tests,
//! and for running the firmware's hardware path on a capture made with
//! [`super::encode`] from the simulator.

use super::{PacketSource, SourceError};

/// Replays a recording in chunks of at most `chunk` bytes per read.
#[derive(Clone, Debug)]
pub struct ReplaySource<'a> {
    data: &'a [u8],
    pos: usize,
    chunk: usize,
    looping: bool,
}

impl<'a> ReplaySource<'a> {
    /// Replays `data` once, `chunk` bytes per read (at least 1); after the end
    /// reads return [`SourceError::Disconnected`].
    pub fn new(data: &'a [u8], chunk: usize) -> ReplaySource<'a> {
        ReplaySource {
            data,
            pos: 0,
            chunk: chunk.max(1),
            looping: false,
        }
    }

    /// Replays `data` over and over (the packet ids jump at each restart,
    /// which the driver counts as a gap between frames).
    pub fn looping(data: &'a [u8], chunk: usize) -> ReplaySource<'a> {
        ReplaySource {
            looping: true,
            ..ReplaySource::new(data, chunk)
        }
    }

    /// Bytes not yet read (in this pass).
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }
}

impl PacketSource for ReplaySource<'_> {
    fn poll_read(&mut self, buf: &mut [u8]) -> Result<usize, SourceError> {
        if self.pos >= self.data.len() {
            if !self.looping || self.data.is_empty() {
                return Err(SourceError::Disconnected);
            }
            self.pos = 0;
        }
        let n = self.chunk.min(buf.len()).min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}
