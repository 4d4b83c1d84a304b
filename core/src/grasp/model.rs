//! Learning a grasp type from one demonstration: per-link contact models and the
//! hand-configuration model (Kopicki et al., IJRR 2015, §3–4).
//!
//! **Contact model** M_L of link L: every demonstration cloud point within δ of
//! the link's collision box contributes a kernel holding
//! - the link's pose relative to the point's local frame (z on the normal, x on
//!   the first principal direction): `u = point_frame⁻¹ ∘ world_from_link`;
//! - the point's surface feature, the principal curvatures (k1, k2);
//! - a weight `exp(−λ d²)` with d the point's distance to the link (metres, λ in
//!   1/m²; the default λ = 10⁴ gives 0.37 at 1 cm).
//!
//! A link whose kernels carry enough weight is *involved* in the grasp; only
//! involved links get query densities and contact experts.
//!
//! **Configuration model**: kernels at configurations along the straight path
//! from the pre-grasp to the grasp configuration (and a little beyond, as the
//! fingers would close further on contact), with an isotropic Gaussian in joint
//! space.
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

use super::demo::{Demonstration, GraspType};
use crate::hand::{HandConfig, HandModel, LINK_BOXES, LINKS, LinkId};
use crate::math::{Mat3, Pose, Rot3, Vec3, is_finite3};
use crate::surface::SurfacePoint;

/// Learning parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearnConfig {
    /// δ: points farther than this from a link contribute nothing, m.
    pub delta: f32,
    /// λ of the kernel weight `exp(−λ d²)`, 1/m².
    pub lambda: f32,
    /// Minimum summed kernel weight for a link to count as involved.
    pub min_link_weight: f32,
    /// How far past the grasp configuration the configuration model extends
    /// (fraction of the pre-grasp → grasp path).
    pub config_overshoot: f32,
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            delta: 0.01,
            lambda: 1.0e4,
            min_link_weight: 2.0,
            config_overshoot: 0.15,
        }
    }
}

/// Errors of learning.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LearnError {
    /// No link has enough demonstration points near it.
    NoContacts,
    /// The demonstration's pose or approach is not finite, or its rotation
    /// is not a unit quaternion.
    NonFinite,
}

impl core::fmt::Display for LearnError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            LearnError::NoContacts => "demonstration has no link in contact",
            LearnError::NonFinite => "demonstration pose not finite or not a rotation",
        })
    }
}

impl core::error::Error for LearnError {}

/// The local frame of a surface point as a pose (z on the normal, x on d1).
/// Re-orthonormalises `d1` against `n`; falls back to any perpendicular.
pub fn point_frame(p: &SurfacePoint) -> Pose {
    let z = unit_or(&p.n, Vec3::z());
    // A non-finite or huge `d1` (or one along `n`) falls back too.
    let x = p.d1 - z * z.dot(&p.d1);
    let x = if x.amax() > 1e-6 * p.d1.amax().max(1.0) {
        unit_or(&x, crate::surface::any_perpendicular(&z))
    } else {
        crate::surface::any_perpendicular(&z)
    };
    let y = z.cross(&x);
    let m = Mat3::from_columns(&[x, y, z]);
    Pose::from_parts(
        p.p.into(),
        Rot3::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m)),
    )
}

/// `v` scaled to unit length (scaled by its largest component first, so huge
/// finite vectors normalise too), or `fallback` when `v` is zero or not
/// finite.
fn unit_or(v: &Vec3, fallback: Vec3) -> Vec3 {
    let m = v.amax();
    if !(m > 0.0 && m.is_finite()) {
        return fallback;
    }
    (v / m)
        .try_normalize(1e-9)
        .filter(is_finite3)
        .unwrap_or(fallback)
}

/// One kernel of a contact model.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactKernel {
    /// The link's pose in the point's local frame (`point_frame⁻¹ ∘ world_from_link`).
    pub point_from_link: Pose,
    /// First principal curvature of the point, 1/m.
    pub k1: f32,
    /// Second principal curvature of the point, 1/m.
    pub k2: f32,
    /// Kernel weight `exp(−λ d²)`.
    pub weight: f32,
}

