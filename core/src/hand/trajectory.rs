//! The reach-to-grasp trajectory τ.
//!
//! A trajectory is a fixed-capacity list of waypoints, each a hand pose
//! (`world_from_hand`) and a 15-DOF configuration. It has two parts:
//!
//! 1. the *approach*: from the pre-grasp pose — the final pose backed off along
//!    the approach direction, fingers at the open pre-grasp configuration — in
//!    equal steps to the final pose, the fingers staying open;
//! 2. the *closure*: at the final pose, the fingers move from the pre-grasp
//!    configuration to the grasp configuration.
//!
//! [`Trajectory::closure_start`] is the index of the first waypoint at the final
//! pose. Anything touching the object before that waypoint is the paper's
//! unexpected collision (Fig. 2, 6); the voxels swept by the hand's boxes over all
//! waypoints are the paper's Λc (Eq 15). Consecutive waypoints are at most
//! `backoff / approach_steps` apart in translation (1.25 cm with the defaults),
//! finer than the smallest link box, so sampling the boxes at the waypoints is
//! enough to sweep the path; callers wanting finer sweeps interpolate with
//! [`Trajectory::sample`].

use super::kinematics::{HandConfig, HandError};
use crate::math::{Pose, Vec3, is_finite3, pose_is_finite};

/// Default waypoint capacity of a trajectory.
pub const TRAJECTORY_CAPACITY: usize = 16;
/// Default back-off of the pre-grasp pose along the approach direction, m.
pub const DEFAULT_BACKOFF: f32 = 0.10;
/// Default number of approach steps (waypoints after the pre-grasp one).
pub const DEFAULT_APPROACH_STEPS: usize = 8;
/// Default number of closure steps (waypoints after the first at the final pose).
pub const DEFAULT_CLOSURE_STEPS: usize = 4;

/// One waypoint of τ.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Waypoint {
    /// Pose of the hand frame in the world.
    pub world_from_hand: Pose,
    /// Joint configuration.
    pub config: HandConfig,
}

/// A reach-to-grasp trajectory τ with at most `N` waypoints.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trajectory<const N: usize = TRAJECTORY_CAPACITY> {
    waypoints: heapless::Vec<Waypoint, N>,
    closure_start: u16,
    approach: Vec3,
}

impl<const N: usize> Trajectory<N> {
    /// The trajectory approaching `grasp` along the world direction
    /// `approach_world` (the direction the hand moves in; normalised here) from
    /// `backoff` metres away with the fingers at `pre`, in `approach_steps`
    /// steps, then closing from `pre` to `grasp.config` in `closure_steps`
    /// steps.
    ///
    /// Needs `approach_steps + closure_steps + 1 ≤ N` waypoints; errors:
    /// [`HandError::Capacity`] if not, [`HandError::NonFinite`] for non-finite
    /// input or a zero approach direction.
    pub fn reach_to_grasp(
        grasp: &Waypoint,
        pre: &HandConfig,
        approach_world: &Vec3,
        backoff: f32,
        approach_steps: usize,
        closure_steps: usize,
    ) -> Result<Trajectory<N>, HandError> {
        if !pose_is_finite(&grasp.world_from_hand)
            || !is_finite3(approach_world)
            || !backoff.is_finite()
        {
            return Err(HandError::NonFinite);
        }
        let norm = approach_world.norm();
        if !(norm > 1e-6) {
            return Err(HandError::NonFinite);
        }
        if approach_steps + closure_steps + 1 > N {
            return Err(HandError::Capacity);
        }
        let a = approach_world / norm;
        let pre = pre.clamped();
        let fin = grasp.config.clamped();
        let mut wps = heapless::Vec::new();
        let steps = approach_steps.max(1) as f32;
        for i in 0..=approach_steps {
            let s = 1.0 - i as f32 / steps;
            let mut p = grasp.world_from_hand;
            p.translation.vector -= a * (backoff * s);
            wps.push(Waypoint {
                world_from_hand: p,
                config: pre,
            })
            .map_err(|_| HandError::Capacity)?;
        }
        for i in 1..=closure_steps {
            let t = i as f32 / closure_steps as f32;
            wps.push(Waypoint {
                world_from_hand: grasp.world_from_hand,
                config: HandConfig::lerp(&pre, &fin, t),
            })
            .map_err(|_| HandError::Capacity)?;
        }
        if closure_steps == 0 {
            if let Some(last) = wps.last_mut() {
                last.config = fin;
            }
        }
        Ok(Trajectory {
            waypoints: wps,
            closure_start: approach_steps as u16,
            approach: a,
        })
    }

    /// A trajectory from explicit waypoints; `closure_start` is the index of the
    /// first waypoint of the closure. Errors: [`HandError::Capacity`] when there
    /// are more than `N` waypoints or `closure_start` is past the end,
    /// [`HandError::NonFinite`] for a non-finite pose.
    pub fn from_waypoints(
        wps: &[Waypoint],
        closure_start: usize,
        approach_world: Vec3,
    ) -> Result<Trajectory<N>, HandError> {
        if closure_start >= wps.len().max(1) || wps.len() > N {
            return Err(HandError::Capacity);
        }
        let mut v = heapless::Vec::new();
        for w in wps {
            if !pose_is_finite(&w.world_from_hand) {
                return Err(HandError::NonFinite);
            }
            v.push(Waypoint {
                world_from_hand: w.world_from_hand,
                config: w.config.clamped(),
            })
            .map_err(|_| HandError::Capacity)?;
        }
        Ok(Trajectory {
            waypoints: v,
            closure_start: closure_start as u16,
            approach: approach_world.try_normalize(1e-9).unwrap_or(Vec3::zeros()),
        })
    }

