//! The DLR/HIT II hand: joint configuration, limits, coupling and forward
//! kinematics of every link.
//!
//! Facts from DOMAIN.md (Liu et al., IROS 2008; Golem's DLRHitHandII model):
//! five identical fingers, each with four joints and three degrees of freedom —
//! J1 abduction about the finger's z axis, J2, J3, J4 flexion about −x at
//! y = 0, 0.055 and 0.080 m along the finger, the distal J4 coupled 1:1 to the
//! middle J3. Fifteen degrees of freedom in all.
//!
//! # Frames
//!
//! The hand frame: fingers point along +y, the palm's inner face (the side the
//! fingers close toward) faces +x, and the fingers are spread along z (index at
//! −z, little at +z). A finger's own frame, as in Golem, has the finger along its
//! +y, the abduction axis along its +z and flexion about its −x, so flexing bends
//! the finger toward its −z: the finger pad faces −z in every link frame. For the
//! four fingers the base rotation maps finger (x, y, z) to hand (z, y, −x) — pads
//! face the palm side +x — followed by the splay about the abduction axis (index
//! 5°, middle 0°, ring −5°, little −10°; positive splay turns the finger toward
//! hand −z).
//!
//! The thumb's base rotation is our choice (DOMAIN.md: not public in quotable
//! form). We mount it opposed to the fingers: its flexion plane is the hand's x–y
//! plane, like the fingers', but mirrored, so flexing moves the thumb tip toward
//! −x, toward the finger pads. At zero flexion the thumb points along
//! (sin β, cos β, 0) with β = [`THUMB_TILT`] = 50° (leaning out, away from the
//! palm, so the hand opens wide) and its pad faces (−cos β, sin β, 0); at
//! J2 = 50° it points straight along +y in front of the palm. Its abduction
//! swings it across the palm width (hand z), so it can oppose the index or the
//! middle finger. Finger and thumb pads face each other across the hand's x axis:
//! that is the opposition.
//!
//! Links are numbered [`LinkId`]: 0 is the palm, then proximal, middle and distal
//! of thumb, index, middle, ring and little.
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

use crate::math::{Point3, Pose, Rot3, Vec3};

/// Number of fingers (thumb included).
pub const FINGERS: usize = 5;
/// Joints per finger on the wire (J1..J4, J4 coupled to J3).
pub const JOINTS_PER_FINGER: usize = 4;
/// Degrees of freedom per finger (J1, J2, J3 = J4).
pub const DOF_PER_FINGER: usize = 3;
/// Degrees of freedom of the hand.
pub const DOF: usize = FINGERS * DOF_PER_FINGER;
/// Number of links: the palm plus three per finger.
pub const LINKS: usize = 1 + 3 * FINGERS;

/// Lower joint limits per finger DOF (J1, J2, J3 = J4), radians.
pub const JOINT_MIN: [f32; DOF_PER_FINGER] = [-0.2618, 0.0, 0.0];
/// Upper joint limits per finger DOF (J1, J2, J3 = J4), radians.
pub const JOINT_MAX: [f32; DOF_PER_FINGER] = [0.2618, 1.4835, 1.1345];
/// Joint velocity limit, rad/s (±360°/s).
pub const JOINT_VELOCITY_MAX: f32 = core::f32::consts::TAU;

/// Proximal link length (J2 to J3), m.
pub const PROXIMAL_LENGTH: f32 = 0.055;
/// Middle link length (J3 to J4), m.
pub const MIDDLE_LENGTH: f32 = 0.025;
/// Distal link length (J4 to the tip), m.
pub const DISTAL_LENGTH: f32 = 0.025;
/// The fingertip reference point in the distal frame, m.
pub const FINGERTIP: Vec3 = Vec3::new(0.0, 0.025, -0.007);
/// The thumb's outward tilt β at zero flexion (our choice, see the module doc).
pub const THUMB_TILT: f32 = 50.0 * core::f32::consts::PI / 180.0;

