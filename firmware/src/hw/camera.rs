//! Depth cameras of the hardware path: the Carmine driver replaying the frame
//! of a capture recorded at the arm's current view ([`ViewReplayCamera`]),
//! and the simulated camera that records such a capture as it goes
//! ([`RecordingCamera`]).
//!
//! A replayed stream cannot know where the arm is, so the replay camera asks
//! a [`PoseSource`] (the arm's wrist) at each [`DepthCamera::start_capture`],
//! looks up the frames recorded at that pose ([`Capture::frames_at`]) and
//! decodes the first one not yet used (the last one again once all are used)
//! through a fresh [`Carmine`] driver over a [`ReplaySource`] of exactly that
//! frame's packets: the bytes pass the real packet parser, frame assembler,
//! PS-compressed decoder and shift-to-depth table. A frame is delivered one
//! frame period (30 fps) after the request, like the simulated camera's, so
//! a replayed trial runs on the same instants as the recording one. A
//! capture at a pose where nothing was recorded is an error.

use std::time::Duration;

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::clock::Instant;
use gazegrasp_core::math::Pose;
use gazegrasp_hal::camera::{self as hal_camera, DepthCamera, Error as _, ErrorKind, FrameMeta};
use gazegrasp_hal::carmine::replay::ReplaySource;
use gazegrasp_hal::carmine::{Carmine, CarmineConfig, CarmineError, CarmineStats};
use gazegrasp_hal::time::Clock;
use gazegrasp_sim::arm::Wrist;

use super::capture::{Capture, CaptureRecorder};

/// Where the camera is: the arm's report of `world_from_camera`.
pub trait PoseSource {
    /// The camera pose now.
    fn camera_pose(&mut self) -> Pose;
}

impl PoseSource for Wrist {
    fn camera_pose(&mut self) -> Pose {
        Wrist::camera_pose(self)
    }
}

/// Bytes per read of the replayed endpoint (a USB bulk transfer's worth).
pub const REPLAY_CHUNK: usize = 4096;

/// Frame period of the Carmine at 30 fps.
pub const FRAME_PERIOD: Duration = Duration::from_micros(33_333);

/// Errors of the replay camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReplayError {
    /// Nothing was recorded at the camera's current pose.
    NoFrameHere,
    /// The driver failed on the recorded bytes.
    Driver(CarmineError),
    /// The driver read the whole frame without delivering it.
    Stalled,
}

impl core::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ReplayError::NoFrameHere => f.write_str("no frame recorded at the camera's pose"),
            ReplayError::Driver(e) => write!(f, "Carmine driver: {e}"),
            ReplayError::Stalled => f.write_str("recorded frame did not assemble"),
        }
    }
}

impl std::error::Error for ReplayError {}

impl hal_camera::Error for ReplayError {
    fn kind(&self) -> ErrorKind {
        match self {
            ReplayError::NoFrameHere => ErrorKind::Other,
            ReplayError::Driver(e) => e.kind(),
            ReplayError::Stalled => ErrorKind::FrameLost,
        }
    }
}

/// Counters of the replay camera.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayStats {
    /// Frames delivered.
    pub delivered: u32,
    /// Of those, frames the driver marked incomplete.
    pub incomplete: u32,
    /// Captures refused: nothing recorded at the pose.
    pub missing: u32,
    /// Depth packets the driver parsed, summed over captures.
    pub depth_packets: u32,
    /// Sequence gaps the driver counted, summed over captures.
    pub sequence_gaps: u32,
}

struct Pending<'a> {
    driver: Box<Carmine<ReplaySource<'a>, Vec<u16>>>,
    ready: Instant,
}

/// The Carmine driver over the capture's frame for the current view. See the
/// module docs.
pub struct ViewReplayCamera<'a, W, K> {
    capture: &'a Capture,
    config: CarmineConfig,
    pose: W,
    clock: K,
    used: Vec<bool>,
    pending: Option<Pending<'a>>,
    stats: ReplayStats,
    /// Time from request to delivery.
    pub frame_period: Duration,
}

impl<'a, W: PoseSource, K: Clock> ViewReplayCamera<'a, W, K> {
    /// A camera replaying `capture`, asking `pose` where it is and `clock`
    /// what time it is.
    pub fn new(capture: &'a Capture, pose: W, clock: K) -> ViewReplayCamera<'a, W, K> {
        let config = CarmineConfig {
            intrinsics: capture.calibration.intrinsics,
            shift_to_depth: capture.calibration.shift_to_depth,
            format: capture.format,
            ..CarmineConfig::CARMINE_1_09
        };
        ViewReplayCamera {
            capture,
            config,
            pose,
            clock,
            used: vec![false; capture.frames.len()],
            pending: None,
            stats: ReplayStats::default(),
            frame_period: FRAME_PERIOD,
        }
    }

    /// The counters.
    pub fn stats(&self) -> ReplayStats {
        self.stats
    }

    fn now(&mut self) -> Instant {
        self.clock.now().unwrap_or(Instant::ZERO)
    }

    fn account(&mut self, s: &CarmineStats) {
        self.stats.depth_packets += s.stream.depth_packets;
        self.stats.sequence_gaps += s.stream.sequence_gaps;
    }
}

impl<W, K> hal_camera::ErrorType for ViewReplayCamera<'_, W, K> {
    type Error = ReplayError;
}

