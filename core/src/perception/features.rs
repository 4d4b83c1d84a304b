//! Per-point surface features of the object cloud Γ: the normal, the two
//! principal curvatures k1 ≥ k2 and the principal direction d1 — the local frame
//! and surface feature of Kopicki et al.'s contact models (IJRR 2015, Sec. 4).
//!
//! For each point p with its neighbours within `radius` (≈ 1.5 cm):
//! 1. **Normal by PCA** (Hoppe et al., SIGGRAPH 1992): the eigenvector of the
//!    neighbourhood covariance with the smallest eigenvalue, then a few rounds
//!    of iteratively reweighted PCA (Tukey weights on the distance to the
//!    current plane), so a point near a crease takes the normal of its own face
//!    rather than a blend of both. Flipped to face the cameras that saw p
//!    ([`CloudPoint::view_direction`](super::cloud::CloudPoint::view_direction)),
//!    i.e. out of the object.
//! 2. **Curvature by a local quadric** (the osculating-jet fit of Cazals &
//!    Pouget, 2005, at degree 2): in a frame (t1, t2, n) at p, least squares on
//!    z = a x² + b xy + c y² + d x + e y + f, then the shape operator
//!    S = I⁻¹ II of that Monge patch at the origin, with I = [[1+d², de],
//!    [de, 1+e²]] and II = [[2a, b], [b, 2c]] / √(1+d²+e²). Its eigenvalues are
//!    the principal curvatures with respect to n; the sign is flipped to the
//!    convention of [`SurfacePoint`] (positive on convex surfaces, whose points
//!    bend away from the outward normal). d1 is the eigenvector of k1 mapped to
//!    3-D. Optionally the normal is replaced by the quadric's normal at p.
//!
//! Cost control: neighbours come from an index over about one point in `thin`
//! of Γ ([`build_feature_index`]; the 1.5 mm voxels hold ~4× more points than
//! the fits need) and are decimated evenly to at most `2 · max_fit_points`.
//! Neighbours whose view direction points to the other side of the surface
//! (a thin wall seen from both sides) are left out, so the two sheets of a wall
//! do not blur into one.

use super::cloud::ObjectCloud;
use super::linalg::{Moments, cholesky_solve, smallest_eigvec3};
use super::spatial::{IndexEntry, IndexError, SpatialIndex};
use crate::math::Vec3;
use crate::surface::{SurfacePoint, any_perpendicular};

/// Neighbours are gathered in a ball this much larger than the radius; the
/// quadric then uses those within the radius *along the tangent plane*. A ball
/// of exactly the radius would, on a curved noisy surface, admit boundary
/// points preferentially when their noise pulls them toward the tangent plane,
/// flattening the fit (a curvature bias of about −10% at Carmine noise).
const GATHER: f32 = 1.25;

/// Most neighbours in the normal's (robust) PCA.
const NORMAL_POINTS: usize = 64;

/// Most neighbours gathered per point (the stack buffer holds twice this).
pub const MAX_FIT_POINTS: usize = 256;

/// Parameters of the feature estimator.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureConfig {
    /// Neighbourhood radius of the curvature fit (m).
    pub radius: f32,
    /// Neighbourhood radius of the normal's PCA (m), at most `radius`. A
    /// smaller one blends less across creases but averages less noise; at the
    /// simulated Carmine's noise 1.5 cm gives the lower mean error.
    pub normal_radius: f32,
    /// Neighbours are decimated evenly to between this and twice this many
    /// (≤ [`MAX_FIT_POINTS`]) for the fits.
    pub max_fit_points: u16,
    /// Fewest neighbours (including the point) for a quadric fit; below it the
    /// point gets its PCA normal and zero curvature, and below 3 its view
    /// direction.
    pub min_points: u16,
    /// Neighbours whose view direction has a cosine below this with the point's
    /// are ignored (−1 keeps all).
    pub same_side_cos: f32,
    /// Iteratively reweighted plane fits after the first PCA: neighbours far
    /// from the current plane lose weight, so a point near a crease takes the
    /// normal of its own face instead of a blend of both.
    pub robust_iterations: u8,
    /// Residual scale (m) of the robust weights w = (1 − (r/s)²)² (Tukey).
    pub robust_scale: f32,
    /// Replace the PCA normal by the fitted quadric's normal at the point.
    pub refine_normal: bool,
    /// Neighbours are drawn from about one cloud point in `thin` (see
    /// [`neighbour_sample`]); 1 uses every point.
    pub thin: u8,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            radius: 0.015,
            normal_radius: 0.015,
            max_fit_points: 128,
            min_points: 12,
            same_side_cos: 0.0,
            robust_iterations: 3,
            robust_scale: 0.004,
            refine_normal: false,
            thin: 2,
        }
    }
}

