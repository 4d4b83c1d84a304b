//! Table-plane segmentation: the paper's `segmented(γ)` (Section III, Eq. 1).
//!
//! 1. **Plane hypothesis by RANSAC** (Fischler & Bolles 1981): planes through
//!    three points drawn from a fixed evaluation sample of the scan's points
//!    inside the workspace crop box, scored by their inlier count on that sample.
//!    Hypotheses whose normal tilts more than `max_tilt` from `up` (and, if
//!    given, whose height is far from the expected table height) are rejected,
//!    so the side of a box can never be taken for the table. All draws come from
//!    the caller's seeded [`Prng`]; the number of hypotheses adapts to the
//!    inlier ratio (the classic N = log(1−p)/log(1−w³)) up to a cap.
//! 2. **Least-squares refinement**: total least squares (PCA) on every cropped
//!    point within `inlier_threshold` of the plane, repeated `refine_iterations`
//!    times. The plane's normal is the covariance's smallest eigenvector.
//! 3. **Object points**: a point is kept when it lies inside the crop box and
//!    more than the object margin above the plane. Points between the growth
//!    margin and the object margin are kept too when they connect, through
//!    image neighbours less than `grow_step` apart in 3-D, to a kept point
//!    (hysteresis, as in Canny's edge linking). The strict margin rejects the
//!    table's noise; the growth recovers the bottom few millimetres of the
//!    object's walls, which a single height threshold would cut off (5 mm of a
//!    10 cm wall is already 5% of its points). Both margins are the larger of a
//!    fixed floor and a multiple of the table inliers' RMS distance, so they
//!    follow the sensor's noise at the view's range. Surfaces only a couple of
//!    millimetres above the table (a pan's floor, a cup's inner bottom) are
//!    inside the per-pixel noise but not on average: slots whose block of
//!    `block × block` low points has a mean height clearly above the table
//!    also become growth candidates.
//!
//! The result is a per-slot [`Label`] array aligned with the scan's grid.

use super::backproject::{Scan, is_valid};
use super::linalg::{Moments, sym_eigen3};
use crate::math::{Aabb, Vec3, is_finite3};
use crate::rng::Prng;

/// Most points in the RANSAC evaluation sample (kept on the stack).
pub const MAX_EVAL_POINTS: usize = 512;

/// Per-slot outcome of segmentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Label {
    /// No depth at this pixel.
    #[default]
    NoReturn = 0,
    /// Valid point outside the workspace crop box.
    Outside = 1,
    /// Inside the crop box but on (or below) the table plane.
    Table = 2,
    /// Kept: an object point, part of `segmented(γ)`.
    Object = 3,
    /// Transient state during hysteresis growth; never present in a finished
    /// segmentation.
    Undecided = 4,
}

/// An oriented plane `{x : normal · x = offset}` with unit normal.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// Unit normal, pointing to the side objects stand on.
    pub normal: Vec3,
    /// Signed distance of the plane from the origin along `normal`.
    pub offset: f32,
}

impl Plane {
    /// Signed distance of `p` above the plane.
    #[inline(always)]
    pub fn height(&self, p: &Vec3) -> f32 {
        self.normal.dot(p) - self.offset
    }

    /// The plane through `p` with unit normal `n`.
    pub fn through(p: &Vec3, n: &Vec3) -> Plane {
        Plane {
            normal: *n,
            offset: n.dot(p),
        }
    }

    fn from_points(a: &Vec3, b: &Vec3, c: &Vec3) -> Option<Plane> {
        let n = (b - a).cross(&(c - a));
        let l = n.norm();
        // Reject near-collinear triples (triangle area below 1 mm²).
        if !(l > 2e-6) {
            return None;
        }
        Some(Plane::through(a, &(n / l)))
    }

    fn flipped_toward(self, up: &Vec3) -> Plane {
        if self.normal.dot(up) < 0.0 {
            Plane {
                normal: -self.normal,
                offset: -self.offset,
            }
        } else {
            self
        }
    }
}

