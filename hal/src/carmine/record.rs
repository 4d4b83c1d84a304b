//! Recording depth images as a PS1080 byte stream (feature `std`): the
//! simulator's frames → shifts → packets, the bytes a [`super::replay::ReplaySource`]
//! plays back to the driver. Used to make the small committed capture the
//! firmware's hardware path runs on.

use super::encode::{self, BufferFull};
use super::format::DepthFormat;
use super::shift::{ShiftToDepth, ShiftToDepthParams};
use std::vec::Vec;

/// Accumulates frames into one recording.
#[derive(Debug)]
pub struct Recorder {
    table: ShiftToDepth,
    format: DepthFormat,
    max_payload: usize,
    next_id: u16,
    ticks: u32,
    ticks_per_frame: u32,
    bytes: Vec<u8>,
}

impl Recorder {
    /// A recorder with the device's depth constants, writing `format` in
    /// packets of at most `max_payload` payload bytes, frames 1/30 s apart
    /// on a 60 MHz device clock. `None` when the constants are unusable.
    pub fn new(
        params: &ShiftToDepthParams,
        format: DepthFormat,
        max_payload: usize,
    ) -> Option<Recorder> {
        Some(Recorder {
            table: ShiftToDepth::new(params)?,
            format,
            max_payload: max_payload.max(1),
            next_id: 0,
            ticks: 0,
            ticks_per_frame: 2_000_000,
            bytes: Vec::new(),
        })
    }

    /// Appends one depth image (100 µm units, 0 = none).
    pub fn push_depth(&mut self, depth: &[u16]) -> Result<(), BufferFull> {
        let mut shifts = std::vec![0u16; depth.len()];
        encode::depth_to_shifts(&self.table, depth, &mut shifts);
        let mut payload = std::vec![0u8; self.format.max_encoded_len(depth.len())];
        let n = encode::encode_shifts(self.format, &shifts, &mut payload)?;
        let packets = n.div_ceil(self.max_payload).max(2);
        let mut out = std::vec![0u8; n + packets * super::packet::HEADER_LEN];
        self.ticks = self.ticks.wrapping_add(self.ticks_per_frame);
        let w = encode::write_frame_packets(
            &payload[..n],
            self.next_id,
            self.ticks,
            self.max_payload,
            &mut out,
        )?;
        self.next_id = w.next_id;
        self.bytes.extend_from_slice(&out[..w.len]);
        Ok(())
    }

    /// The recording so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The recording.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
}