/// Errors of feature estimation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeatureError {
    /// Output slice shorter than the cloud.
    OutputTooSmall {
        /// Points in the cloud.
        needed: usize,
        /// Slots in the output.
        capacity: usize,
    },
    /// The index does not cover exactly the cloud's points.
    IndexMismatch,
    /// A configuration value is out of range.
    BadConfig,
}

impl core::fmt::Display for FeatureError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FeatureError::OutputTooSmall { needed, capacity } => write!(
                f,
                "feature output holds {capacity} points, the cloud has {needed}"
            ),
            FeatureError::IndexMismatch => f.write_str("spatial index was not built on this cloud"),
            FeatureError::BadConfig => f.write_str("feature configuration is invalid"),
        }
    }
}

impl core::error::Error for FeatureError {}

/// Summary of one feature pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FeatureReport {
    /// Points processed.
    pub points: usize,
    /// Points with too few neighbours for a curvature fit.
    pub sparse: usize,
    /// Mean neighbours per point (within the radius, same side).
    pub mean_neighbours: f32,
}

/// Computes a [`SurfacePoint`] for every point of `cloud` into `out[i]` (same
/// order as `cloud.points()`). `index` supplies the neighbours: built over the
/// cloud's positions in order, either all of them or the thinned sample of
/// [`neighbour_sample`] (same indices, dropped points non-finite), which gives
/// nearly the same features for a fraction of the cost.
pub fn compute_features(
    cloud: &ObjectCloud<'_>,
    index: &SpatialIndex<'_>,
    cfg: &FeatureConfig,
    out: &mut [SurfacePoint],
) -> Result<FeatureReport, FeatureError> {
    let ok = cfg.radius.is_finite()
        && cfg.radius > 0.0
        && cfg.same_side_cos.is_finite()
        && cfg.robust_scale.is_finite()
        && cfg.robust_scale > 0.0
        && cfg.normal_radius > 0.0
        && cfg.normal_radius <= cfg.radius
        && cfg.max_fit_points >= 6
        && cfg.max_fit_points as usize <= MAX_FIT_POINTS;
    if !ok {
        return Err(FeatureError::BadConfig);
    }
    let pts = cloud.points();
    if out.len() < pts.len() {
        return Err(FeatureError::OutputTooSmall {
            needed: pts.len(),
            capacity: out.len(),
        });
    }
    if index.len() > pts.len() {
        return Err(FeatureError::IndexMismatch);
    }
    let mut rep = FeatureReport {
        points: pts.len(),
        ..Default::default()
    };
    let mut total_nb = 0u64;
    let cap = cfg.max_fit_points as usize;
    let mut buf = [Vec3::zeros(); 2 * MAX_FIT_POINTS];
    let mut wts = [0.0f32; 2 * MAX_FIT_POINTS];
    let cos = cfg.same_side_cos;
    let cos2 = cos * cos;
    for (i, cp) in pts.iter().enumerate() {
        let pi = cp.p;
        let vi = cp.view_direction();
        // Gather: every `stride`-th neighbour; when the buffer fills, keep every
        // other one and double the stride (an even subsample in one pass).
        let mut m = 0usize;
        let mut seen = 0u32;
        let mut mask = 0u32; // stride − 1, stride a power of two
        let mut bad_index = false;
        index.for_each_within(&pi, cfg.radius * GATHER, |j, pj, _| {
            let take = seen & mask == 0;
            seen += 1;
            if !take {
                return;
            }
            if cos > -1.0 {
                let Some(q) = pts.get(j as usize) else {
                    bad_index = true;
                    return;
                };
                let t = q.toward_camera;
                let d = t.dot(&vi);
                let nn = t.norm_squared();
                let ok = if cos >= 0.0 {
                    d >= 0.0 && d * d >= cos2 * nn
                } else {
                    d >= 0.0 || d * d <= cos2 * nn
                };
                if !ok {
                    return;
                }
            }
            if m == 2 * cap {
                for k in 0..cap {
                    buf[k] = buf[2 * k];
                }
                m = cap;
                mask = mask * 2 + 1;
                // The current neighbour is on the new grid only if its rank is.
                if (seen - 1) & mask != 0 {
                    return;
                }
            }
            buf[m] = pj - pi;
            m += 1;
        });
        if bad_index {
            return Err(FeatureError::IndexMismatch);
        }
        total_nb += seen as u64;
        let sp = estimate(&buf[..m], &mut wts[..m], &pi, &vi, cfg);
        if sp.1 {
            rep.sparse += 1;
        }
        out[i] = sp.0;
    }
    rep.mean_neighbours = if pts.is_empty() {
        0.0
    } else {
        total_nb as f32 / pts.len() as f32
    };
    Ok(rep)
}

