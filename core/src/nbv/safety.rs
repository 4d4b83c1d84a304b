//! The probability that a reach-to-grasp trajectory collides: Eqs 15–16.
//!
//! Λc is the set of voxels the hand's collision shapes pass through along τ,
//! without the planned final contacts (the links meant to touch the object
//! may touch it). With p_s the occupancy probability of voxel s,
//!
//! κ(τ, Λc) = Σ_{s ∈ Λc} ln(1 − p_s)   (Eq 16),
//! p_collision = 1 − exp(κ)             (Eq 15).
//!
//! Two modelling choices are configuration ([`CollisionModel`]):
//!
//! - unknown voxels take the prior `p_unknown` (½: nothing is known);
//! - voxels the map classifies free (log-odds below the occupancy threshold)
//!   contribute `free_weight` × their ln(1 − p). With OctoMap's clamping a free
//!   voxel keeps p ≥ 0.1192, so counting each of the thousands a hand sweeps at
//!   full weight would make every trajectory certain to collide; the default
//!   weight 0 treats a voxel the sensor has seen through as empty, which is
//!   what the map's free classification means.
//!
//! Safety views (Eq 17) maximise u2 over the visible part of Λc; that is the
//! visibility pass of [`super::grid`] with Λc marked.

use super::gain::probability;

/// How voxel probabilities enter κ.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CollisionModel {
    /// Prior occupancy of an unknown voxel.
    pub p_unknown: f32,
    /// Weight of voxels classified free.
    pub free_weight: f32,
    /// The map's occupancy threshold, log-odds.
    pub occupied_l: f32,
}

impl Default for CollisionModel {
    fn default() -> Self {
        CollisionModel {
            p_unknown: 0.5,
            free_weight: 0.0,
            occupied_l: 0.0,
        }
    }
}

/// κ and its parts over a set of voxels.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kappa {
    /// κ of Eq 16 (≤ 0).
    pub kappa: f64,
    /// Voxels in Λc.
    pub voxels: u32,
    /// Of which unknown.
    pub unknown: u32,
    /// Of which occupied.
    pub occupied: u32,
}

impl Kappa {
    /// p_collision of Eq 15.
    pub fn p_collision(&self) -> f32 {
        (1.0 - libm::exp(self.kappa)) as f32
    }
}

impl CollisionModel {
    /// ln(1 − p_s) for one voxel, weighted as configured (`None` = unknown).
    pub fn term(&self, l: Option<f32>) -> f64 {
        match l {
            None => libm::log(1.0 - self.p_unknown.clamp(0.0, 0.999_999) as f64),
            Some(l) => {
                let p = probability(l).clamp(0.0, 0.999_999) as f64;
                let t = libm::log(1.0 - p);
                if l < self.occupied_l {
                    t * self.free_weight as f64
                } else {
                    t
                }
            }
        }
    }

    /// κ over the voxels' log-odds (`None` = unknown).
    pub fn kappa(&self, voxels: impl IntoIterator<Item = Option<f32>>) -> Kappa {
        let mut k = Kappa::default();
        for l in voxels {
            k.voxels += 1;
            match l {
                None => k.unknown += 1,
                Some(l) if l >= self.occupied_l => k.occupied += 1,
                _ => {}
            }
            k.kappa += self.term(l);
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nbv::gain::logodds;

    #[test]
    fn kappa_hand_computed() {
        let m = CollisionModel {
            p_unknown: 0.5,
            free_weight: 1.0,
            occupied_l: 0.0,
        };
        // One unknown (p = ½), one at p = 0.2, one at p = 0.9.
        let k = m.kappa([None, Some(logodds(0.2)), Some(logodds(0.9))]);
        let want = (0.5f64).ln() + (0.8f64).ln() + (0.1f64).ln();
        assert!((k.kappa - want).abs() < 1e-5, "{} vs {want}", k.kappa);
        assert_eq!((k.voxels, k.unknown, k.occupied), (3, 1, 1));
        let p = k.p_collision();
        assert!((p - (1.0 - 0.5 * 0.8 * 0.1) as f32).abs() < 1e-5);
    }

    #[test]
    fn known_free_voxels_do_not_count_by_default() {
        let m = CollisionModel::default();
        let free = Some(logodds(0.1192));
        let k = m.kappa(core::iter::repeat_n(free, 10_000));
        assert_eq!(k.p_collision(), 0.0);
        // One unknown voxel among them: p = ½.
        let k = m.kappa(core::iter::repeat_n(free, 100).chain(core::iter::once(None)));
        assert!((k.p_collision() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn empty_set_is_safe_and_occupied_is_near_certain() {
        let m = CollisionModel::default();
        assert_eq!(m.kappa(core::iter::empty()).p_collision(), 0.0);
        let k = m.kappa([Some(logodds(0.971))]);
        assert!((k.p_collision() - 0.971).abs() < 1e-4);
    }
}
