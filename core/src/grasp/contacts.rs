//! The chosen grasp as the paper's view selection needs it: contacts
//! C = [(w_i, p_i, n_i)], the trajectory τ and the finger-link normals F_τ.
//!
//! The contacts are the cloud points near the planned link contacts (the pads of
//! the involved links at the final waypoint): every point within
//! `radius` of a pad, with weight `exp(−λ d²)` — falling off exponentially with
//! the squared distance d to the pad, as in the contact models — normalised to
//! sum to 1 (the paper's normalised w_i, Eq 4). Each contact's normal n_i is the
//! surface normal on the side the link touches: the cloud normal, flipped when
//! the link sits behind the observed surface (a back-side contact on a thin
//! surface). F_τ holds the pad normals of the links that have contacts.
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

use super::model::GraspModel;
use super::planner::{Candidate, GraspError, Planner};
use crate::hand::{LINKS, LinkId, Pad, Trajectory};
use crate::math::Vec3;
use crate::surface::SurfacePoint;

/// Default contact capacity of a [`GraspPlan`].
pub const CONTACT_CAPACITY: usize = 128;

/// One contact c_i = (w_i, p_i, n_i) with the link it belongs to.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Contact {
    /// Normalised weight w_i.
    pub weight: f32,
    /// Contact location p_i (a cloud point), world frame.
    pub p: Vec3,
    /// Surface normal n_i on the contacted side (unit).
    pub n: Vec3,
    /// The planned link.
    pub link: LinkId,
}

/// The chosen grasp with what the view selection and the executor need.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspPlan<const M: usize = CONTACT_CAPACITY> {
    /// The candidate.
    pub candidate: Candidate,
    /// Its reach-to-grasp trajectory τ.
    pub trajectory: Trajectory,
    /// The contacts C, heaviest kept when more than `M` qualify.
    pub contacts: heapless::Vec<Contact, M>,
    /// F_τ: pads (point, outward normal) of the links with contacts at the
    /// final waypoint.
    pub finger_normals: heapless::Vec<Pad, LINKS>,
}

/// Contact extraction parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactConfig {
    /// Points farther than this from a pad are not contacts, m.
    pub radius: f32,
    /// λ of `exp(−λ d²)`, 1/m².
    pub lambda: f32,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            radius: 0.015,
            lambda: 1.0e4,
        }
    }
}

impl Planner {
    /// Contacts, τ and F_τ of a candidate on `cloud` (a linear scan of the
    /// cloud; done once per chosen grasp).
    pub fn describe<const K: usize, const C: usize, const M: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        candidate: &Candidate,
        cfg: &ContactConfig,
    ) -> Result<GraspPlan<M>, GraspError> {
        if !crate::math::pose_is_finite(&candidate.world_from_hand) {
            return Err(GraspError::NonFinite);
        }
        let trajectory = self
            .trajectory(model, &candidate.world_from_hand, &candidate.config)
            .map_err(|_| GraspError::NonFinite)?;
        let pads = self
            .hand
            .pads(&candidate.world_from_hand, &candidate.config);
        let mut contacts: heapless::Vec<Contact, M> = heapless::Vec::new();
        let mut has = [false; LINKS];
        let r2 = cfg.radius * cfg.radius;
        for s in cloud {
            if !crate::math::is_finite3(&s.p) || !crate::math::is_finite3(&s.n) {
                continue;
            }
            for l in 0..LINKS {
                if !model.involved[l] {
                    continue;
                }
                let pad = &pads[l];
                let d2 = (s.p - pad.point).norm_squared();
                if d2 > r2 {
                    continue;
                }
                // Only points the pad faces (not those behind the link).
                let toward = s.p - pad.point;
                if toward.dot(&pad.normal) < -0.005 {
                    continue;
                }
                let n = if (pad.point - s.p).dot(&s.n) >= 0.0 {
                    s.n
                } else {
                    -s.n
                };
                let c = Contact {
                    weight: libm::expf(-cfg.lambda * d2),
                    p: s.p,
                    n,
                    link: LinkId(l as u8),
                };
                has[l] = true;
                if let Err(c) = contacts.push(c) {
                    let mut lightest = 0;
                    for (i, k) in contacts.iter().enumerate() {
                        if k.weight < contacts[lightest].weight {
                            lightest = i;
                        }
                    }
                    if contacts[lightest].weight < c.weight {
                        contacts[lightest] = c;
                    }
                }
            }
        }
        let total: f32 = contacts.iter().map(|c| c.weight).sum();
        if total > 0.0 {
            for c in contacts.iter_mut() {
                c.weight /= total;
            }
        }
        let mut finger_normals = heapless::Vec::new();
        for l in 0..LINKS {
            if has[l] {
                let _ = finger_normals.push(pads[l]);
            }
        }
        Ok(GraspPlan {
            candidate: *candidate,
            trajectory,
            contacts,
            finger_normals,
        })
    }
}