/// Builds the neighbour index [`compute_features`] wants over `cloud`: the
/// thinned sample of `cfg.thin`, cells of half the radius. `starts` and
/// `entries` as for [`SpatialIndex::build`] (entries ≥ the cloud's length).
pub fn build_feature_index<'a>(
    cloud: &ObjectCloud<'_>,
    cfg: &FeatureConfig,
    starts: &'a mut [u32],
    entries: &'a mut [IndexEntry],
) -> Result<SpatialIndex<'a>, IndexError> {
    SpatialIndex::build(
        neighbour_sample(cloud, cfg.thin as u32),
        cfg.radius * 0.5,
        starts,
        entries,
    )
}

/// The cloud's positions with all but about one in `thin` replaced by NaN (a
/// deterministic pseudo-random thinning by voxel key, isotropic whatever the
/// surface's orientation). Build the feature index from it: the estimator then
/// sees about 1/`thin` of the neighbours, every point still gets its features.
/// `thin` ≤ 1 keeps every point.
pub fn neighbour_sample<'c>(
    cloud: &'c ObjectCloud<'_>,
    thin: u32,
) -> impl Iterator<Item = Vec3> + Clone + 'c {
    let t = thin.max(1) as u64;
    cloud.points().iter().map(move |c| {
        let h = (c.key ^ 0x5851_F42D_4C95_7F2D).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        if (h >> 32) % t == 0 {
            c.p
        } else {
            Vec3::new(f32::NAN, f32::NAN, f32::NAN)
        }
    })
}