/// Finger base positions in the hand frame, thumb first (DOMAIN.md).
pub const FINGER_BASES: [[f32; 3]; FINGERS] = [
    [0.0626, 0.0800, -0.0445],
    [-0.0025, 0.1087, -0.0368],
    [-0.0037, 0.1190, -0.0100],
    [-0.0025, 0.1140, 0.0168],
    [0.0010, 0.0950, 0.0434],
];
/// Splay of the four fingers about their abduction axes, degrees (index..little).
pub const FINGER_SPLAY_DEG: [f32; 4] = [5.0, 0.0, -5.0, -10.0];

/// Tolerance when checking the J3 = J4 coupling of wire-format joint values.
pub const COUPLING_TOLERANCE: f32 = 1e-3;

/// Errors of hand configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandError {
    /// A joint value or pose component is NaN or infinite.
    NonFinite,
    /// A joint value lies outside its limits.
    OutOfLimits,
    /// The distal joint differs from the middle joint (the 1:1 coupling).
    CouplingViolated,
    /// A fixed-capacity buffer is full.
    Capacity,
}

impl core::fmt::Display for HandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            HandError::NonFinite => "non-finite joint value or pose",
            HandError::OutOfLimits => "joint value outside its limits",
            HandError::CouplingViolated => "distal joint not coupled 1:1 to the middle joint",
            HandError::Capacity => "capacity exhausted",
        })
    }
}

impl core::error::Error for HandError {}

/// A finger of the hand.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum Finger {
    /// The thumb (finger 0).
    Thumb,
    /// The index finger.
    Index,
    /// The middle finger.
    Middle,
    /// The ring finger.
    Ring,
    /// The little finger.
    Little,
}

impl Finger {
    /// All fingers, thumb first.
    pub const ALL: [Finger; FINGERS] = [
        Finger::Thumb,
        Finger::Index,
        Finger::Middle,
        Finger::Ring,
        Finger::Little,
    ];

    /// Index 0..5, thumb first.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// A short lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Finger::Thumb => "thumb",
            Finger::Index => "index",
            Finger::Middle => "middle",
            Finger::Ring => "ring",
            Finger::Little => "little",
        }
    }
}

/// A phalanx of a finger.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum Phalanx {
    /// Between J2 and J3.
    Proximal,
    /// Between J3 and J4.
    Middle,
    /// After J4, carrying the fingertip.
    Distal,
}

/// A link of the hand: 0 is the palm, `1 + 3·finger + phalanx` the others.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct LinkId(pub u8);

impl LinkId {
    /// The palm.
    pub const PALM: LinkId = LinkId(0);

    /// The link of `finger`'s `phalanx`.
    pub const fn finger(finger: Finger, phalanx: Phalanx) -> LinkId {
        LinkId(1 + 3 * finger as u8 + phalanx as u8)
    }

    /// Index 0..[`LINKS`] (out-of-range ids map past the end; check with
    /// [`LinkId::is_valid`]).
    pub const fn index(self) -> usize {
        self.0 as usize
    }

    /// True for ids below [`LINKS`].
    pub const fn is_valid(self) -> bool {
        (self.0 as usize) < LINKS
    }

    /// The finger and phalanx, or `None` for the palm (and invalid ids).
    pub fn finger_phalanx(self) -> Option<(Finger, Phalanx)> {
        if self.0 == 0 || !self.is_valid() {
            return None;
        }
        let i = (self.0 - 1) as usize;
        let ph = match i % 3 {
            0 => Phalanx::Proximal,
            1 => Phalanx::Middle,
            _ => Phalanx::Distal,
        };
        Some((Finger::ALL[i / 3], ph))
    }

    /// A short name such as `"palm"` or `"index.distal"`.
    pub fn name(self) -> &'static str {
        const NAMES: [&str; LINKS] = [
            "palm",
            "thumb.proximal",
            "thumb.middle",
            "thumb.distal",
            "index.proximal",
            "index.middle",
            "index.distal",
            "middle.proximal",
            "middle.middle",
            "middle.distal",
            "ring.proximal",
            "ring.middle",
            "ring.distal",
            "little.proximal",
            "little.middle",
            "little.distal",
        ];
        NAMES.get(self.index()).copied().unwrap_or("invalid")
    }
}