/// Errors of segmentation. On error the labels are left unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentError {
    /// A configuration value is out of range or not finite.
    BadConfig,
    /// The scratch buffer is shorter than [`SegmentConfig::scratch_len`].
    ScratchTooSmall {
        /// Values needed.
        needed: usize,
        /// Values available.
        capacity: usize,
    },
    /// The label buffer is shorter than the scan.
    LabelsTooSmall {
        /// Slots the scan has.
        needed: usize,
        /// Slots the buffer has.
        capacity: usize,
    },
    /// Too few valid points inside the crop box to fit a plane.
    TooFewPoints,
    /// No plane hypothesis satisfied the orientation/height constraints.
    NoPlane,
}

impl core::fmt::Display for SegmentError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SegmentError::BadConfig => f.write_str("segmentation configuration is invalid"),
            SegmentError::LabelsTooSmall { needed, capacity } => write!(
                f,
                "label buffer holds {capacity} slots, the scan has {needed}"
            ),
            SegmentError::ScratchTooSmall { needed, capacity } => write!(
                f,
                "segmentation scratch holds {capacity} values, the scan needs {needed}"
            ),
            SegmentError::TooFewPoints => {
                f.write_str("too few points inside the crop box to find the table")
            }
            SegmentError::NoPlane => f.write_str("no table plane found"),
        }
    }
}

impl core::error::Error for SegmentError {}

/// Parameters of `segmented(γ)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmentConfig {
    /// Workspace crop box (world frame). It must contain the object and some
    /// table around it; points outside are [`Label::Outside`].
    pub crop: Aabb,
    /// World direction the table's normal points to (objects stand on that side).
    pub up: Vec3,
    /// Largest angle (rad) between a plane hypothesis's normal and `up`.
    pub max_tilt: f32,
    /// Expected table height along `up` and its tolerance (m), if known.
    pub table_height: Option<(f32, f32)>,
    /// Most RANSAC hypotheses.
    pub ransac_iterations: u16,
    /// Fewest RANSAC hypotheses, whatever the adaptive bound says.
    pub ransac_min_iterations: u16,
    /// Points in the evaluation sample (≤ [`MAX_EVAL_POINTS`]).
    pub eval_points: u16,
    /// Inlier band half-width (m) for RANSAC scoring and refinement.
    pub inlier_threshold: f32,
    /// Least-squares refinement rounds.
    pub refine_iterations: u8,
    /// Points higher than this above the plane (m) are object points…
    pub margin: f32,
    /// …or higher than this many times the table's RMS noise, if more.
    pub margin_sigmas: f32,
    /// Points higher than this (m) are kept when connected to object points…
    pub grow_margin: f32,
    /// …or higher than this many times the table's RMS noise, if more (never
    /// above the object margin). About 1σ: much lower and the table's noise
    /// percolates through the growth.
    pub grow_sigmas: f32,
    /// Largest 3-D distance (m) between image neighbours for growth, per unit
    /// of scan stride.
    pub grow_step: f32,
    /// Most forward+backward growth sweeps.
    pub grow_passes: u8,
    /// Side (grid slots) of the blocks whose mean height flags thin raised
    /// surfaces (0 disables; see [`SegmentConfig::scratch_len`]).
    pub block: u8,
    /// A slot also becomes a growth candidate when the mean height of the
    /// low points (below the object margin) of its block exceeds this (m)…
    pub smooth_margin: f32,
    /// …or this many times the block mean's noise (table RMS / block side),
    /// if more.
    pub smooth_sigmas: f32,
}

impl SegmentConfig {
    /// Defaults for a table with +z up and the workspace box `crop`.
    pub fn new(crop: Aabb) -> SegmentConfig {
        SegmentConfig {
            crop,
            up: Vec3::z(),
            max_tilt: 0.35,
            table_height: None,
            ransac_iterations: 200,
            ransac_min_iterations: 24,
            eval_points: 400,
            inlier_threshold: 0.006,
            refine_iterations: 2,
            margin: 0.006,
            margin_sigmas: 4.0,
            grow_margin: 0.001,
            grow_sigmas: 1.0,
            grow_step: 0.006,
            grow_passes: 8,
            block: 4,
            smooth_margin: 0.001,
            smooth_sigmas: 2.5,
        }
    }

