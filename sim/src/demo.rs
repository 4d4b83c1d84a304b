//! Making demonstrations: one grasp of each type on a training object, recorded
//! in the `.ggd` format of [`gazegrasp_core::grasp::demo`].
//!
//! The training objects are primitives that are *not* among the paper's 14 test
//! objects: a 30 × 50 × 80 mm box for the pinch and a 70 mm × 150 mm cylinder
//! for the power grasp, each standing on the table at the origin. A
//! demonstration is recorded as a person would teach it: the hand is placed by a
//! hand-designed pose with an open pre-grasp configuration, the fingers close
//! on the true shape until they touch it (the judge's closure), and the judge
//! must accept the result before anything is written. The cloud is the object's
//! visible surface (no bottom face: it stands on the table) sampled analytically
//! every 3 mm with exact normals, its curvatures estimated from 1.5 cm
//! neighbourhoods ([`crate::grasp_features`]) as a camera's cloud would get them.
//!
//! `gazegrasp demo --type pinch|power --out FILE` writes the file; the committed
//! `sim/demos/{pinch,power}.ggd` are its output and a test checks they are
//! reproduced byte for byte.

use crate::judge::{Judge, JudgeWorld, Verdict};
use gazegrasp_core::grasp::demo::{DemoHeader, GraspType, encode};
use gazegrasp_core::grasp::synthetic;
use gazegrasp_core::hand::{HandConfig, LinkId};
use gazegrasp_core::math::{Mat3, Point3, Pose, Rot3, Vec3};
use gazegrasp_core::surface::SurfacePoint;
use parry3d::shape::{Cuboid, Cylinder, SharedShape};

/// Sampling step of the demonstration clouds, m.
pub const DEMO_SPACING: f32 = 0.003;
/// Neighbourhood radius of the demonstration clouds' curvature estimates, m.
pub const DEMO_FEATURE_RADIUS: f32 = 0.015;

/// A training object standing on the table (z = 0).
#[derive(Clone)]
pub struct TrainingObject {
    /// Its name (stored in the demonstration).
    pub name: &'static str,
    /// The true shape in its own frame.
    pub shape: SharedShape,
    /// Where it stands.
    pub world_from_object: Pose,
    /// Mass, kg.
    pub mass: f32,
    /// Its cloud: the surface without the bottom face, every 3 mm.
    pub cloud: Vec<SurfacePoint>,
}

impl TrainingObject {
    /// The judge's view of the object on a table at z = 0.
    pub fn world(&self) -> JudgeWorld<'_> {
        JudgeWorld {
            object: self.shape.0.as_ref(),
            world_from_object: self.world_from_object,
            mass: self.mass,
            com: Point3::from(self.world_from_object.translation.vector),
            table_z: Some(0.0),
            others: &[],
        }
    }
}

/// Box for the pinch: 30 mm (x) × 50 mm (y) × 80 mm (z), 120 g.
pub const PINCH_BOX_HALF: Vec3 = Vec3::new(0.015, 0.025, 0.04);
/// Cylinder for the power grasp: radius 35 mm, height 150 mm, 300 g.
pub const POWER_CYLINDER: (f32, f32) = (0.035, 0.15);

/// The training object of a grasp type.
pub fn training_object(t: GraspType) -> TrainingObject {
    match t {
        GraspType::Pinch => {
            let h = PINCH_BOX_HALF;
            let mut cloud = Vec::new();
            synthetic::box_surface(Vec3::new(0.0, 0.0, h.z), h, DEMO_SPACING, false, |p| {
                cloud.push(p)
            });
            crate::grasp_features::estimate_curvatures(&mut cloud, DEMO_FEATURE_RADIUS);
            TrainingObject {
                name: "train_box",
                shape: SharedShape::new(Cuboid::new(h)),
                world_from_object: Pose::translation(0.0, 0.0, h.z),
                mass: 0.12,
                cloud,
            }
        }
        GraspType::Power => {
            let (r, hgt) = POWER_CYLINDER;
            let mut cloud = Vec::new();
            synthetic::cylinder_surface(Vec3::zeros(), r, hgt, DEMO_SPACING, false, |p| {
                cloud.push(p)
            });
            crate::grasp_features::estimate_curvatures(&mut cloud, DEMO_FEATURE_RADIUS);
            // parry's cylinder is along its y axis, centred: stand it up.
            let pose = Pose::from_parts(
                Vec3::new(0.0, 0.0, hgt / 2.0).into(),
                Rot3::from_axis_angle(&Vec3::x_axis(), core::f32::consts::FRAC_PI_2),
            );
            TrainingObject {
                name: "train_cylinder",
                shape: SharedShape::new(Cylinder::new(hgt / 2.0, r)),
                world_from_object: pose,
                mass: 0.3,
                cloud,
            }
        }
    }
}

/// The hand-designed part of a demonstration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoSetup {
    /// Hand pose at the grasp.
    pub world_from_hand: Pose,
    /// Open configuration the hand approaches with.
    pub pre_grasp: HandConfig,
    /// Configuration the fingers close toward (they stop on contact).
    pub target: HandConfig,
    /// Approach direction in the hand frame.
    pub approach: Vec3,
}

fn hand_pose(x: Vec3, y: Vec3, origin: Vec3) -> Pose {
    let z = x.cross(&y);
    let m = Mat3::from_columns(&[x, y, z]);
    Pose::from_parts(
        origin.into(),
        Rot3::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m)),
    )
}