    /// The waypoints, pre-grasp first, final grasp last.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints
    }

    /// Index of the first waypoint at the final pose (fingers still open); the
    /// closure runs from there to the end.
    pub fn closure_start(&self) -> usize {
        self.closure_start as usize
    }

    /// The approach direction in the world (unit; the direction the hand moves).
    pub fn approach(&self) -> Vec3 {
        self.approach
    }

    /// The pre-grasp waypoint (`None` for an empty trajectory).
    pub fn pre_grasp(&self) -> Option<&Waypoint> {
        self.waypoints.first()
    }

    /// The final grasp waypoint (`None` for an empty trajectory).
    pub fn grasp(&self) -> Option<&Waypoint> {
        self.waypoints.last()
    }

    /// The state at parameter `s` ∈ [0, len − 1] between waypoints
    /// (translation and joints linear, rotation by slerp). Clamped to the ends;
    /// `None` for an empty trajectory or non-finite `s`.
    pub fn sample(&self, s: f32) -> Option<Waypoint> {
        if !s.is_finite() || self.waypoints.is_empty() {
            return None;
        }
        let last = self.waypoints.len() - 1;
        let s = s.clamp(0.0, last as f32);
        let i = (libm::floorf(s) as usize).min(last);
        let t = s - i as f32;
        let a = &self.waypoints[i];
        let b = &self.waypoints[(i + 1).min(last)];
        let tr = a
            .world_from_hand
            .translation
            .vector
            .lerp(&b.world_from_hand.translation.vector, t);
        let rot = a
            .world_from_hand
            .rotation
            .try_slerp(&b.world_from_hand.rotation, t, 1e-6)
            .unwrap_or(a.world_from_hand.rotation);
        Some(Waypoint {
            world_from_hand: Pose::from_parts(tr.into(), rot),
            config: HandConfig::lerp(&a.config, &b.config, t),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rot3;

    #[test]
    fn reach_to_grasp_backs_off_and_closes() {
        let pose = Pose::from_parts(
            Vec3::new(0.1, 0.0, 0.2).into(),
            Rot3::from_euler_angles(0.3, -0.2, 1.0),
        );
        let fin = HandConfig::new([[0.0, 0.8, 0.6]; 5]);
        let pre = HandConfig::new([[0.0, 0.2, 0.1]; 5]);
        let g = Waypoint {
            world_from_hand: pose,
            config: fin,
        };
        let t: Trajectory =
            Trajectory::reach_to_grasp(&g, &pre, &Vec3::new(0.0, 0.0, -2.0), 0.1, 8, 4).unwrap();
        assert_eq!(t.waypoints().len(), 13);
        assert_eq!(t.closure_start(), 8);
        let first = t.pre_grasp().unwrap();
        // Backed off 10 cm against the approach (here: above the grasp).
        let d = first.world_from_hand.translation.vector - pose.translation.vector;
        assert!((d - Vec3::new(0.0, 0.0, 0.1)).norm() < 1e-6);
        assert_eq!(first.config, pre);
        // Fingers stay open until the closure, then reach the grasp config.
        for w in &t.waypoints()[..=8] {
            assert_eq!(w.config, pre);
        }
        assert_eq!(t.grasp().unwrap().config, fin);
        assert_eq!(t.grasp().unwrap().world_from_hand, pose);
        // Steps are 1.25 cm.
        for w in t.waypoints().windows(2) {
            let s = (w[1].world_from_hand.translation.vector
                - w[0].world_from_hand.translation.vector)
                .norm();
            assert!(s <= 0.0125 + 1e-6);
        }
        // Sampling halfway between two closure waypoints interpolates joints.
        let m = t.sample(10.5).unwrap();
        let want = HandConfig::lerp(&t.waypoints()[10].config, &t.waypoints()[11].config, 0.5);
        assert!(m.config.max_abs_difference(&want) < 1e-6);
        assert!(t.sample(f32::NAN).is_none());
    }

    #[test]
    fn capacity_and_bad_input_are_errors() {
        let g = Waypoint {
            world_from_hand: Pose::identity(),
            config: HandConfig::OPEN,
        };
        let r: Result<Trajectory<8>, _> =
            Trajectory::reach_to_grasp(&g, &HandConfig::OPEN, &Vec3::x(), 0.1, 8, 4);
        assert_eq!(r, Err(HandError::Capacity));
        let r: Result<Trajectory, _> =
            Trajectory::reach_to_grasp(&g, &HandConfig::OPEN, &Vec3::zeros(), 0.1, 8, 4);
        assert_eq!(r, Err(HandError::NonFinite));
        let r: Result<Trajectory, _> =
            Trajectory::reach_to_grasp(&g, &HandConfig::OPEN, &Vec3::x(), f32::NAN, 8, 4);
        assert_eq!(r, Err(HandError::NonFinite));
        let r: Result<Trajectory<4>, _> = Trajectory::from_waypoints(&[g; 5], 2, Vec3::x());
        assert_eq!(r, Err(HandError::Capacity));
    }
}