/// The contact model of one link: at most `K` kernels (the heaviest are kept).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactModel<const K: usize> {
    /// The kernels.
    pub kernels: heapless::Vec<ContactKernel, K>,
    /// Summed weight of all points within δ (including any not kept).
    pub total_weight: f32,
}

impl<const K: usize> ContactModel<K> {
    const fn empty() -> Self {
        ContactModel {
            kernels: heapless::Vec::new(),
            total_weight: 0.0,
        }
    }

    /// Adds a kernel; when full, replaces the lightest kernel if this one is
    /// heavier (ties keep the earlier one).
    fn offer(&mut self, k: ContactKernel) {
        self.total_weight += k.weight;
        if let Err(k) = self.kernels.push(k) {
            let mut lightest = 0;
            for (i, c) in self.kernels.iter().enumerate() {
                if c.weight < self.kernels[lightest].weight {
                    lightest = i;
                }
            }
            if let Some(slot) = self.kernels.get_mut(lightest) {
                if k.weight > slot.weight {
                    *slot = k;
                }
            }
        }
    }
}

/// The hand-configuration model: kernels along the pre-grasp → grasp path.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigModel<const C: usize> {
    /// Kernel centres, from the pre-grasp (first) past the grasp (last).
    pub kernels: heapless::Vec<HandConfig, C>,
    /// Index of the kernel nearest the demonstrated grasp configuration.
    pub grasp_index: usize,
}

impl<const C: usize> ConfigModel<C> {
    /// Squared joint-space distance to the nearest kernel.
    pub fn min_distance2(&self, q: &HandConfig) -> f32 {
        let mut best = f32::INFINITY;
        for k in &self.kernels {
            let d = k.distance(q);
            best = best.min(d * d);
        }
        best
    }

    /// The kernel at path parameter `t` ∈ [0, 1] (0 = pre-grasp, 1 = the last,
    /// past the grasp).
    pub fn at(&self, t: f32) -> HandConfig {
        let n = self.kernels.len();
        if n == 0 {
            return HandConfig::OPEN;
        }
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let s = t * (n - 1) as f32;
        let i = (libm::floorf(s) as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        HandConfig::lerp(&self.kernels[i], &self.kernels[j], s - i as f32)
    }
}

/// A learned grasp type: a contact model per link and a configuration model.
///
/// `K` is the kernel capacity of each contact model, `C` that of the
/// configuration model.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspModel<const K: usize = 96, const C: usize = 24> {
    /// The grasp type.
    pub grasp_type: GraspType,
    /// Contact model per link (empty for links not near the object).
    pub contacts: [ContactModel<K>; LINKS],
    /// Which links are involved (enough contact weight).
    pub involved: [bool; LINKS],
    /// The configuration model.
    pub config: ConfigModel<C>,
    /// The demonstrated grasp configuration.
    pub grasp_config: HandConfig,
    /// The demonstrated pre-grasp configuration.
    pub pre_grasp: HandConfig,
    /// Approach direction in the hand frame (unit).
    pub approach: Vec3,
    /// The demonstrated `world_from_hand` (in the demonstration cloud's frame).
    pub demo_pose: Pose,
    /// Centroid of the involved links' pads at the grasp, in the hand frame: the
    /// pivot of the planner's rotation moves.
    pub grasp_center: Vec3,
}

impl<const K: usize, const C: usize> GraspModel<K, C> {
    /// Learns the models from a demonstration.
    pub fn learn(demo: &Demonstration<'_>, cfg: &LearnConfig) -> Result<Self, LearnError> {
        let h = &demo.header;
        // A file can hold any quaternion: only a unit one is a rotation.
        let q_norm = h.world_from_hand.rotation.coords.norm();
        if !crate::math::pose_is_finite(&h.world_from_hand)
            || !is_finite3(&h.approach)
            || !((q_norm - 1.0).abs() <= 1e-3)
        {
            return Err(LearnError::NonFinite);
        }
        Self::learn_from_points(
            h.grasp_type,
            &h.world_from_hand,
            &h.grasp,
            &h.pre_grasp,
            &h.approach,
            demo.points(),
            cfg,
        )
    }

