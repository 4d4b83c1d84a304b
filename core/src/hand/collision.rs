//! Collision shapes and contact surfaces of the DLR/HIT II links.
//!
//! Every link is covered by oriented boxes ([`Obb`]) sized from DOMAIN.md: the
//! palm (x ±0.03 m, z ±0.04 widening to ±0.06 at y = 0.115) as two boxes plus a
//! small block carrying the thumb's base, finger links as boxes — proximal
//! 20×55×24 mm, middle 20×25×20 mm, distal 25 mm long (its 20→14 mm taper
//! approximated by a 17 mm box). These are the shapes the planner checks against
//! the object cloud Γ, the judge against the true meshes, and the safety phase
//! sweeps along τ to find the voxels Λc (Eq 15).
//!
//! Each link also has a contact surface: its pad, a point in the link frame and
//! the pad's outward normal (−z for finger links, +x for the palm). The pad
//! normals of the links in contact at the end of τ are the paper's finger-link
//! normals F_τ (Eq 4), which point *into* the object, opposite to the surface
//! normals n_i at the contacts.

use super::kinematics::{Finger, HandConfig, HandModel, LINKS, LinkId, Phalanx};
use super::obb::Obb;
use crate::math::{Pose, Vec3};

/// Number of collision boxes of the hand.
pub const HAND_BOXES: usize = 3 + 3 * super::kinematics::FINGERS;

/// One box of a link: its centre and half extents in the link frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkBox {
    /// The link the box belongs to.
    pub link: LinkId,
    /// Centre in the link frame, m.
    pub center: Vec3,
    /// Half extents along the link frame's axes, m.
    pub half: Vec3,
}

const PROXIMAL_BOX: (Vec3, Vec3) = (Vec3::new(0.0, 0.0275, 0.0), Vec3::new(0.010, 0.0275, 0.012));
const MIDDLE_BOX: (Vec3, Vec3) = (Vec3::new(0.0, 0.0125, 0.0), Vec3::new(0.010, 0.0125, 0.010));
const DISTAL_BOX: (Vec3, Vec3) = (
    Vec3::new(0.0, 0.0125, 0.0),
    Vec3::new(0.0085, 0.0125, 0.0085),
);

/// The boxes of the hand, palm first; finger boxes follow link order, so box
/// `3 + k` belongs to link `1 + k`.
pub const LINK_BOXES: [LinkBox; HAND_BOXES] = {
    let mut out = [LinkBox {
        link: LinkId::PALM,
        center: Vec3::new(0.0, 0.03, 0.0),
        half: Vec3::new(0.03, 0.03, 0.05),
    }; HAND_BOXES];
    out[1] = LinkBox {
        link: LinkId::PALM,
        center: Vec3::new(0.0, 0.086, 0.0),
        half: Vec3::new(0.03, 0.026, 0.06),
    };
    // The thumb's mounting block between the palm face and the thumb base.
    out[2] = LinkBox {
        link: LinkId::PALM,
        center: Vec3::new(0.046, 0.075, -0.044),
        half: Vec3::new(0.016, 0.012, 0.012),
    };
    let mut k = 0;
    while k < 3 * super::kinematics::FINGERS {
        let (c, h) = match k % 3 {
            0 => PROXIMAL_BOX,
            1 => MIDDLE_BOX,
            _ => DISTAL_BOX,
        };
        out[3 + k] = LinkBox {
            link: LinkId(1 + k as u8),
            center: c,
            half: h,
        };
        k += 1;
    }
    out
};

/// The pad of a link: contact reference point and outward pad normal, both in
/// the link frame.
pub fn link_pad(link: LinkId) -> (Vec3, Vec3) {
    match link.finger_phalanx() {
        None => (Vec3::new(0.03, 0.06, 0.0), Vec3::x()),
        Some((_, Phalanx::Proximal)) => (Vec3::new(0.0, 0.0275, -0.012), -Vec3::z()),
        Some((_, Phalanx::Middle)) => (Vec3::new(0.0, 0.0125, -0.010), -Vec3::z()),
        Some((_, Phalanx::Distal)) => (Vec3::new(0.0, 0.018, -0.0085), -Vec3::z()),
    }
}

