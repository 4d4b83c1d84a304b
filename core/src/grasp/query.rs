//! Query densities: where each link could go on a new object (Kopicki et al.,
//! IJRR 2015, §5.1).
//!
//! For link L and the new cloud Γ, the query density Q_L is a mixture over link
//! poses, represented here by samples: draw a cloud point s, pick a kernel j of
//! L's contact model with probability proportional to its weight times the match
//! of curvatures (a Gaussian in (k1, k2)), and compose the point's frame with the
//! kernel's relative pose, `world_from_link = frame(s) ∘ spin ∘ u_j`. Where the
//! surface is umbilic (k1 ≈ k2: planes, spheres) the principal direction is
//! meaningless and the frame is spun by a uniform angle about the normal;
//! elsewhere by 0 or π (the sign of d1 is arbitrary too). Each sample becomes a
//! kernel of Q_L with the summed matching weight, Gaussian in position and
//! von Mises–Fisher-like (`exp(κ(|⟨q, q_j⟩| − 1))`) in orientation.
//!
//! Thin one-sided surfaces: with `both_sides`, half of the samples use the
//! point's *flipped* frame (normal negated, curvatures (−k2, −k1)), i.e. they
//! place the link against the unseen back of the observed surface. This is
//! Kopicki's assumption that a surface seen from one side may be grasped from
//! both, which is what makes looking at the back worthwhile (the paper, §III).

use super::grid::SortedGrid;
use super::model::{ContactModel, point_frame};
use crate::math::{Aabb, Pose, Rot3, Vec3};
use crate::rng::Prng;
use crate::surface::SurfacePoint;

/// One kernel of a query density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QueryKernel {
    /// Link origin, world frame.
    pub pos: Vec3,
    /// Link orientation, world frame.
    pub rot: Rot3,
    /// Normalised weight (the kernels of one density sum to 1).
    pub weight: f32,
    /// Running sum of the weights up to and including this kernel (for
    /// sampling by weight).
    pub cum: f32,
}

impl QueryKernel {
    /// A zero kernel, to fill caller-owned storage.
    pub const ZERO: QueryKernel = QueryKernel {
        pos: Vec3::new(0.0, 0.0, 0.0),
        rot: Rot3::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
        weight: 0.0,
        cum: 0.0,
    };
}

/// Bandwidths and options of query densities.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QueryConfig {
    /// Position bandwidth σ_p, m.
    pub sigma_pos: f32,
    /// Orientation concentration κ of `exp(κ(|⟨q, q_j⟩| − 1))`.
    pub kappa: f32,
    /// Curvature bandwidth, 1/m.
    pub sigma_curvature: f32,
    /// Below this |k1 − k2| (1/m) the frame is spun uniformly about the normal.
    pub umbilic_threshold: f32,
    /// Also place links on the unseen back of observed surfaces.
    pub both_sides: bool,
}

impl Default for QueryConfig {
    fn default() -> Self {
        QueryConfig {
            sigma_pos: 0.008,
            kappa: 20.0,
            sigma_curvature: 10.0,
            umbilic_threshold: 6.0,
            both_sides: true,
        }
    }
}

/// The query density of one link over caller-owned storage.
#[derive(Debug)]
pub struct QueryDensity<'a> {
    kernels: &'a mut [QueryKernel],
    len: usize,
    grid: SortedGrid<'a>,
}

impl<'a> QueryDensity<'a> {
    /// An empty density over `kernels` and `entries` (same length: the
    /// capacity).
    pub fn new(kernels: &'a mut [QueryKernel], entries: &'a mut [(u32, u32)]) -> Self {
        QueryDensity {
            kernels,
            len: 0,
            grid: SortedGrid::new(entries),
        }
    }

    /// Capacity in kernels.
    pub fn capacity(&self) -> usize {
        self.kernels.len().min(self.grid.capacity())
    }

    /// The kernels.
    pub fn kernels(&self) -> &[QueryKernel] {
        &self.kernels[..self.len]
    }

    /// Number of kernels.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there is no kernel.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Empties the density.
    pub fn clear(&mut self) {
        self.len = 0;
        self.grid.rebuild(core::iter::empty(), 1.0);
    }