    /// Length of the `f32` scratch [`classify`] needs for a scan grid of
    /// `cols × rows` slots (two values per block).
    pub fn scratch_len(&self, cols: u16, rows: u16) -> usize {
        if self.block == 0 {
            return 0;
        }
        let b = self.block as usize;
        2 * (cols as usize).div_ceil(b) * (rows as usize).div_ceil(b)
    }

    fn validate(&self) -> Result<(), SegmentError> {
        let finite = is_finite3(&self.crop.min)
            && is_finite3(&self.crop.max)
            && is_finite3(&self.up)
            && self.max_tilt.is_finite()
            && self.inlier_threshold.is_finite()
            && self.margin.is_finite()
            && self.grow_margin.is_finite()
            && self.margin_sigmas.is_finite()
            && self.grow_sigmas.is_finite()
            && self.smooth_margin.is_finite()
            && self.smooth_sigmas.is_finite()
            && self.grow_step.is_finite();
        let ok = finite
            && !self.crop.is_empty()
            && self.up.norm() > 1e-6
            && self.max_tilt >= 0.0
            && self.inlier_threshold > 0.0
            && self.grow_margin <= self.margin
            && self.margin_sigmas >= 0.0
            && self.grow_sigmas >= 0.0
            && self.grow_step >= 0.0
            && self.eval_points >= 3
            && self.eval_points as usize <= MAX_EVAL_POINTS
            && self.ransac_iterations >= 1
            && self
                .table_height
                .is_none_or(|(h, t)| h.is_finite() && t.is_finite() && t >= 0.0);
        if ok {
            Ok(())
        } else {
            Err(SegmentError::BadConfig)
        }
    }
}

/// The table plane found in a scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TablePlane {
    /// The refined plane, normal toward `up`.
    pub plane: Plane,
    /// Cropped points within the inlier band of the refined plane.
    pub inliers: usize,
    /// RMS distance (m) of those inliers from the plane.
    pub rms: f32,
    /// RANSAC hypotheses evaluated.
    pub hypotheses: u16,
}

/// Counts of a finished segmentation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segmentation {
    /// The table plane used.
    pub table: TablePlane,
    /// Slots labelled [`Label::Object`].
    pub object: usize,
    /// Of those, slots added by hysteresis growth.
    pub grown: usize,
    /// Slots labelled [`Label::Table`].
    pub table_points: usize,
    /// Slots labelled [`Label::Outside`].
    pub outside: usize,
    /// Object margin used (m).
    pub margin: f32,
    /// Growth margin used (m).
    pub grow_margin: f32,
}