impl<W: PoseSource, K: Clock> DepthCamera for ViewReplayCamera<'_, W, K> {
    fn intrinsics(&mut self) -> Result<Intrinsics, ReplayError> {
        Ok(self.config.intrinsics)
    }

    fn start_capture(&mut self) -> Result<(), ReplayError> {
        self.pending = None;
        let pose = self.pose.camera_pose();
        let here = self.capture.frames_at(&pose);
        let Some(&i) = here.iter().find(|&&i| !self.used[i]).or(here.last()) else {
            self.stats.missing += 1;
            log::warn!("replay: no frame recorded at the camera pose {pose:?}");
            return Err(ReplayError::NoFrameHere);
        };
        self.used[i] = true;
        let bytes = self
            .capture
            .frame_bytes(i)
            .ok_or(ReplayError::NoFrameHere)?;
        let pixels = self.config.intrinsics.pixel_count();
        let mut driver = Carmine::new(
            ReplaySource::new(bytes, REPLAY_CHUNK),
            vec![0u16; pixels],
            self.config,
        )
        .map_err(ReplayError::Driver)?;
        driver.start_capture().map_err(ReplayError::Driver)?;
        let ready = self.now().saturating_add(self.frame_period);
        self.pending = Some(Pending {
            driver: Box::new(driver),
            ready,
        });
        Ok(())
    }

    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, ReplayError> {
        let now = self.now();
        match &self.pending {
            None => return Ok(None),
            Some(p) if now < p.ready => return Ok(None),
            Some(_) => {}
        }
        let Some(mut p) = self.pending.take() else {
            return Ok(None);
        };
        // The frame's bytes are in memory: read them all now (bounded by the
        // frame's length), so delivery does not depend on the read size.
        let polls = p.driver.source_mut().remaining() / REPLAY_CHUNK + 2;
        for _ in 0..polls {
            match p.driver.poll_capture(buf) {
                Ok(None) => continue,
                Ok(Some(meta)) => {
                    let s = p.driver.stats();
                    self.account(&s);
                    self.stats.delivered += 1;
                    if !meta.complete {
                        self.stats.incomplete += 1;
                    }
                    return Ok(Some(meta));
                }
                Err(e) => {
                    let s = p.driver.stats();
                    self.account(&s);
                    return Err(ReplayError::Driver(e));
                }
            }
        }
        Err(ReplayError::Stalled)
    }
}

/// A camera that records a [`Capture`] of what another camera delivers,
/// handing on each frame quantised as the replay will decode it. The frame's
/// pose comes from `pose` (the arm's wrist).
pub struct RecordingCamera<C, W> {
    inner: C,
    pose: W,
    recorder: Option<CaptureRecorder>,
    error: Option<String>,
}

impl<C, W> RecordingCamera<C, W> {
    /// Records what `inner` delivers.
    pub fn new(inner: C, pose: W, recorder: CaptureRecorder) -> RecordingCamera<C, W> {
        RecordingCamera {
            inner,
            pose,
            recorder: Some(recorder),
            error: None,
        }
    }

    /// The recorder, once (`None` afterwards), and the first recording
    /// failure if there was one.
    pub fn take(&mut self) -> (Option<CaptureRecorder>, Option<String>) {
        (self.recorder.take(), self.error.take())
    }
}

impl<C, W> hal_camera::ErrorType for RecordingCamera<C, W> {
    type Error = ErrorKind;
}

impl<C: DepthCamera, W: PoseSource> DepthCamera for RecordingCamera<C, W> {
    fn intrinsics(&mut self) -> Result<Intrinsics, ErrorKind> {
        self.inner.intrinsics().map_err(|e| e.kind())
    }

    fn start_capture(&mut self) -> Result<(), ErrorKind> {
        self.inner.start_capture().map_err(|e| e.kind())
    }

    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, ErrorKind> {
        let got = self.inner.poll_capture(buf).map_err(|e| e.kind())?;
        if got.is_some() {
            let pose = self.pose.camera_pose();
            if let Some(r) = self.recorder.as_mut() {
                if let Err(e) = r.record(&pose, buf) {
                    self.error.get_or_insert(format!("{e:#}"));
                    return Err(ErrorKind::Other);
                }
            }
        }
        Ok(got)
    }
}