/// A configuration of the 15 degrees of freedom: per finger (thumb first) the
/// abduction J1, the proximal flexion J2 and the middle flexion J3 (the distal
/// J4 follows J3). Radians.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandConfig {
    /// `[J1, J2, J3]` of each finger, thumb first.
    pub q: [[f32; DOF_PER_FINGER]; FINGERS],
}

impl Default for HandConfig {
    fn default() -> Self {
        HandConfig::OPEN
    }
}

impl HandConfig {
    /// All joints at zero: fingers straight, no abduction.
    pub const OPEN: HandConfig = HandConfig {
        q: [[0.0; DOF_PER_FINGER]; FINGERS],
    };

    /// A configuration from per-finger `[J1, J2, J3]`, clamped to the limits
    /// (non-finite values become 0).
    pub fn new(q: [[f32; DOF_PER_FINGER]; FINGERS]) -> HandConfig {
        HandConfig { q }.clamped()
    }

    /// A configuration from the 15 values in order thumb J1, J2, J3, index J1…
    pub fn from_flat(v: &[f32; DOF]) -> HandConfig {
        HandConfig::new(core::array::from_fn(|f| {
            core::array::from_fn(|j| v[f * DOF_PER_FINGER + j])
        }))
    }

    /// The 15 values, thumb J1 first.
    pub fn to_flat(&self) -> [f32; DOF] {
        core::array::from_fn(|i| self.q[i / DOF_PER_FINGER][i % DOF_PER_FINGER])
    }

    /// A configuration from all 20 joints (J1..J4 per finger). Rejects
    /// non-finite values, values out of limits, and J4 ≠ J3 (the coupling).
    pub fn from_joints(j: &[[f32; JOINTS_PER_FINGER]; FINGERS]) -> Result<HandConfig, HandError> {
        let mut q = [[0.0; DOF_PER_FINGER]; FINGERS];
        for f in 0..FINGERS {
            if j[f].iter().any(|v| !v.is_finite()) {
                return Err(HandError::NonFinite);
            }
            if (j[f][3] - j[f][2]).abs() > COUPLING_TOLERANCE {
                return Err(HandError::CouplingViolated);
            }
            for d in 0..DOF_PER_FINGER {
                if !(j[f][d] >= JOINT_MIN[d] && j[f][d] <= JOINT_MAX[d]) {
                    return Err(HandError::OutOfLimits);
                }
                q[f][d] = j[f][d];
            }
        }
        Ok(HandConfig { q })
    }

    /// All 20 joints of `finger` (J1..J4 with J4 = J3).
    pub fn finger_joints(&self, finger: Finger) -> [f32; JOINTS_PER_FINGER] {
        let q = self.q[finger.index()];
        [q[0], q[1], q[2], q[2]]
    }

    /// All 20 joints, finger by finger.
    pub fn joints(&self) -> [[f32; JOINTS_PER_FINGER]; FINGERS] {
        core::array::from_fn(|f| self.finger_joints(Finger::ALL[f]))
    }

    /// The configuration with every value clamped to its limits; non-finite
    /// values become 0 (inside every limit).
    pub fn clamped(&self) -> HandConfig {
        let mut q = self.q;
        for fq in q.iter_mut() {
            for (d, v) in fq.iter_mut().enumerate() {
                *v = if v.is_finite() {
                    v.clamp(JOINT_MIN[d], JOINT_MAX[d])
                } else {
                    0.0
                };
            }
        }
        HandConfig { q }
    }

    /// True when every value is finite and within its limits.
    pub fn within_limits(&self) -> bool {
        self.q.iter().all(|fq| {
            fq.iter()
                .enumerate()
                .all(|(d, v)| *v >= JOINT_MIN[d] && *v <= JOINT_MAX[d])
        })
    }

