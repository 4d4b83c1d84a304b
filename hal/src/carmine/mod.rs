//! The PrimeSense Carmine 1.09 driver: PS1080 depth stream → the core's
//! 100 µm depth images, behind [`DepthCamera`].
//!
//! The pipeline, each stage its own module: bytes from a [`PacketSource`]
//! (USB, or a recording) → [`packet::PacketParser`] (headers found and
//! validated) → [`frame::FrameAssembler`] (sequence checks, one frame of
//! shifts decoded in place by [`format::ShiftDecoder`]) → the
//! [`shift::ShiftToDepth`] table into the caller's buffer. Intrinsics come
//! from a [`calib`] file. [`encode`] is the inverse pipeline, used to make
//! recordings from simulated depth images. The driver reads at most
//! [`CarmineConfig::reads_per_poll`] chunks per [`DepthCamera::poll_capture`]
//! call, so each call is bounded work.
//!
//! A frame is ready when the packet header after its end packet arrives (a
//! cut-short end packet would otherwise pass the next frame's first bytes
//! for its own pixels; see [`frame`]): on a live stream the next frame's
//! start packet, one blanking interval later. When the source reports
//! [`SourceError::Disconnected`], a frame still waiting is settled first
//! and delivered by that poll; the error comes with the next one.
//!
//! The transport behind the `usb` feature ([`usb`]) finds the device by its
//! vendor/product id and reads the depth endpoint with libusb (rusb).

pub mod calib;
pub mod encode;
pub mod format;
pub mod frame;
pub mod packet;
#[cfg(feature = "std")]
pub mod record;
pub mod replay;
pub mod shift;
#[cfg(feature = "usb")]
pub mod usb;

use crate::camera::{DepthCamera, ErrorKind, ErrorType, FrameMeta};
use format::DepthFormat;
use frame::{DEFAULT_STAGING, FrameAssembler, IncompletePolicy, StreamStats};
use gazegrasp_core::camera::Intrinsics;
use packet::{PacketParser, ParserStats};
use shift::{ShiftToDepth, ShiftToDepthParams};

/// Errors of a byte source.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SourceError {
    /// The device or recording is gone.
    Disconnected,
    /// The transfer failed (USB error, overflow).
    Io,
}

impl core::fmt::Display for SourceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SourceError::Disconnected => "depth source disconnected",
            SourceError::Io => "depth source transfer failed",
        })
    }
}

impl core::error::Error for SourceError {}

/// Where the depth endpoint's bytes come from.
pub trait PacketSource {
    /// Reads what is available now into `buf` without blocking for long;
    /// `Ok(0)` when nothing is.
    fn poll_read(&mut self, buf: &mut [u8]) -> Result<usize, SourceError>;
}

impl<T: PacketSource + ?Sized> PacketSource for &mut T {
    fn poll_read(&mut self, buf: &mut [u8]) -> Result<usize, SourceError> {
        T::poll_read(self, buf)
    }
}

/// Errors of the Carmine driver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CarmineError {
    /// The capture buffer is not `width · height` pixels.
    BufferSize {
        /// Pixels needed.
        expected: usize,
        /// Pixels given.
        actual: usize,
    },
    /// The configuration is unusable (bad intrinsics, depth constants, or a
    /// work buffer of the wrong size).
    Config,
    /// The byte source failed.
    Source(SourceError),
}

impl core::fmt::Display for CarmineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CarmineError::BufferSize { expected, actual } => {
                write!(
                    f,
                    "capture buffer holds {actual} pixels, camera gives {expected}"
                )
            }
            CarmineError::Config => f.write_str("Carmine configuration is unusable"),
            CarmineError::Source(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for CarmineError {}

impl crate::camera::Error for CarmineError {
    fn kind(&self) -> ErrorKind {
        match self {
            CarmineError::BufferSize { .. } => ErrorKind::BufferSize,
            CarmineError::Config => ErrorKind::Config,
            CarmineError::Source(SourceError::Disconnected) => ErrorKind::Disconnected,
            CarmineError::Source(SourceError::Io) => ErrorKind::Other,
        }
    }
}

/// Configuration of the driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarmineConfig {
    /// Intrinsics of the depth stream (its size is the frame size).
    pub intrinsics: Intrinsics,
    /// The USB depth format the device was set to.
    pub format: DepthFormat,
    /// The device's shift-to-depth constants.
    pub shift_to_depth: ShiftToDepthParams,
    /// Deliver or drop frames that lost data.
    pub incomplete: IncompletePolicy,
    /// Largest packet accepted, header included (also bounded by the
    /// driver's staging capacity `P` plus the header).
    pub max_packet: u16,
    /// Device tick rate, Hz (the PS1080 counts at 60 MHz).
    pub device_clock_hz: u32,
    /// Source reads per `poll_capture` call (bounds the work of one call).
    pub reads_per_poll: usize,
}

impl CarmineConfig {
    /// The Carmine 1.09 at 640×480 with Golem's calibration, PS-compressed
    /// depth, the reference depth constants, incomplete frames delivered.
    pub const CARMINE_1_09: CarmineConfig = CarmineConfig {
        intrinsics: Intrinsics::CARMINE_1_09,
        format: DepthFormat::PsCompressed,
        shift_to_depth: ShiftToDepthParams::REFERENCE,
        incomplete: IncompletePolicy::Deliver,
        max_packet: 8192,
        device_clock_hz: 60_000_000,
        reads_per_poll: 64,
    };
}

/// Size of the driver's receive buffer.
pub const RX_LEN: usize = 4096;