    /// Learns from explicit parts (the body of [`GraspModel::learn`]).
    pub fn learn_from_points(
        grasp_type: GraspType,
        world_from_hand: &Pose,
        grasp: &HandConfig,
        pre_grasp: &HandConfig,
        approach: &Vec3,
        points: impl Iterator<Item = SurfacePoint>,
        cfg: &LearnConfig,
    ) -> Result<Self, LearnError> {
        let hand = HandModel::dlr_hit_ii();
        let grasp = grasp.clamped();
        let pre = pre_grasp.clamped();
        let links = hand.link_poses_world(world_from_hand, &grasp);
        let boxes = hand.collision_boxes(world_from_hand, &grasp);
        let mut contacts: [ContactModel<K>; LINKS] =
            core::array::from_fn(|_| ContactModel::empty());
        for p in points {
            if !is_finite3(&p.p) || !is_finite3(&p.n) || !p.k1.is_finite() || !p.k2.is_finite() {
                continue;
            }
            // Distance from the point to each link (nearest of its boxes).
            let mut dist = [f32::INFINITY; LINKS];
            for (b, lb) in boxes.iter().zip(LINK_BOXES.iter()) {
                let d = b.signed_distance(&p.p).max(0.0);
                let l = lb.link.index();
                dist[l] = dist[l].min(d);
            }
            let frame = point_frame(&p);
            for (l, d) in dist.iter().enumerate() {
                if *d <= cfg.delta {
                    contacts[l].offer(ContactKernel {
                        point_from_link: frame.inv_mul(&links[l]),
                        k1: p.k1,
                        k2: p.k2,
                        weight: libm::expf(-cfg.lambda * d * d),
                    });
                }
            }
        }
        let involved: [bool; LINKS] =
            core::array::from_fn(|l| contacts[l].total_weight >= cfg.min_link_weight);
        if !involved.iter().any(|&b| b) {
            return Err(LearnError::NoContacts);
        }
        // Configuration kernels from t = 0 (pre-grasp) to 1 + overshoot.
        let mut config = ConfigModel {
            kernels: heapless::Vec::new(),
            grasp_index: 0,
        };
        let n = C.max(2);
        let over = cfg.config_overshoot.clamp(0.0, 1.0);
        let mut best = f32::INFINITY;
        for i in 0..n.min(C) {
            let t = (1.0 + over) * i as f32 / (n - 1) as f32;
            let q = HandConfig::lerp(&pre, &grasp, t);
            let d = (t - 1.0).abs();
            if d < best {
                best = d;
                config.grasp_index = config.kernels.len();
            }
            let _ = config.kernels.push(q);
        }
        let pads = hand.pads(&Pose::identity(), &grasp);
        let mut c = Vec3::zeros();
        let mut wsum = 0.0;
        for l in 0..LINKS {
            if involved[l] {
                c += pads[l].point * contacts[l].total_weight;
                wsum += contacts[l].total_weight;
            }
        }
        let grasp_center = if wsum > 0.0 { c / wsum } else { Vec3::zeros() };
        Ok(GraspModel {
            grasp_type,
            contacts,
            involved,
            config,
            grasp_config: grasp,
            pre_grasp: pre,
            approach: unit_or(approach, Vec3::x()),
            demo_pose: *world_from_hand,
            grasp_center,
        })
    }

    /// The involved links, ascending.
    pub fn involved_links(&self) -> impl Iterator<Item = LinkId> + '_ {
        (0..LINKS)
            .filter(|&l| self.involved[l])
            .map(|l| LinkId(l as u8))
    }
}