    /// Linear interpolation `(1 − t)·a + t·b`, clamped to the limits.
    pub fn lerp(a: &HandConfig, b: &HandConfig, t: f32) -> HandConfig {
        HandConfig {
            q: core::array::from_fn(|f| {
                core::array::from_fn(|d| a.q[f][d] + (b.q[f][d] - a.q[f][d]) * t)
            }),
        }
        .clamped()
    }

    /// Euclidean distance in joint space (15 values).
    pub fn distance(&self, other: &HandConfig) -> f32 {
        let mut s = 0.0;
        for f in 0..FINGERS {
            for d in 0..DOF_PER_FINGER {
                let e = self.q[f][d] - other.q[f][d];
                s += e * e;
            }
        }
        libm::sqrtf(s)
    }

    /// Largest absolute joint difference, radians.
    pub fn max_abs_difference(&self, other: &HandConfig) -> f32 {
        let mut m: f32 = 0.0;
        for f in 0..FINGERS {
            for d in 0..DOF_PER_FINGER {
                m = m.max((self.q[f][d] - other.q[f][d]).abs());
            }
        }
        m
    }
}

/// The kinematic model of the DLR/HIT II: finger bases and link geometry.
///
/// `HandModel::default()` is the DLR/HIT II of DOMAIN.md with the thumb of the
/// module doc. Link poses are `hand_from_link` (or `world_from_link` when a
/// `world_from_hand` is given): a link's frame sits at its proximal joint with the
/// link along +y and its pad facing −z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandModel {
    /// `hand_from_base` of each finger's J1 frame, thumb first.
    pub bases: [Pose; FINGERS],
}

impl Default for HandModel {
    fn default() -> Self {
        HandModel::dlr_hit_ii()
    }
}

impl HandModel {
    /// The DLR/HIT II.
    pub fn dlr_hit_ii() -> HandModel {
        // Finger (x, y, z) -> hand (z, y, -x): a rotation of -90° about y.
        let finger_rot = Rot3::from_axis_angle(&Vec3::y_axis(), -core::f32::consts::FRAC_PI_2);
        let bases = core::array::from_fn(|f| {
            let b = FINGER_BASES[f];
            let t = Vec3::new(b[0], b[1], b[2]);
            let rot = if f == 0 {
                thumb_rotation()
            } else {
                let splay = FINGER_SPLAY_DEG[f - 1] * core::f32::consts::PI / 180.0;
                finger_rot * Rot3::from_axis_angle(&Vec3::z_axis(), splay)
            };
            Pose::from_parts(t.into(), rot)
        });
        HandModel { bases }
    }

    /// `hand_from_link` of the three links of `finger` (proximal, middle,
    /// distal) at the clamped configuration.
    pub fn finger_link_poses(&self, config: &HandConfig, finger: Finger) -> [Pose; 3] {
        let c = config.clamped();
        let [j1, j2, j3, j4] = c.finger_joints(finger);
        let base = self.bases[finger.index()];
        let flex = |a: f32| Rot3::from_axis_angle(&Vec3::x_axis(), -a);
        let abd = Rot3::from_axis_angle(&Vec3::z_axis(), j1);
        let proximal = base * Pose::from_parts(Vec3::zeros().into(), abd * flex(j2));
        let middle =
            proximal * Pose::from_parts(Vec3::new(0.0, PROXIMAL_LENGTH, 0.0).into(), flex(j3));
        let distal = middle * Pose::from_parts(Vec3::new(0.0, MIDDLE_LENGTH, 0.0).into(), flex(j4));
        [proximal, middle, distal]
    }

    /// `hand_from_link` of every link at the clamped configuration; the palm's is
    /// the identity.
    pub fn link_poses(&self, config: &HandConfig) -> [Pose; LINKS] {
        let mut out = [Pose::identity(); LINKS];
        for f in Finger::ALL {
            let p = self.finger_link_poses(config, f);
            for (k, pose) in p.iter().enumerate() {
                out[1 + 3 * f.index() + k] = *pose;
            }
        }
        out
    }

    /// `world_from_link` of every link.
    pub fn link_poses_world(&self, world_from_hand: &Pose, config: &HandConfig) -> [Pose; LINKS] {
        let mut p = self.link_poses(config);
        for x in p.iter_mut() {
            *x = world_from_hand * *x;
        }
        p
    }