/// The designed setup of a grasp type (see the module doc).
pub fn demo_setup(t: GraspType) -> DemoSetup {
    match t {
        GraspType::Pinch => {
            // From above: fingers point down (hand y = −z), the pinch axis (hand
            // x) along world x, fingers spread along world y. Thumb pad on the
            // box's +x face, index and middle on its −x face, at mid-height
            // and at the thumb's height: pads offset in height would make a
            // couple that friction across the 30 mm box cannot balance (the
            // judge lets the box twist out). Ring and little stay curled out
            // of the way.
            let pre = HandConfig::new([
                [0.2, 0.2, 0.05],
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                [0.0, 1.4835, 1.1345],
                [0.0, 1.4835, 1.1345],
            ]);
            let target = HandConfig::new([
                [0.2, 1.0, 0.3],
                [0.0, 0.35, 0.25],
                [0.0, 0.35, 0.25],
                [0.0, 1.4835, 1.1345],
                [0.0, 1.4835, 1.1345],
            ]);
            // The hand pitched 30° about world y (thumb side down) about a
            // point over the box, so the thumb, shorter than the fingers,
            // meets the box at their height.
            let tilt = Rot3::from_axis_angle(&Vec3::y_axis(), 30f32.to_radians());
            let pivot = Vec3::new(0.0, 0.0, 0.06);
            let origin = pivot + tilt * (Vec3::new(-0.08, 0.023, 0.22) - pivot);
            DemoSetup {
                world_from_hand: hand_pose(tilt * Vec3::x(), tilt * -Vec3::z(), origin),
                pre_grasp: pre,
                target,
                approach: Vec3::y(),
            }
        }
        GraspType::Power => {
            // From the side: palm facing +x, fingers along world −y wrapping the
            // cylinder horizontally, finger spread vertical.
            let pre = HandConfig::new([[0.0, 0.1, 0.0]; 5]);
            let target = HandConfig::new([[0.0, 1.4, 1.1]; 5]);
            DemoSetup {
                world_from_hand: hand_pose(Vec3::x(), -Vec3::y(), Vec3::new(-0.055, 0.16, 0.08)),
                pre_grasp: pre,
                target,
                approach: Vec3::y(),
            }
        }
    }
}

/// A recorded demonstration.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The header as written.
    pub header: DemoHeader,
    /// The cloud as written.
    pub cloud: Vec<SurfacePoint>,
    /// The links touching the object at the grasp.
    pub contacts: Vec<LinkId>,
    /// The judge's reason for accepting the demonstration.
    pub reason: String,
}

/// Why a demonstration could not be recorded.
#[derive(Clone, Debug, PartialEq)]
pub enum DemoBuildError {
    /// The judge does not accept the demonstrated grasp.
    Rejected(String),
    /// Encoding failed.
    Encode(String),
}

impl core::fmt::Display for DemoBuildError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DemoBuildError::Rejected(r) => write!(f, "demonstration rejected by the judge: {r}"),
            DemoBuildError::Encode(r) => write!(f, "demonstration encoding failed: {r}"),
        }
    }
}

impl std::error::Error for DemoBuildError {}

/// Records the demonstration of `t`: places the hand, closes the fingers on the
/// true shape, and checks with the judge (approach from the pre-grasp pose
/// included) that the grasp lifts the object.
pub fn record(t: GraspType) -> Result<Recorded, DemoBuildError> {
    let obj = training_object(t);
    let setup = demo_setup(t);
    let judge = Judge::default();
    let world = obj.world();
    let grasp = judge.close(
        &world,
        &setup.world_from_hand,
        &setup.pre_grasp,
        &setup.target,
    );
    let traj: gazegrasp_core::hand::Trajectory = gazegrasp_core::hand::Trajectory::reach_to_grasp(
        &gazegrasp_core::hand::Waypoint {
            world_from_hand: setup.world_from_hand,
            config: grasp,
        },
        &setup.pre_grasp,
        &(setup.world_from_hand.rotation * setup.approach),
        0.1,
        8,
        4,
    )
    .map_err(|e| DemoBuildError::Rejected(e.to_string()))?;
    let j = judge.judge(&traj, &world, &[]);
    if j.verdict != Verdict::Success {
        return Err(DemoBuildError::Rejected(j.reason));
    }
    let header = DemoHeader {
        grasp_type: t,
        object: heapless::String::try_from(obj.name)
            .map_err(|_| DemoBuildError::Encode("name".into()))?,
        world_from_hand: setup.world_from_hand,
        grasp,
        pre_grasp: setup.pre_grasp,
        approach: setup.approach,
        points: obj.cloud.len() as u32,
    };
    let contacts = Judge::contact_links(&j.contacts);
    Ok(Recorded {
        header,
        cloud: obj.cloud,
        contacts,
        reason: j.reason,
    })
}

/// Encodes a recorded demonstration as `.ggd` bytes.
pub fn to_bytes(rec: &Recorded) -> Result<Vec<u8>, DemoBuildError> {
    let mut buf = vec![0u8; 1024 + 64 * rec.cloud.len()];
    let n = encode(&rec.header, &rec.cloud, &mut buf)
        .map_err(|e| DemoBuildError::Encode(e.to_string()))?;
    buf.truncate(n);
    Ok(buf)
}
