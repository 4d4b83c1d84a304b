//! Commands the controller emits for the devices (drained by `poll_command`).

use super::backend::{GraspId, ViewId};
use crate::math::Pose;

/// A command for the firmware to carry out on the devices.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Command {
    /// Move the wrist camera to view `view` at `pose` (`world_from_camera`);
    /// answer with `handle_camera_arrived`.
    MoveCamera {
        /// The view of Ξ.
        view: ViewId,
        /// Its pose.
        pose: Pose,
    },
    /// Capture one depth frame at the current view; answer with
    /// `handle_frame` or `handle_capture_failed`.
    Capture {
        /// The view the camera is at.
        view: ViewId,
    },
    /// Execute the reach-to-grasp trajectory of `grasp` (fetch it from the
    /// backend); answer with `handle_execution_done`.
    Execute {
        /// τ*.
        grasp: GraspId,
    },
    /// Stop every motion now and hold.
    Stop,
}

/// A fault a device reports to the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum DeviceFault {
    /// The requested pose cannot be reached (the view is excluded).
    Unreachable,
    /// The device did not answer in time.
    Timeout,
    /// Any other device error.
    Error,
}