/// Finds the table plane in `scan` (RANSAC + least squares), drawing from `rng`.
pub fn fit_table_plane(
    scan: &Scan<'_>,
    cfg: &SegmentConfig,
    rng: &mut Prng,
) -> Result<TablePlane, SegmentError> {
    cfg.validate()?;
    let up = cfg.up.normalize();
    let pts = scan.points();
    let n = pts.len();
    if n == 0 || scan.valid_count() < 3 {
        return Err(SegmentError::TooFewPoints);
    }
    let crop = &cfg.crop;

    // Evaluation sample: random cropped points (bounded number of draws).
    let want = cfg.eval_points as usize;
    let mut eval = [Vec3::zeros(); MAX_EVAL_POINTS];
    let mut m = 0usize;
    let mut draws = 0usize;
    while m < want && draws < want * 64 {
        draws += 1;
        let i = rng.below(n as u32) as usize;
        let p = pts[i];
        if is_valid(&p) && crop.contains(&p) {
            eval[m] = p;
            m += 1;
        }
    }
    if m < want {
        // Sparse crop: fall back to a deterministic sweep.
        let step = (n / (want * 4)).max(1);
        let mut i = (rng.below(step as u32)) as usize;
        while m < want && i < n {
            let p = pts[i];
            if is_valid(&p) && crop.contains(&p) {
                eval[m] = p;
                m += 1;
            }
            i += step;
        }
    }
    if m < 3 {
        return Err(SegmentError::TooFewPoints);
    }
    let eval = &eval[..m];

    let cos_tilt = libm::cosf(cfg.max_tilt.min(core::f32::consts::PI));
    let centre = crop.center();
    let height_ok = |pl: &Plane| -> bool {
        let nu = pl.normal.dot(&up);
        if !(nu >= cos_tilt) || !(nu > 1e-3) {
            return false;
        }
        match cfg.table_height {
            None => true,
            Some((h, tol)) => {
                // Height along `up` of the plane point below the crop centre.
                let t = (pl.offset - pl.normal.dot(&centre)) / nu;
                let ph = up.dot(&centre) + t;
                (ph - h).abs() <= tol
            }
        }
    };

    let thr = cfg.inlier_threshold;
    let mut best: Option<(Plane, usize)> = None;
    let mut needed = cfg.ransac_iterations as u32;
    let mut it = 0u32;
    while it < needed.max(cfg.ransac_min_iterations as u32) && it < cfg.ransac_iterations as u32 {
        it += 1;
        let a = rng.below(m as u32) as usize;
        let b = rng.below(m as u32) as usize;
        let c = rng.below(m as u32) as usize;
        if a == b || b == c || a == c {
            continue;
        }
        let Some(pl) = Plane::from_points(&eval[a], &eval[b], &eval[c]) else {
            continue;
        };
        let pl = pl.flipped_toward(&up);
        if !height_ok(&pl) {
            continue;
        }
        let count = eval.iter().filter(|p| pl.height(p).abs() < thr).count();
        if best.is_none_or(|(_, bc)| count > bc) {
            best = Some((pl, count));
            // Adaptive bound for 99% confidence of one all-inlier triple.
            let w = count as f32 / m as f32;
            let w3 = w * w * w;
            if w3 >= 0.999_999 {
                needed = 1;
            } else if w3 > 1e-6 {
                let k = libm::logf(0.01) / libm::logf(1.0 - w3);
                needed = if k.is_finite() {
                    (k as u32).saturating_add(1)
                } else {
                    needed
                };
            }
        }
    }
    let Some((mut plane, _)) = best else {
        return Err(SegmentError::NoPlane);
    };

    // Least-squares refinement on every cropped inlier.
    let anchor = eval[0];
    let mut inliers = 0usize;
    let mut rms = 0.0f32;
    for _ in 0..cfg.refine_iterations.max(1) {
        let mut mom = Moments::default();
        let mut row = Moments::default();
        let mut sq = 0.0f32;
        let mut sq_row = 0.0f32;
        let mut count = 0usize;
        for (i, p) in pts.iter().enumerate() {
            if i % 1024 == 0 {
                mom.merge(&row);
                row = Moments::default();
                sq += sq_row;
                sq_row = 0.0;
            }
            if !is_valid(p) || !crop.contains(p) {
                continue;
            }
            let h = plane.height(p);
            if h.abs() < thr {
                row.add(&(p - anchor));
                sq_row += h * h;
                count += 1;
            }
        }
        mom.merge(&row);
        sq += sq_row;
        if count < 3 {
            break;
        }
        inliers = count;
        rms = libm::sqrtf(sq / count as f32);
        let Some((_, vecs)) = sym_eigen3(mom.covariance()) else {
            break;
        };
        let nrm = vecs[0];
        let mean = mom.mean() + anchor;
        let cand = Plane::through(&mean, &nrm).flipped_toward(&up);
        if !height_ok(&cand) {
            break;
        }
        plane = cand;
    }
    if inliers < 3 {
        return Err(SegmentError::NoPlane);
    }
    Ok(TablePlane {
        plane,
        inliers,
        rms,
        hypotheses: it as u16,
    })
}

