//! The simulated Carmine as a hal [`DepthCamera`] device: it renders the scene
//! from wherever the simulated arm's wrist is ([`crate::arm::Wrist`]) and
//! delivers the frame one frame period (33 ms at 30 fps) of virtual time after
//! the request, in the same buffer format the real driver fills.

use std::sync::Arc;
use std::time::Duration;

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::clock::Instant;
use gazegrasp_hal::camera::{self as hal_camera, DepthCamera, FrameMeta};

use crate::arm::{SimClock, Wrist};
use crate::camera::{CarmineConfig, RenderError, RenderedFrame, SimCamera};
use crate::scene::Scene;

/// Errors of the simulated camera device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraDeviceError {
    /// The caller's buffer is not `width · height` pixels.
    BufferSize,
    /// Rendering failed (bad configuration or a non-finite wrist pose).
    Render(RenderError),
}

impl core::fmt::Display for CameraDeviceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CameraDeviceError::BufferSize => {
                f.write_str("simulated camera: buffer size does not match the image")
            }
            CameraDeviceError::Render(e) => write!(f, "simulated camera: {e}"),
        }
    }
}

impl std::error::Error for CameraDeviceError {}

impl hal_camera::Error for CameraDeviceError {
    fn kind(&self) -> hal_camera::ErrorKind {
        match self {
            CameraDeviceError::BufferSize => hal_camera::ErrorKind::BufferSize,
            CameraDeviceError::Render(RenderError::NonFinitePose) => hal_camera::ErrorKind::Other,
            CameraDeviceError::Render(_) => hal_camera::ErrorKind::Config,
        }
    }
}

/// The simulated camera device. See the module docs.
#[derive(Debug)]
pub struct SimDepthCamera {
    scene: Arc<Scene>,
    camera: SimCamera,
    wrist: Wrist,
    clock: SimClock,
    /// Virtual time from request to delivery.
    pub frame_period: Duration,
    pending: Option<(Instant, RenderedFrame)>,
    last: Option<RenderedFrame>,
    frame_id: u32,
}

impl SimDepthCamera {
    /// A camera over `scene` carried by `wrist`, with noise seed `seed`.
    pub fn new(
        scene: Arc<Scene>,
        config: CarmineConfig,
        seed: u64,
        wrist: Wrist,
        clock: SimClock,
    ) -> Result<SimDepthCamera, RenderError> {
        Ok(SimDepthCamera {
            scene,
            camera: SimCamera::new(config, seed)?,
            wrist,
            clock,
            frame_period: Duration::from_micros(33_333),
            pending: None,
            last: None,
            frame_id: 0,
        })
    }

    /// The last delivered frame with its ground-truth labels and true pose.
    pub fn last_frame(&self) -> Option<&RenderedFrame> {
        self.last.as_ref()
    }

    /// The scene being rendered.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// `(frames rendered, frames delivered)`: with the noise seed, all that
    /// decides the next frame (for checkpoints).
    pub fn counters(&self) -> (u64, u32) {
        (self.camera.frame_count(), self.frame_id)
    }

    /// True while a requested frame has not been delivered.
    pub fn is_capturing(&self) -> bool {
        self.pending.is_some()
    }

    /// Resumes the counters saved by [`SimDepthCamera::counters`], dropping
    /// any frame in flight.
    pub fn restore_counters(&mut self, rendered: u64, delivered: u32) {
        self.camera.set_frame_count(rendered);
        self.frame_id = delivered;
        self.pending = None;
    }
}

impl hal_camera::ErrorType for SimDepthCamera {
    type Error = CameraDeviceError;
}

impl DepthCamera for SimDepthCamera {
    fn intrinsics(&mut self) -> Result<Intrinsics, CameraDeviceError> {
        Ok(self.camera.config().intrinsics)
    }

    fn start_capture(&mut self) -> Result<(), CameraDeviceError> {
        let pose = self.wrist.camera_pose();
        let f = self
            .camera
            .capture(&self.scene, &pose, true)
            .map_err(CameraDeviceError::Render)?;
        let ready = self.clock.now().saturating_add(self.frame_period);
        self.pending = Some((ready, f));
        Ok(())
    }

    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, CameraDeviceError> {
        let ready = match &self.pending {
            None => return Ok(None),
            Some((t, _)) => *t,
        };
        if self.clock.now() < ready {
            return Ok(None);
        }
        let Some((_, f)) = self.pending.take() else {
            return Ok(None);
        };
        if buf.len() != f.depth.len() {
            return Err(CameraDeviceError::BufferSize);
        }
        buf.copy_from_slice(&f.depth);
        let meta = FrameMeta {
            intrinsics: f.intrinsics,
            frame_id: self.frame_id,
            device_time_us: ready.as_micros(),
            complete: true,
        };
        self.frame_id = self.frame_id.wrapping_add(1);
        self.last = Some(f);
        Ok(Some(meta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{ArmConfig, SimArm};
    use crate::scene::builtin_scene;
    use gazegrasp_core::views::ViewSet;
    use gazegrasp_hal::arm::Arm;

    #[test]
    fn frame_arrives_after_one_period_from_the_wrist_pose() {
        let clock = SimClock::new(Instant::ZERO);
        let xi = ViewSet::standard();
        let mut arm = SimArm::new(ArmConfig::default(), clock.clone(), *xi.head());
        let scene = Arc::new(builtin_scene("mug1").unwrap());
        let cfg = CarmineConfig::qvga();
        let mut cam =
            SimDepthCamera::new(scene.clone(), cfg, 4, arm.wrist(), clock.clone()).unwrap();
        let target = *xi.get(9).unwrap();
        let t = arm.move_to(&target).unwrap();
        clock.set(t);
        assert!(arm.poll_arrived().unwrap());
        let mut buf = vec![0u16; 320 * 240];
        assert_eq!(cam.poll_capture(&mut buf).unwrap(), None);
        cam.start_capture().unwrap();
        assert_eq!(cam.poll_capture(&mut buf).unwrap(), None);
        clock.advance(Duration::from_millis(34));
        let mut small = vec![0u16; 10];
        assert_eq!(
            cam.poll_capture(&mut small),
            Err(CameraDeviceError::BufferSize)
        );
        cam.start_capture().unwrap();
        clock.advance(Duration::from_millis(34));
        let meta = cam.poll_capture(&mut buf).unwrap().unwrap();
        assert_eq!(meta.intrinsics, cfg.intrinsics);
        assert!(meta.complete);
        // The same frame as rendering directly from the target pose (frame 1:
        // the second capture of this camera).
        let direct = crate::camera::render(&scene, &cfg, &target, 4, 1, false).unwrap();
        assert_eq!(buf, direct.depth);
        assert_eq!(cam.last_frame().unwrap().world_from_camera, target);
    }
}