/// Features at `pi` from neighbour offsets `d` (relative to `pi`); the flag is
/// true when the neighbourhood was too sparse for curvature.
fn estimate(
    d: &[Vec3],
    w: &mut [f32],
    pi: &Vec3,
    vi: &Vec3,
    cfg: &FeatureConfig,
) -> (SurfacePoint, bool) {
    let m = d.len();
    if m < 3 {
        return (SurfacePoint::flat(*pi, *vi), true);
    }
    // Plane by PCA, then robust reweighting, on the neighbours within the
    // normal radius, evenly subsampled to at most NORMAL_POINTS (the normal
    // needs far fewer than the quadric).
    let nr2 = cfg.normal_radius * cfg.normal_radius;
    let near = || d.iter().filter(move |x| x.norm_squared() <= nr2);
    let step = near().count().div_ceil(NORMAL_POINTS).max(1);
    // That subsample, gathered once for the plane fits below (at most
    // NORMAL_POINTS: every step-th of at most NORMAL_POINTS · step).
    let mut sel = [Vec3::zeros(); NORMAL_POINTS];
    let mut ns = 0;
    for x in near().step_by(step) {
        if let Some(s) = sel.get_mut(ns) {
            *s = *x;
            ns += 1;
        }
    }
    let sel = &sel[..ns];
    let mut mom = Moments::default();
    for x in sel {
        mom.add(x);
    }
    let Some(mut n) = smallest_eigvec3(&mom.covariance(), None, 2) else {
        return (SurfacePoint::flat(*pi, *vi), true);
    };
    let inv_s2 = 1.0 / (cfg.robust_scale * cfg.robust_scale);
    for _ in 0..cfg.robust_iterations {
        let c = mom.mean();
        let mut wm = WeightedMoments::default();
        for (x, wk) in sel.iter().zip(w.iter_mut()) {
            let r = (x - c).dot(&n);
            let u = 1.0 - r * r * inv_s2;
            *wk = if u > 0.0 { u * u } else { 0.0 };
            wm.add(x, *wk);
        }
        if !(wm.w > 1e-6) {
            break;
        }
        let next = wm.as_moments();
        match smallest_eigvec3(&next.covariance(), Some(&n), 2) {
            Some(v) => {
                n = v;
                mom = next;
            }
            None => break,
        }
    }
    if n.dot(vi) < 0.0 {
        n = -n;
    }
    if m < cfg.min_points.max(6) as usize {
        return (SurfacePoint::flat(*pi, n), true);
    }
    match fit_quadric(d, pi, &n, cfg) {
        Some(sp) => (sp, false),
        None => (SurfacePoint::flat(*pi, n), true),
    }
}

/// Weighted first and second moments.
#[derive(Clone, Copy, Debug, Default)]
struct WeightedMoments {
    w: f32,
    s: Vec3,
    ss: [f32; 6],
}

impl WeightedMoments {
    #[inline(always)]
    fn add(&mut self, x: &Vec3, w: f32) {
        self.w += w;
        self.s += x * w;
        self.ss[0] += w * x.x * x.x;
        self.ss[1] += w * x.x * x.y;
        self.ss[2] += w * x.x * x.z;
        self.ss[3] += w * x.y * x.y;
        self.ss[4] += w * x.y * x.z;
        self.ss[5] += w * x.z * x.z;
    }

    fn as_moments(&self) -> Moments {
        Moments {
            n: self.w,
            s: [self.s.x, self.s.y, self.s.z],
            ss: self.ss,
        }
    }
}

