//! The DLR/HIT II hand: kinematics, collision shapes, contact pads and the
//! reach-to-grasp trajectory τ.
//!
//! - [`kinematics`]: joint configuration (15 DOF, distal coupled 1:1 to middle),
//!   limits, forward kinematics of every link ([`HandModel`]).
//! - [`obb`]: oriented boxes with separating-axis tests ([`Obb`]).
//! - [`collision`]: the boxes covering palm and links
//!   ([`HandModel::collision_boxes`]) and the link pads whose normals are the
//!   paper's F_τ ([`HandModel::pads`]).
//! - [`trajectory`]: τ as fixed-capacity waypoints from pre-grasp to grasp
//!   ([`Trajectory`]).
//!
//! For the safety phase (Eqs 15–17): for each waypoint `w` of
//! [`Trajectory::waypoints`], `HandModel::default().collision_boxes(&w.world_from_hand,
//! &w.config)` gives the 18 world-frame boxes; the voxels they overlap
//! ([`Obb::intersects_aabb`]) form Λc.

pub mod collision;
pub mod kinematics;
pub mod obb;
pub mod trajectory;

pub use collision::{HAND_BOXES, LINK_BOXES, LinkBox, Pad, link_pad};
pub use kinematics::{
    DOF, FINGERS, Finger, HandConfig, HandError, HandModel, JOINT_MAX, JOINT_MIN, LINKS, LinkId,
    Phalanx,
};
pub use obb::Obb;
pub use trajectory::{TRAJECTORY_CAPACITY, Trajectory, Waypoint};