/// Counters of the whole receive path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CarmineStats {
    /// Byte-stream parser counters.
    pub parser: ParserStats,
    /// Frame assembler counters.
    pub stream: StreamStats,
    /// Frames assembled but not delivered (no request, or older than it).
    pub frames_skipped: u32,
}

/// The Carmine driver over a byte source `S`, with `B` the work buffer for
/// one frame of shifts (`width · height` `u16`s; a `&mut [u16]`, an array, a
/// `Vec`). `P` bounds a packet's payload (see [`frame`]).
pub struct Carmine<S, B, const P: usize = DEFAULT_STAGING> {
    source: S,
    config: CarmineConfig,
    parser: PacketParser,
    assembler: FrameAssembler<B, P>,
    table: ShiftToDepth,
    rx: [u8; RX_LEN],
    rx_pos: usize,
    rx_len: usize,
    /// `Some(n)`: deliver the first frame whose start index exceeds `n`.
    request: Option<u32>,
    skipped: u32,
}

impl<S: PacketSource, B: AsMut<[u16]> + AsRef<[u16]>> Carmine<S, B> {
    /// A driver reading `source` into `work` (exactly `width · height`),
    /// staging packets of up to [`DEFAULT_STAGING`] bytes.
    pub fn new(source: S, work: B, config: CarmineConfig) -> Result<Self, CarmineError> {
        Carmine::with_staging(source, work, config)
    }
}

impl<S: PacketSource, B: AsMut<[u16]> + AsRef<[u16]>, const P: usize> Carmine<S, B, P> {
    /// [`Carmine::new`] with a staging capacity of `P` bytes.
    pub fn with_staging(source: S, work: B, config: CarmineConfig) -> Result<Self, CarmineError> {
        config
            .intrinsics
            .validate()
            .map_err(|_| CarmineError::Config)?;
        if work.as_ref().len() != config.intrinsics.pixel_count() || config.device_clock_hz == 0 {
            return Err(CarmineError::Config);
        }
        let table = ShiftToDepth::new(&config.shift_to_depth).ok_or(CarmineError::Config)?;
        Ok(Carmine {
            source,
            parser: PacketParser::new(
                config
                    .max_packet
                    .min((P + packet::HEADER_LEN).min(65_535) as u16),
            ),
            assembler: FrameAssembler::new(work, config.format, config.incomplete),
            table,
            config,
            rx: [0; RX_LEN],
            rx_pos: 0,
            rx_len: 0,
            request: None,
            skipped: 0,
        })
    }

    /// The counters (sequence gaps, lost packets, dropped frames, …).
    pub fn stats(&self) -> CarmineStats {
        CarmineStats {
            parser: self.parser.stats(),
            stream: self.assembler.stats(),
            frames_skipped: self.skipped,
        }
    }

    /// The shift-to-depth table in use.
    pub fn table(&self) -> &ShiftToDepth {
        &self.table
    }

    /// The byte source.
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// Takes the assembler's ready frame: converted into `buf` when it
    /// answers the request, counted as skipped otherwise.
    fn deliver_ready(&mut self, buf: &mut [u16]) -> Option<FrameMeta> {
        let frame = self.assembler.take_ready()?;
        match self.request {
            Some(after) if frame.index.wrapping_sub(after) as i32 > 0 => {
                self.request = None;
                self.table.convert(self.assembler.shifts(), buf);
                Some(FrameMeta {
                    intrinsics: self.config.intrinsics,
                    frame_id: frame.index,
                    device_time_us: self.micros(frame.device_ticks),
                    complete: frame.complete,
                })
            }
            _ => {
                self.skipped += 1;
                None
            }
        }
    }

    fn micros(&self, ticks: u64) -> u64 {
        (ticks as u128 * 1_000_000 / self.config.device_clock_hz as u128) as u64
    }
}

impl<S, B, const P: usize> ErrorType for Carmine<S, B, P> {
    type Error = CarmineError;
}

impl<S: PacketSource, B: AsMut<[u16]> + AsRef<[u16]>, const P: usize> DepthCamera
    for Carmine<S, B, P>
{
    fn intrinsics(&mut self) -> Result<Intrinsics, Self::Error> {
        Ok(self.config.intrinsics)
    }

    fn start_capture(&mut self) -> Result<(), Self::Error> {
        self.request = Some(self.assembler.capture_mark());
        Ok(())
    }

    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, Self::Error> {
        let expected = self.config.intrinsics.pixel_count();
        if buf.len() != expected {
            return Err(CarmineError::BufferSize {
                expected,
                actual: buf.len(),
            });
        }
        for _ in 0..self.config.reads_per_poll.max(1) {
            if self.rx_pos >= self.rx_len {
                self.rx_pos = 0;
                self.rx_len = 0;
                match self.source.poll_read(&mut self.rx) {
                    Ok(0) => return Ok(None),
                    Ok(n) => self.rx_len = n.min(RX_LEN),
                    Err(e) => {
                        // The stream is over: a frame waiting for the header
                        // after its end packet is settled now (once; later
                        // polls see nothing waiting and report the error).
                        if e == SourceError::Disconnected && self.assembler.frame_waiting() {
                            self.assembler
                                .end_of_stream(self.parser.at_packet_boundary());
                            if let Some(meta) = self.deliver_ready(buf) {
                                return Ok(Some(meta));
                            }
                        }
                        return Err(CarmineError::Source(e));
                    }
                }
            }
            // Feed until a frame is ready or the chunk is used up.
            while self.rx_pos < self.rx_len {
                let used = self
                    .parser
                    .feed(&self.rx[self.rx_pos..self.rx_len], &mut self.assembler);
                self.rx_pos += used;
                if let Some(meta) = self.deliver_ready(buf) {
                    return Ok(Some(meta));
                }
            }
        }
        Ok(None)
    }
}
