//! The depth camera trait: a device that delivers depth images in the core's
//! `DEPTH_100_UM` format (one `u16` per pixel, 100 µm units, 0 = no return,
//! row-major) into a buffer the caller owns.
//!
//! Capture is split in two non-blocking calls so a sans-IO runner never waits
//! on the device: [`DepthCamera::start_capture`] asks for a *fresh* frame (one
//! whose exposure starts after the call, so a frame taken while the arm was
//! still moving is never delivered), and [`DepthCamera::poll_capture`] returns
//! `Ok(None)` until that frame is complete in the caller's buffer.
//! Implemented by the simulator's camera and by the Carmine driver
//! ([`crate::carmine`]).

use gazegrasp_core::camera::Intrinsics;

/// Kinds of depth-camera failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The caller's buffer does not hold exactly `width · height` pixels.
    BufferSize,
    /// No frame arrived within the driver's configured time.
    Timeout,
    /// The device is gone (unplugged, not found, transport closed).
    Disconnected,
    /// The device sent data that does not parse (bad header, bad encoding).
    Protocol,
    /// A frame was lost or cut short and the driver is configured to report
    /// that rather than deliver a frame marked incomplete.
    FrameLost,
    /// The camera's configuration (intrinsics, depth table) is unusable.
    Config,
    /// Any other failure.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ErrorKind::BufferSize => "depth buffer size does not match the camera",
            ErrorKind::Timeout => "depth camera timed out",
            ErrorKind::Disconnected => "depth camera disconnected",
            ErrorKind::Protocol => "depth camera stream is corrupt",
            ErrorKind::FrameLost => "depth frame lost",
            ErrorKind::Config => "depth camera configuration is unusable",
            ErrorKind::Other => "depth camera failure",
        })
    }
}

impl core::error::Error for ErrorKind {}

device_error_type!(ErrorKind, "a depth camera");

/// What came with a delivered frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    /// The intrinsics of this frame (its size is `intrinsics.width × height`).
    pub intrinsics: Intrinsics,
    /// The device's frame counter (consecutive frames differ by one; a larger
    /// step means frames were skipped).
    pub frame_id: u32,
    /// The device's timestamp of the frame, microseconds on the device's own
    /// clock (not the host's [`crate::time::Instant`]).
    pub device_time_us: u64,
    /// False when part of the frame was lost in transport; the missing pixels
    /// are 0 ("no return"), never pixels of another frame.
    pub complete: bool,
}

/// A depth camera.
pub trait DepthCamera: ErrorType {
    /// The intrinsics of the frames the camera currently delivers (their size
    /// is the buffer length [`DepthCamera::poll_capture`] needs).
    fn intrinsics(&mut self) -> Result<Intrinsics, Self::Error>;

    /// Requests one fresh frame: frames whose exposure began before this call
    /// are discarded. Calling it again abandons the previous request.
    fn start_capture(&mut self) -> Result<(), Self::Error>;

    /// Makes progress on the requested frame without blocking. `Ok(None)`:
    /// not ready yet (or nothing requested). `Ok(Some(meta))`: `buf`
    /// (exactly `width · height` pixels, 100 µm units) holds the frame and the
    /// request is consumed. On `Err` the request is abandoned and the content
    /// of `buf` is unspecified.
    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, Self::Error>;
}

impl<T: DepthCamera + ?Sized> DepthCamera for &mut T {
    fn intrinsics(&mut self) -> Result<Intrinsics, Self::Error> {
        T::intrinsics(self)
    }
    fn start_capture(&mut self) -> Result<(), Self::Error> {
        T::start_capture(self)
    }
    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, Self::Error> {
        T::poll_capture(self, buf)
    }
}
