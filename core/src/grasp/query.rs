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

use super::fastexp;
use super::grid::{Permute, SortedGrid};
use super::model::{ContactModel, point_frame};
use crate::math::{Pose, Rot3, Vec3};
use crate::rng::Prng;
use crate::surface::SurfacePoint;

/// Kernels farther than this many σ_p from a link contribute nothing.
const RADIUS_SIGMAS: f32 = 2.5;
/// Grid cell size as a fraction of that radius.
const CELL_PER_RADIUS: f32 = 0.5;
/// Kernel terms with a smaller exponent are left out of the density
/// (e⁻¹⁰ ≈ 4.5·10⁻⁵ of the kernel's weight).
pub const NEGLIGIBLE_EXPONENT: f32 = -10.0;

/// Kernels per lane block of the kernel storage.
pub const LANES: usize = 8;

/// Fields of a kernel in its lane block: position x, y, z; orientation
/// quaternion i, j, k, w; weight.
const FIELDS: usize = 8;

/// Storage for query kernels, lent by the caller (one slot per kernel of
/// capacity). Kernels are stored as a structure of arrays in blocks of
/// [`LANES`] slots: slot `f` of a block holds field `f` of the block's
/// [`LANES`] kernels, so a density evaluation runs over whole lanes (SIMD on
/// targets that have it, the same arithmetic lane by lane elsewhere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QueryKernel {
    lanes: [f32; LANES],
}

impl QueryKernel {
    /// An empty slot, to fill caller-owned storage.
    pub const ZERO: QueryKernel = QueryKernel {
        lanes: [0.0; LANES],
    };
}

/// One kernel of a query density: a link pose and its weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kernel {
    /// Link origin, world frame.
    pub pos: Vec3,
    /// Link orientation, world frame.
    pub rot: Rot3,
    /// Normalised weight (the kernels of one density sum to 1).
    pub weight: f32,
}

/// The first `n` kernels of the slots, viewed kernel by kernel (for building
/// and for the grid's reordering).
struct Slots<'s> {
    s: &'s mut [QueryKernel],
    n: usize,
}

impl Slots<'_> {
    fn fields(&self, i: usize) -> [f32; FIELDS] {
        let (b, l) = (i / LANES * LANES, i % LANES);
        core::array::from_fn(|f| self.s.get(b + f).map_or(0.0, |s| s.lanes[l]))
    }

    fn set_fields(&mut self, i: usize, v: [f32; FIELDS]) {
        let (b, l) = (i / LANES * LANES, i % LANES);
        for (f, x) in v.iter().enumerate() {
            if let Some(s) = self.s.get_mut(b + f) {
                s.lanes[l] = *x;
            }
        }
    }
}

impl Permute for Slots<'_> {
    type Item = [f32; FIELDS];
    fn count(&self) -> usize {
        self.n
    }
    fn get(&self, i: usize) -> [f32; FIELDS] {
        self.fields(i)
    }
    fn set(&mut self, i: usize, item: [f32; FIELDS]) {
        self.set_fields(i, item);
    }
}

fn kernel_fields(pos: &Vec3, rot: &Rot3, weight: f32) -> [f32; FIELDS] {
    let q = &rot.coords;
    [pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w, weight]
}

fn fields_kernel(v: &[f32; FIELDS]) -> Kernel {
    Kernel {
        pos: Vec3::new(v[0], v[1], v[2]),
        rot: Rot3::new_unchecked(nalgebra::Quaternion::new(v[6], v[3], v[4], v[5])),
        weight: v[7],
    }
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
    slots: &'a mut [QueryKernel],
    len: usize,
    grid: SortedGrid<'a>,
    /// Upper bound of the density over every pose.
    bound: f32,
}

impl<'a> QueryDensity<'a> {
    /// An empty density over `kernels` and `entries` (same length; the
    /// capacity is that length rounded down to whole lane blocks).
    pub fn new(kernels: &'a mut [QueryKernel], entries: &'a mut [(u32, u32)]) -> Self {
        QueryDensity {
            slots: kernels,
            len: 0,
            grid: SortedGrid::new(entries),
            bound: 0.0,
        }
    }