/// A link's pad in the world: contact point and outward pad normal (an element
/// of F_τ when the link is in contact).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pad {
    /// The link.
    pub link: LinkId,
    /// Contact reference point, world frame.
    pub point: Vec3,
    /// Unit outward normal of the pad (pointing into the grasped object).
    pub normal: Vec3,
}

impl HandModel {
    /// The hand's collision boxes at `world_from_hand` and `config`, in world
    /// coordinates, in the order of [`LINK_BOXES`] (use it to know each box's
    /// link). This is what the safety phase sweeps along τ (Λc, Eq 15).
    pub fn collision_boxes(
        &self,
        world_from_hand: &Pose,
        config: &HandConfig,
    ) -> [Obb; HAND_BOXES] {
        let links = self.link_poses_world(world_from_hand, config);
        core::array::from_fn(|i| {
            let b = &LINK_BOXES[i];
            Obb::from_frame(&links[b.link.index()], b.center, b.half)
        })
    }

    /// The collision boxes of the three links of one finger (proximal, middle,
    /// distal), in world coordinates.
    pub fn finger_boxes(
        &self,
        world_from_hand: &Pose,
        config: &HandConfig,
        finger: Finger,
    ) -> [Obb; 3] {
        let p = self.finger_link_poses(config, finger);
        core::array::from_fn(|k| {
            let b = &LINK_BOXES[3 + 3 * finger.index() + k];
            Obb::from_frame(&(world_from_hand * p[k]), b.center, b.half)
        })
    }

    /// The pad of every link in the world.
    pub fn pads(&self, world_from_hand: &Pose, config: &HandConfig) -> [Pad; LINKS] {
        let links = self.link_poses_world(world_from_hand, config);
        core::array::from_fn(|i| {
            let id = LinkId(i as u8);
            let (p, n) = link_pad(id);
            Pad {
                link: id,
                point: (links[i] * nalgebra::Point3::from(p)).coords,
                normal: links[i].rotation * n,
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_cover_their_links() {
        let h = HandModel::dlr_hit_ii();
        let c = HandConfig::new([[0.1, 0.5, 0.4]; 5]);
        let pose = Pose::translation(0.1, -0.2, 0.3);
        let boxes = h.collision_boxes(&pose, &c);
        let links = h.link_poses_world(&pose, &c);
        for (i, b) in boxes.iter().enumerate() {
            let link = LINK_BOXES[i].link;
            // Every finger box contains its link's joint axis segment.
            if link != LinkId::PALM {
                let len = match link.finger_phalanx().unwrap().1 {
                    Phalanx::Proximal => 0.055,
                    _ => 0.025,
                };
                let a = links[link.index()] * nalgebra::Point3::new(0.0, 0.001, 0.0);
                let z = links[link.index()] * nalgebra::Point3::new(0.0, len - 0.001, 0.0);
                assert!(b.contains(&a.coords) && b.contains(&z.coords), "box {i}");
            }
        }
        // The fingertip reference lies on (within 2 mm of) the distal box.
        for f in Finger::ALL {
            let tip = pose * h.fingertip(&c, f);
            let d = boxes[3 + 3 * f.index() + 2].signed_distance(&tip.coords);
            assert!(d.abs() < 0.002, "{d}");
        }
        // Pads lie on their box surfaces, normals point out of them.
        let pads = h.pads(&pose, &c);
        for (i, lb) in LINK_BOXES.iter().enumerate().skip(3) {
            let pad = pads[lb.link.index()];
            assert!(boxes[i].signed_distance(&pad.point).abs() < 1e-4);
            assert!(boxes[i].signed_distance(&(pad.point + pad.normal * 0.003)) > 0.0029);
        }
        // Palm pad is on the palm's inner face.
        assert!(
            boxes[0].signed_distance(&pads[0].point).abs() < 1e-4
                || boxes[1].signed_distance(&pads[0].point).abs() < 1e-4
        );
    }

    #[test]
    fn open_hand_boxes_do_not_overlap_across_fingers() {
        let h = HandModel::dlr_hit_ii();
        let boxes = h.collision_boxes(&Pose::identity(), &HandConfig::OPEN);
        // Distal links of adjacent fingers are apart when the hand is open.
        for f in 1..4 {
            let a = boxes[3 + 3 * f + 2];
            let b = boxes[3 + 3 * (f + 1) + 2];
            assert!(!a.intersects(&b), "fingers {f} and {}", f + 1);
        }
    }
}