fn fit_quadric(d: &[Vec3], pi: &Vec3, n: &Vec3, cfg: &FeatureConfig) -> Option<SurfacePoint> {
    let inv_r = 1.0 / cfg.radius;
    // Orthonormal tangent frame (t1, t2, n); the quadric fit does not depend
    // on the choice of t1.
    let t1 = any_perpendicular(n);
    let t2 = n.cross(&t1);
    // Normal equations of z = a x² + b xy + c y² + d x + e y + f, in units of
    // the radius, from the 15 distinct monomials of degree ≤ 4 and the 6
    // right-hand sides (unit weights: the robust weights would shrink the
    // neighbourhood of a curved surface and bias its curvature low).
    let mut mo = [0.0f32; 15];
    let mut rh = [0.0f32; 6];
    let mut used = 0u32;
    for x in d {
        let u = x.dot(&t1) * inv_r;
        let v = x.dot(&t2) * inv_r;
        let z = x.dot(n) * inv_r;
        if u * u + v * v > 1.0 || z.abs() > 1.0 {
            continue;
        }
        used += 1;
        let uu = u * u;
        let uv = u * v;
        let vv = v * v;
        // x⁴ x³y x²y² xy³ y⁴ x³ x²y xy² y³ x² xy y² x y 1
        mo[0] += uu * uu;
        mo[1] += uu * uv;
        mo[2] += uu * vv;
        mo[3] += uv * vv;
        mo[4] += vv * vv;
        mo[5] += uu * u;
        mo[6] += uu * v;
        mo[7] += u * vv;
        mo[8] += vv * v;
        mo[9] += uu;
        mo[10] += uv;
        mo[11] += vv;
        mo[12] += u;
        mo[13] += v;
        mo[14] += 1.0;
        rh[0] += z * uu;
        rh[1] += z * uv;
        rh[2] += z * vv;
        rh[3] += z * u;
        rh[4] += z * v;
        rh[5] += z;
    }
    if used < 6 {
        return None;
    }
    // Lower triangle of ΦᵀΦ with φ = (x², xy, y², x, y, 1).
    let mut ata = [
        [mo[0], 0.0, 0.0, 0.0, 0.0, 0.0],
        [mo[1], mo[2], 0.0, 0.0, 0.0, 0.0],
        [mo[2], mo[3], mo[4], 0.0, 0.0, 0.0],
        [mo[5], mo[6], mo[7], mo[9], 0.0, 0.0],
        [mo[6], mo[7], mo[8], mo[10], mo[11], 0.0],
        [mo[9], mo[10], mo[11], mo[12], mo[13], mo[14]],
    ];
    let mut atb = rh;
    // A small ridge keeps degenerate (e.g. collinear) neighbourhoods solvable.
    let tr: f32 = (0..6).map(|i| ata[i][i]).sum();
    for (i, row) in ata.iter_mut().enumerate() {
        row[i] += 1e-6 * tr;
    }
    let sol = cholesky_solve(&mut ata, &mut atb)?;
    // Back to metres: z = (ã/r) x² + … + d̃ x + … + f̃ r.
    let a = sol[0] * inv_r;
    let b = sol[1] * inv_r;
    let c = sol[2] * inv_r;
    let gd = sol[3];
    let ge = sol[4];
    let e_ = 1.0 + gd * gd;
    let f_ = gd * ge;
    let g_ = 1.0 + ge * ge;
    let w = libm::sqrtf(1.0 + gd * gd + ge * ge);
    let l_ = 2.0 * a / w;
    let m_ = b / w;
    let n_ = 2.0 * c / w;
    let det_i = e_ * g_ - f_ * f_;
    if !(det_i > 1e-9) {
        return None;
    }
    // S = I⁻¹ II.
    let s11 = (g_ * l_ - f_ * m_) / det_i;
    let s12 = (g_ * m_ - f_ * n_) / det_i;
    let s21 = (e_ * m_ - f_ * l_) / det_i;
    let s22 = (e_ * n_ - f_ * m_) / det_i;
    let half_tr = 0.5 * (s11 + s22);
    let det_s = s11 * s22 - s12 * s21;
    let disc = libm::sqrtf((half_tr * half_tr - det_s).max(0.0));
    let lo = half_tr - disc;
    let hi = half_tr + disc;
    // Surface-point convention: k = −λ; k1 = −λ_min.
    let k1 = -lo;
    let k2 = -hi;
    // Eigenvector of λ_min in parameter space.
    let v1 = (s12, lo - s11);
    let v2 = (lo - s22, s21);
    let n1 = v1.0 * v1.0 + v1.1 * v1.1;
    let n2 = v2.0 * v2.0 + v2.1 * v2.1;
    let (al, be) = if n1 >= n2 { v1 } else { v2 };
    let scale = (s11.abs() + s12.abs() + s21.abs() + s22.abs()).max(1e-12);
    let (al, be) = if n1.max(n2) > (1e-6 * scale) * (1e-6 * scale) {
        (al, be)
    } else {
        (1.0, 0.0)
    };
    let normal = if cfg.refine_normal {
        let q = n - t1 * gd - t2 * ge;
        let l = q.norm();
        if l > 1e-6 { q / l } else { *n }
    } else {
        *n
    };
    let tangent = t1 * al + t2 * be + n * (al * gd + be * ge);
    let d1 = {
        let t = tangent - normal * normal.dot(&tangent);
        let l = t.norm();
        if l > 1e-9 {
            t / l
        } else {
            any_perpendicular(&normal)
        }
    };
    if !(k1.is_finite() && k2.is_finite()) {
        return None;
    }
    Some(SurfacePoint {
        p: *pi,
        n: normal,
        k1,
        k2,
        d1,
    })
}