    /// Draws up to `samples` kernels (bounded by the capacity) for a link with
    /// contact model `model` on `cloud`. Samples whose curvature matches no
    /// kernel are dropped. Returns the number of kernels kept.
    pub fn build<const K: usize>(
        &mut self,
        model: &ContactModel<K>,
        cloud: &[SurfacePoint],
        samples: usize,
        cfg: &QueryConfig,
        rng: &mut Prng,
    ) -> usize {
        self.len = 0;
        let n = samples.min(self.capacity());
        if cloud.is_empty() || model.kernels.is_empty() || n == 0 {
            self.grid.rebuild(core::iter::empty(), 1.0);
            return 0;
        }
        let inv2s2 = 1.0 / (2.0 * cfg.sigma_curvature * cfg.sigma_curvature).max(1e-9);
        let mut total = 0.0f32;
        for _ in 0..n {
            let s = &cloud[rng.below(cloud.len() as u32) as usize];
            let flip = cfg.both_sides && rng.next_u32() & 1 == 1;
            let (k1, k2, frame) = if flip {
                let f = SurfacePoint {
                    n: -s.n,
                    k1: -s.k2,
                    k2: -s.k1,
                    ..*s
                };
                (f.k1, f.k2, point_frame(&f))
            } else {
                (s.k1, s.k2, point_frame(s))
            };
            if !k1.is_finite() || !k2.is_finite() || !crate::math::pose_is_finite(&frame) {
                continue;
            }
            // Curvature-matched kernel choice.
            let mut wsum = 0.0f32;
            for k in &model.kernels {
                let d = (k.k1 - k1) * (k.k1 - k1) + (k.k2 - k2) * (k.k2 - k2);
                wsum += k.weight * libm::expf(-d * inv2s2);
            }
            if !(wsum > 1e-12) {
                continue;
            }
            let mut pick = rng.next_f32() * wsum;
            let Some(mut chosen) = model.kernels.last() else {
                continue;
            };
            for k in &model.kernels {
                let d = (k.k1 - k1) * (k.k1 - k1) + (k.k2 - k2) * (k.k2 - k2);
                pick -= k.weight * libm::expf(-d * inv2s2);
                if pick <= 0.0 {
                    chosen = k;
                    break;
                }
            }
            let umbilic = (k1 - k2).abs() < cfg.umbilic_threshold;
            let angle = if umbilic {
                rng.uniform(0.0, core::f32::consts::TAU)
            } else if rng.next_u32() & 1 == 1 {
                core::f32::consts::PI
            } else {
                0.0
            };
            let spin = Pose::from_parts(
                Vec3::zeros().into(),
                Rot3::from_axis_angle(&Vec3::z_axis(), angle),
            );
            let pose = frame * spin * chosen.point_from_link;
            let Some(slot) = self.kernels.get_mut(self.len) else {
                break;
            };
            total += wsum;
            *slot = QueryKernel {
                pos: pose.translation.vector,
                rot: pose.rotation,
                weight: wsum,
                cum: total,
            };
            self.len += 1;
        }
        if !(total > 0.0) {
            self.len = 0;
        }
        let inv = if total > 0.0 { 1.0 / total } else { 0.0 };
        for k in self.kernels[..self.len].iter_mut() {
            k.weight *= inv;
            k.cum *= inv;
        }
        let cell = 5.0 * cfg.sigma_pos;
        let kernels = &self.kernels[..self.len];
        self.grid.rebuild(kernels.iter().map(|k| k.pos), cell);
        self.len
    }

    /// Draws a kernel by weight (`None` when empty).
    pub fn sample(&self, rng: &mut Prng) -> Option<&QueryKernel> {
        let ks = self.kernels();
        if ks.is_empty() {
            return None;
        }
        let u = rng.next_f32();
        let i = ks.partition_point(|k| k.cum < u).min(ks.len() - 1);
        ks.get(i)
    }

    /// Q_L at a link pose: `Σ_j w_j exp(−|x − x_j|²/2σ_p²) exp(κ(|⟨q, q_j⟩| − 1))`
    /// over kernels within 2.5σ_p (in [0, 1]).
    pub fn density(&self, pose: &Pose, cfg: &QueryConfig) -> f32 {
        let x = pose.translation.vector;
        let q = pose.rotation.coords;
        let r = 2.5 * cfg.sigma_pos;
        let r2 = r * r;
        let inv2s2 = 1.0 / (2.0 * cfg.sigma_pos * cfg.sigma_pos);
        let mut sum = 0.0f32;
        let ks = self.kernels();
        let d = Vec3::new(r, r, r);
        self.grid.for_each_in(
            &Aabb {
                min: x - d,
                max: x + d,
            },
            |i| {
                if let Some(k) = ks.get(i as usize) {
                    let d2 = (k.pos - x).norm_squared();
                    if d2 < r2 {
                        let dot = q.dot(&k.rot.coords).abs();
                        sum += k.weight * libm::expf(-d2 * inv2s2 + cfg.kappa * (dot - 1.0));
                    }
                }
            },
        );
        sum
    }
}