    /// `hand_from_link` of one link.
    pub fn link_pose(&self, config: &HandConfig, link: LinkId) -> Pose {
        match link.finger_phalanx() {
            None => Pose::identity(),
            Some((f, ph)) => self.finger_link_poses(config, f)[ph as usize],
        }
    }

    /// The fingertip reference point of `finger` in the hand frame.
    pub fn fingertip(&self, config: &HandConfig, finger: Finger) -> Point3 {
        self.finger_link_poses(config, finger)[2] * Point3::from(FINGERTIP)
    }
}

/// The thumb's base rotation (see the module doc): columns are the thumb frame's
/// x = hand −z, y = (sin β, cos β, 0), z = (cos β, −sin β, 0).
fn thumb_rotation() -> Rot3 {
    let (s, c) = (libm::sinf(THUMB_TILT), libm::cosf(THUMB_TILT));
    let m = crate::math::Mat3::from_columns(&[
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(s, c, 0.0),
        Vec3::new(c, -s, 0.0),
    ]);
    Rot3::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).norm() < tol
    }

    #[test]
    fn straight_middle_finger_tip_by_hand() {
        // Middle finger, all joints 0: base + 0.105 along hand +y, and the tip
        // reference's z = -0.007 (pad side) maps to hand +x.
        let h = HandModel::dlr_hit_ii();
        let tip = h.fingertip(&HandConfig::OPEN, Finger::Middle);
        let want = Vec3::new(-0.0037 + 0.007, 0.1190 + 0.105, -0.0100);
        assert!(close(tip.coords, want, 1e-6), "{tip:?}");
    }

    #[test]
    fn flexed_middle_finger_by_hand() {
        // Middle finger with J2 = 90°... limited to 85°, so use J2 = 60°,
        // J3 = J4 = 30°: the proximal bends 60° toward +x, the middle adds 30°
        // (90°), the distal another 30° (120°).
        let h = HandModel::dlr_hit_ii();
        let mut c = HandConfig::OPEN;
        c.q[2] = [0.0, 60f32.to_radians(), 30f32.to_radians()];
        let d = |deg: f32| {
            Vec3::new(
                libm::sinf(deg.to_radians()),
                libm::cosf(deg.to_radians()),
                0.0,
            )
        };
        let pad = |deg: f32| {
            Vec3::new(
                libm::cosf(deg.to_radians()),
                -libm::sinf(deg.to_radians()),
                0.0,
            )
        };
        let base = Vec3::new(-0.0037, 0.1190, -0.0100);
        let j3 = base + d(60.0) * 0.055;
        let j4 = j3 + d(90.0) * 0.025;
        let tip = j4 + d(120.0) * 0.025 + pad(120.0) * 0.007;
        let poses = h.link_poses(&c);
        let m = poses[LinkId::finger(Finger::Middle, Phalanx::Middle).index()];
        assert!(close(m.translation.vector, j3, 1e-6));
        let dist = poses[LinkId::finger(Finger::Middle, Phalanx::Distal).index()];
        assert!(close(dist.translation.vector, j4, 1e-6));
        assert!(close(h.fingertip(&c, Finger::Middle).coords, tip, 1e-6));
        // The distal pad normal (-z of the link) is `pad(120°)`.
        assert!(close(dist.rotation * -Vec3::z(), pad(120.0), 1e-6));
    }

    #[test]
    fn abduction_and_splay_by_hand() {
        // Index: splay 5° turns it toward -z; abduction +10° adds 10° more.
        let h = HandModel::dlr_hit_ii();
        let mut c = HandConfig::OPEN;
        c.q[1] = [10f32.to_radians(), 0.0, 0.0];
        let a = 15f32.to_radians();
        let base = Vec3::new(-0.0025, 0.1087, -0.0368);
        let dir = Vec3::new(0.0, libm::cosf(a), -libm::sinf(a));
        let want = base + dir * 0.105 + Vec3::new(0.007, 0.0, 0.0);
        assert!(close(h.fingertip(&c, Finger::Index).coords, want, 1e-6));
    }

    #[test]
    fn thumb_opposes_the_fingers() {
        let h = HandModel::dlr_hit_ii();
        let c = HandConfig::OPEN;
        // At zero flexion the thumb points (sin β, cos β, 0).
        let b = THUMB_TILT;
        let base = Vec3::new(0.0626, 0.08, -0.0445);
        let dir = Vec3::new(libm::sinf(b), libm::cosf(b), 0.0);
        let pad = Vec3::new(-libm::cosf(b), libm::sinf(b), 0.0);
        let want = base + dir * 0.105 + pad * 0.007;
        assert!(close(h.fingertip(&c, Finger::Thumb).coords, want, 1e-6));
        // Flexing the thumb moves its tip toward -x (toward the finger pads),
        // and thumb and index pads face each other.
        let mut f = HandConfig::OPEN;
        f.q[0][1] = 1.0;
        assert!(h.fingertip(&f, Finger::Thumb).x < h.fingertip(&c, Finger::Thumb).x - 0.03);
        let poses = h.link_poses(&c);
        let thumb_pad =
            poses[LinkId::finger(Finger::Thumb, Phalanx::Distal).index()].rotation * -Vec3::z();
        let index_pad =
            poses[LinkId::finger(Finger::Index, Phalanx::Distal).index()].rotation * -Vec3::z();
        assert!(thumb_pad.dot(&index_pad) < -0.5);
    }

    #[test]
    fn limits_and_coupling_are_enforced() {
        let c = HandConfig::new([[1.0, 2.0, -0.5]; FINGERS]);
        for f in 0..FINGERS {
            assert_eq!(c.q[f], [JOINT_MAX[0], JOINT_MAX[1], 0.0]);
        }
        assert!(c.within_limits());
        assert!(
            !HandConfig {
                q: [[0.0, 1.6, 0.0]; FINGERS]
            }
            .within_limits()
        );
        let nan = HandConfig::new([[f32::NAN, f32::INFINITY, 0.3]; FINGERS]);
        assert_eq!(nan.q[0], [0.0, 0.0, 0.3]);
        // Wire format: J4 must equal J3.
        let mut j = [[0.0, 0.5, 0.4, 0.4]; FINGERS];
        let ok = HandConfig::from_joints(&j).unwrap();
        assert_eq!(ok.finger_joints(Finger::Ring), [0.0, 0.5, 0.4, 0.4]);
        j[3][3] = 0.6;
        assert_eq!(
            HandConfig::from_joints(&j),
            Err(HandError::CouplingViolated)
        );
        j[3][3] = 0.4;
        j[1][1] = 1.6;
        assert_eq!(HandConfig::from_joints(&j), Err(HandError::OutOfLimits));
        j[1][1] = f32::NAN;
        assert_eq!(HandConfig::from_joints(&j), Err(HandError::NonFinite));
        // FK clamps: an out-of-limit config places links as the clamped one.
        let h = HandModel::dlr_hit_ii();
        let wild = HandConfig {
            q: [[0.0, 3.0, 3.0]; FINGERS],
        };
        let tame = wild.clamped();
        assert!(close(
            h.fingertip(&wild, Finger::Little).coords,
            h.fingertip(&tame, Finger::Little).coords,
            1e-7
        ));
        // Flat round trip.
        let r = HandConfig::new([[0.1, 0.2, 0.3]; FINGERS]);
        assert_eq!(HandConfig::from_flat(&r.to_flat()), r);
    }

    #[test]
    fn link_ids_round_trip() {
        for i in 1..LINKS as u8 {
            let (f, p) = LinkId(i).finger_phalanx().unwrap();
            assert_eq!(LinkId::finger(f, p), LinkId(i));
        }
        assert_eq!(LinkId::PALM.finger_phalanx(), None);
        assert_eq!(LinkId(16).name(), "invalid");
        assert_eq!(LinkId(6).name(), "index.distal");
    }
}