    /// Capacity in kernels.
    pub fn capacity(&self) -> usize {
        (self.slots.len() / LANES * LANES).min(self.grid.capacity())
    }

    /// Kernel `i` (in the density's storage order; `None` past the end).
    pub fn kernel(&self, i: usize) -> Option<Kernel> {
        if i >= self.len {
            return None;
        }
        let (b, l) = (i / LANES * LANES, i % LANES);
        let v: [f32; FIELDS] =
            core::array::from_fn(|f| self.slots.get(b + f).map_or(0.0, |s| s.lanes[l]));
        Some(fields_kernel(&v))
    }

    /// Number of kernels.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there is no kernel.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// An upper bound of [`QueryDensity::density`] over every pose (the
    /// largest kernel weight a ball of the cut-off radius can hold, from the
    /// grid's cells), for bounding partial sums of log densities.
    pub fn bound(&self) -> f32 {
        self.bound
    }

    /// Empties the density.
    pub fn clear(&mut self) {
        self.len = 0;
        self.bound = 0.0;
        self.grid.rebuild(core::iter::empty(), 1.0);
    }

    /// Draws up to `samples` kernels (bounded by the capacity) for a link with
    /// contact model `model` on `cloud`. Samples whose curvature matches no
    /// kernel are dropped. A sample drawn for the back of a point (see
    /// [`QueryConfig::both_sides`]) whose back `back_seen` says is observed
    /// uses the point's own frame instead: the thin-surface assumption only
    /// stands where nothing behind the surface was seen. Returns the number of
    /// kernels kept.
    pub fn build<const K: usize>(
        &mut self,
        model: &ContactModel<K>,
        cloud: &[SurfacePoint],
        samples: usize,
        cfg: &QueryConfig,
        back_seen: impl Fn(&SurfacePoint) -> bool,
        rng: &mut Prng,
    ) -> usize {
        self.len = 0;
        let n = samples.min(self.capacity());
        if cloud.is_empty() || model.kernels.is_empty() || n == 0 {
            self.clear();
            return 0;
        }
        let inv2s2 = 1.0 / (2.0 * cfg.sigma_curvature * cfg.sigma_curvature).max(1e-9);
        let mut total = 0.0f32;
        // Curvature-match weights of the model's kernels for one sample.
        let mut wk = [0.0f32; K];
        for _ in 0..n {
            let s = &cloud[rng.below(cloud.len() as u32) as usize];
            let flip = cfg.both_sides && rng.next_u32() & 1 == 1 && !back_seen(s);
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
            for (k, w) in model.kernels.iter().zip(wk.iter_mut()) {
                let d = (k.k1 - k1) * (k.k1 - k1) + (k.k2 - k2) * (k.k2 - k2);
                *w = k.weight * fastexp::exp(-d * inv2s2);
                wsum += *w;
            }
            if !(wsum > 1e-12) {
                continue;
            }
            let mut pick = rng.next_f32() * wsum;
            let Some(mut chosen) = model.kernels.last() else {
                continue;
            };
            for (k, w) in model.kernels.iter().zip(wk.iter()) {
                pick -= *w;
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
            if !crate::math::pose_is_finite(&pose) {
                continue;
            }
            if self.len >= n {
                break;
            }
            total += wsum;
            let mut view = Slots {
                s: &mut *self.slots,
                n,
            };
            view.set_fields(
                self.len,
                kernel_fields(&pose.translation.vector, &pose.rotation, wsum),
            );
            self.len += 1;
        }
        if !(total > 0.0) {
            self.len = 0;
        }
        // Bucket the kernels by cell and store them in cell order, so that a
        // density evaluation reads contiguous runs.
        let cell = CELL_PER_RADIUS * RADIUS_SIGMAS * cfg.sigma_pos;
        let used = self.len.div_ceil(LANES) * LANES;
        let (len, slots) = (self.len, &self.slots[..used]);
        let pos = (0..len).map(|i| {
            let (b, l) = (i / LANES * LANES, i % LANES);
            let f = |k: usize| slots.get(b + k).map_or(f32::NAN, |s| s.lanes[l]);
            Vec3::new(f(0), f(1), f(2))
        });
        self.grid.rebuild(pos, cell);
        let mut view = Slots {
            s: &mut *self.slots,
            n: self.len,
        };
        // Lanes past the last kernel hold weight 0 (they never count).
        for i in self.len..used {
            view.set_fields(i, [0.0; FIELDS]);
        }
        if !self.grid.reorder(&mut view) {
            // Cannot happen (finite kernels, storage as large as the kernels);
            // an empty density is the safe answer.
            self.clear();
            return 0;
        }
        // Normalise; the running sums (for sampling by weight) are the grid's
        // tags, as f32 bits (monotone for non-negative values).
        let inv = if total > 0.0 { 1.0 / total } else { 0.0 };
        let mut cum = 0.0f32;
        for i in 0..self.len {
            let mut v = view.fields(i);
            v[7] *= inv;
            cum += v[7];
            view.set_fields(i, v);
            self.grid.set_tag(i, cum.to_bits());
        }
        let r = RADIUS_SIGMAS * cfg.sigma_pos;
        let grid = &self.grid;
        let run_weight = |s: usize, e: usize| {
            let at = |i: usize| grid.tag(i).map_or(0.0, f32::from_bits);
            let before = if s == 0 { 0.0 } else { at(s - 1) };
            (at(e.saturating_sub(1)) - before).max(0.0)
        };
        // Slack for a unit quaternion's |dot| rounding above 1.
        self.bound = grid.max_ball_weight(r, run_weight) * 1.001;
        self.len
    }

    /// Draws a kernel by weight (`None` when empty).
    pub fn sample(&self, rng: &mut Prng) -> Option<Kernel> {
        if self.len == 0 {
            return None;
        }
        let u = rng.next_f32().to_bits();
        // The first kernel whose running sum reaches u.
        let (mut lo, mut hi) = (0, self.len);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.grid.tag(mid).unwrap_or(u32::MAX) < u {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        self.kernel(lo.min(self.len - 1))
    }

    /// Q_L at a link pose: `Σ_j w_j exp(−|x − x_j|²/2σ_p²) exp(κ(|⟨q, q_j⟩| − 1))`
    /// over kernels within 2.5σ_p (in [0, 1]); terms whose exponent is below
    /// [`NEGLIGIBLE_EXPONENT`] (relative weight < 5·10⁻⁵) are skipped.
    pub fn density(&self, pose: &Pose, cfg: &QueryConfig) -> f32 {
        #[cfg(target_arch = "x86_64")]
        if crate::wide::enabled() {
            // SAFETY: `wide::enabled` is true only where CPUID and XGETBV
            // report AVX2 usable.
            #[allow(unsafe_code)]
            return unsafe { self.density_avx2(pose, cfg) };
        }
        self.density_lanes(pose, cfg)
    }

    /// [`QueryDensity::density`] compiled for AVX2 (no FMA: the same
    /// arithmetic, bit for bit).
    ///
    /// # Safety
    /// The processor must support AVX2 and the OS save its registers.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[target_feature(enable = "avx2")]
    unsafe fn density_avx2(&self, pose: &Pose, cfg: &QueryConfig) -> f32 {
        self.density_lanes(pose, cfg)
    }

    /// [`QueryDensity::density`] on the baseline path, whatever
    /// [`crate::wide`] says (for the tests that compare the paths).
    #[inline(always)]
    pub(crate) fn density_lanes(&self, pose: &Pose, cfg: &QueryConfig) -> f32 {
        let x = pose.translation.vector;
        let q = pose.rotation.coords;
        let r = RADIUS_SIGMAS * cfg.sigma_pos;
        let r2 = r * r;
        let inv2s2 = 1.0 / (2.0 * cfg.sigma_pos * cfg.sigma_pos);
        let kappa = cfg.kappa;
        let slots = &self.slots[..self.len.div_ceil(LANES) * LANES];
        let c = BlockQuery {
            x: [x.x, x.y, x.z],
            q: [q.x, q.y, q.z, q.w],
            kappa,
            inv2s2,
            r2,
        };
        // One partial sum per lane, added up in lane order at the end (the
        // same order on every target).
        let mut acc = [0.0f32; LANES];
        self.grid.for_each_run_in_ball(
            &x,
            r,
            #[inline(always)]
            |s, e| {
                for b in s / LANES..e.div_ceil(LANES) {
                    let Some(blk) = slots
                        .get(b * LANES..(b + 1) * LANES)
                        .and_then(|k| <&[QueryKernel; LANES]>::try_from(k).ok())
                    else {
                        break;
                    };
                    // Lanes [lo, hi) of this block belong to the run.
                    let base = b * LANES;
                    let lo = s.saturating_sub(base);
                    let hi = (e - base).min(LANES);
                    c.add_block(blk, lo, hi, &mut acc);
                }
            },
        );
        acc.iter().sum()
    }
}

/// A density evaluation's constants, for [`BlockQuery::add_block`].
struct BlockQuery {
    x: [f32; 3],
    q: [f32; 4],
    kappa: f32,
    inv2s2: f32,
    r2: f32,
}

/// `FROM[k]`: all ones in lanes `k..`, zero before (k = 0 ..= LANES).
const FROM: [[u32; LANES]; LANES + 1] = lane_masks(false);
/// `BELOW[k]`: all ones in lanes `..k`, zero from k on.
const BELOW: [[u32; LANES]; LANES + 1] = lane_masks(true);

const fn lane_masks(below: bool) -> [[u32; LANES]; LANES + 1] {
    let mut m = [[0u32; LANES]; LANES + 1];
    let mut k = 0;
    while k <= LANES {
        let mut l = 0;
        while l < LANES {
            if (l < k) == below {
                m[k][l] = u32::MAX;
            }
            l += 1;
        }
        k += 1;
    }
    m
}

impl BlockQuery {
    /// Adds the terms of lanes `[lo, hi)` of one block to `acc`, lane by lane
    /// and without branches inside a pass (so each compiles to SIMD where
    /// there is some). The exponents come first; a block none of whose
    /// lanes is inside the cut-offs skips the exponentials (most blocks of a
    /// ball: far in orientation or beyond the radius). The sums are the same
    /// either way, bit for bit: a skipped lane would add +0.
    #[inline(always)]
    fn add_block(&self, blk: &[QueryKernel; LANES], lo: usize, hi: usize, acc: &mut [f32; LANES]) {
        let [px, py, pz, qx, qy, qz, qw, w] = blk;
        let from = FROM.get(lo).unwrap_or(&[0; LANES]);
        let below = BELOW.get(hi).unwrap_or(&[0; LANES]);
        let mut ex = [0.0f32; LANES];
        // All ones for a lane inside the cut-offs, else zero (a bit mask, so
        // the lane loops compile to vector compares and ands).
        let mut inside = [0u32; LANES];
        for l in 0..LANES {
            let dx = px.lanes[l] - self.x[0];
            let dy = py.lanes[l] - self.x[1];
            let dz = pz.lanes[l] - self.x[2];
            let d2 = dx * dx + dy * dy + dz * dz;
            let dot = (self.q[0] * qx.lanes[l]
                + self.q[1] * qy.lanes[l]
                + self.q[2] * qz.lanes[l]
                + self.q[3] * qw.lanes[l])
                .abs();
            ex[l] = self.kappa * (dot - 1.0) - d2 * self.inv2s2;
            let near = ((d2 < self.r2) & (ex[l] > NEGLIGIBLE_EXPONENT)) as u32;
            inside[l] = near.wrapping_neg() & from[l] & below[l];
        }
        if inside.iter().fold(0, |a, &b| a | b) == 0 {
            return;
        }
        for l in 0..LANES {
            let v = w.lanes[l] * fastexp::exp_lane(ex[l]);
            // +0 for a lane outside (what adding nothing gives, bit for bit).
            acc[l] += f32::from_bits(v.to_bits() & inside[l]);
        }
    }
}