/// Labels every slot of `scan` against a known table plane: [`Label::Object`]
/// for `segmented(γ)`, with hysteresis growth (see the module doc).
pub fn classify(
    scan: &Scan<'_>,
    cfg: &SegmentConfig,
    table: &TablePlane,
    labels: &mut [Label],
    scratch: &mut [f32],
) -> Result<Segmentation, SegmentError> {
    cfg.validate()?;
    let n = scan.len();
    if labels.len() < n {
        return Err(SegmentError::LabelsTooSmall {
            needed: n,
            capacity: labels.len(),
        });
    }
    let need = cfg.scratch_len(scan.cols(), scan.rows());
    if scratch.len() < need {
        return Err(SegmentError::ScratchTooSmall {
            needed: need,
            capacity: scratch.len(),
        });
    }
    if !is_finite3(&table.plane.normal) || !table.plane.offset.is_finite() {
        return Err(SegmentError::NoPlane);
    }
    let pts = scan.points();
    let plane = &table.plane;
    let crop = &cfg.crop;
    let rms = if table.rms.is_finite() {
        table.rms
    } else {
        0.0
    };
    let margin = cfg.margin.max(cfg.margin_sigmas * rms);
    let grow_margin = cfg.grow_margin.max(cfg.grow_sigmas * rms).min(margin);
    let mut object = 0usize;
    let mut undecided = 0usize;
    let cols = scan.cols() as usize;
    let bsz = cfg.block.max(1) as usize;
    let bcols = cols.div_ceil(bsz);
    let (bsum, bcnt) = scratch[..need].split_at_mut(need / 2);
    // Block means are winsorised at ±clip, so the few wall-bottom slots of a
    // block beside an object's base cannot lift it: only a block that is
    // raised as a whole (a floor) reaches the threshold.
    let clip = 1.75 * cfg.smooth_margin.max(cfg.smooth_sigmas * rms / bsz as f32);
    bsum.fill(0.0);
    bcnt.fill(0.0);
    for (i, (l, p)) in labels.iter_mut().zip(pts).enumerate() {
        *l = if !is_valid(p) {
            Label::NoReturn
        } else if !crop.contains(p) {
            Label::Outside
        } else {
            let h = plane.height(p);
            if need > 0 && h.abs() <= margin {
                let b = (i / cols / bsz) * bcols + (i % cols) / bsz;
                bsum[b] += h.clamp(-clip, clip);
                bcnt[b] += 1.0;
            }
            if h > margin {
                object += 1;
                Label::Object
            } else if h > grow_margin {
                undecided += 1;
                Label::Undecided
            } else {
                Label::Table
            }
        };
    }
    let labels = &mut labels[..n];
    // Thin raised surfaces (a pan's floor 2 mm above the table) sit inside
    // the table's noise pixel by pixel but not on average: slots whose block
    // mean is clearly above the table become growth candidates too.
    if need > 0 {
        let thr = cfg
            .smooth_margin
            .max(cfg.smooth_sigmas * rms / bsz as f32)
            .min(margin);
        let floor = -3.0 * rms.max(0.0005);
        let brows = scan.rows() as usize;
        let raised = |bx: usize, by: usize| -> bool {
            let b = by * bcols + bx;
            let c = bcnt[b];
            c >= 4.0 && bsum[b] / c > thr
        };
        for (i, (l, p)) in labels.iter_mut().zip(pts).enumerate() {
            if *l != Label::Table {
                continue;
            }
            // The slot's block and the three others of its bilinear footprint,
            // so slots near a block edge are judged by the side they face.
            let (c, r) = (i % cols, i / cols);
            let (bx, by) = (c / bsz, r / bsz);
            let nx = if (c % bsz) * 2 < bsz {
                bx.checked_sub(1)
            } else {
                Some(bx + 1)
            }
            .filter(|&x| x < bcols);
            let ny = if (r % bsz) * 2 < bsz {
                by.checked_sub(1)
            } else {
                Some(by + 1)
            }
            .filter(|&y| y < brows.div_ceil(bsz));
            let hit = raised(bx, by)
                || nx.is_some_and(|x| raised(x, by))
                || ny.is_some_and(|y| raised(bx, y))
                || nx.zip(ny).is_some_and(|(x, y)| raised(x, y));
            if hit && plane.height(p) > floor {
                *l = Label::Undecided;
                undecided += 1;
            }
        }
    }
    let mut grown = 0usize;
    if undecided > 0 && object > 0 {
        let rows = scan.rows() as usize;
        let step = cfg.grow_step * scan.stride() as f32;
        let step2 = step * step;
        let near = |i: usize, j: usize| (pts[i] - pts[j]).norm_squared() <= step2;
        for _ in 0..cfg.grow_passes {
            let mut changed = 0usize;
            // Forward sweep: neighbours W, NW, N, NE.
            for r in 0..rows {
                for c in 0..cols {
                    let i = r * cols + c;
                    if labels[i] != Label::Undecided {
                        continue;
                    }
                    let mut hit = false;
                    if c > 0 {
                        hit |= labels[i - 1] == Label::Object && near(i, i - 1);
                    }
                    if r > 0 {
                        let up_i = i - cols;
                        hit = hit
                            || (labels[up_i] == Label::Object && near(i, up_i))
                            || (c > 0 && labels[up_i - 1] == Label::Object && near(i, up_i - 1))
                            || (c + 1 < cols
                                && labels[up_i + 1] == Label::Object
                                && near(i, up_i + 1));
                    }
                    if hit {
                        labels[i] = Label::Object;
                        changed += 1;
                    }
                }
            }
            // Backward sweep: neighbours E, SE, S, SW.
            for r in (0..rows).rev() {
                for c in (0..cols).rev() {
                    let i = r * cols + c;
                    if labels[i] != Label::Undecided {
                        continue;
                    }
                    let mut hit = false;
                    if c + 1 < cols {
                        hit |= labels[i + 1] == Label::Object && near(i, i + 1);
                    }
                    if r + 1 < rows {
                        let dn = i + cols;
                        hit = hit
                            || (labels[dn] == Label::Object && near(i, dn))
                            || (c + 1 < cols && labels[dn + 1] == Label::Object && near(i, dn + 1))
                            || (c > 0 && labels[dn - 1] == Label::Object && near(i, dn - 1));
                    }
                    if hit {
                        labels[i] = Label::Object;
                        changed += 1;
                    }
                }
            }
            grown += changed;
            if changed == 0 || grown == undecided {
                break;
            }
        }
    }
    let mut table_points = 0usize;
    let mut outside = 0usize;
    for l in labels.iter_mut() {
        match *l {
            Label::Undecided => {
                *l = Label::Table;
                table_points += 1;
            }
            Label::Table => table_points += 1,
            Label::Outside => outside += 1,
            _ => {}
        }
    }
    Ok(Segmentation {
        table: *table,
        object: object + grown,
        grown,
        table_points,
        outside,
        margin,
        grow_margin,
    })
}

/// `segmented(γ)`: fits the table plane and labels the scan. On error the
/// labels are unchanged.
pub fn segment(
    scan: &Scan<'_>,
    cfg: &SegmentConfig,
    rng: &mut Prng,
    labels: &mut [Label],
    scratch: &mut [f32],
) -> Result<Segmentation, SegmentError> {
    if labels.len() < scan.len() {
        return Err(SegmentError::LabelsTooSmall {
            needed: scan.len(),
            capacity: labels.len(),
        });
    }
    let need = cfg.scratch_len(scan.cols(), scan.rows());
    if scratch.len() < need {
        return Err(SegmentError::ScratchTooSmall {
            needed: need,
            capacity: scratch.len(),
        });
    }
    let table = fit_table_plane(scan, cfg, rng)?;
    classify(scan, cfg, &table, labels, scratch)
}
