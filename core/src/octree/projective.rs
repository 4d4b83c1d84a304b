//! The fast integrator: hierarchical projective integration of a depth image.
//!
//! Instead of walking every ray through every voxel, the tree is swept top
//! down once per image. Each node's box is projected into the image (through
//! the lens model: the box's corners give an undistorted rectangle, whose
//! distorted bounds give a pixel rectangle) and compared with a min/max
//! pyramid of the pixels' free-space depths:
//!
//! - **wholly in front** of every measurement in its rectangle (box depth
//!   `z_max` < pyramid `min`), inside the image, and close enough that the
//!   rays are denser than the voxels there (each voxel's inscribed sphere
//!   projects to a disc wider than the local ray spacing, measured per pixel):
//!   every voxel inside is crossed by some ray before its endpoint, so the
//!   whole subtree gets one miss in one update — typically a large pruned leaf;
//! - **wholly behind** every measurement (`z_min` > pyramid `max`), outside
//!   the image, or behind the camera: no ray reaches it; unknown stays unknown;
//! - otherwise it **straddles**: recurse into the children.
//!
//! At voxel level the decision is made exactly as the ray caster would: the
//! voxel is occupied when a pixel's endpoint lies in it (same key
//! computation), free when some pixel's ray segment passes through the box
//! and leaves it before its end (a slab test per pixel of the rectangle,
//! nearest the centre first), unknown otherwise; the sensor's own voxel is
//! free as OctoMap adds it to every ray. A voxel is updated at most once per
//! image and occupied wins over free, as in OctoMap's `insertPointCloud`.
//!
//! ## Where it differs from the ray caster, and why
//! 1. *Ties.* The ray caster follows OctoMap's DDA (float direction, double
//!    step sums); the slab test here is `f32` on the same segments. A ray
//!    that grazes a voxel's edge or corner to within ~1e-7 m may be counted
//!    on one side by one and on the other by the other.
//! 2. *Voxels touching the camera plane.* Boxes straddling the plane 1 µm in
//!    front of the sensor are projected from their part in front of it; a
//!    ray crossing such a voxel only within that micrometre is missed.
//! 3. *Lens model.* The pixel rectangle of a box is found from its
//!    undistorted rectangle's corners and axis crossings, which bounds it
//!    exactly when the distortion is monotonic over the image (true of the
//!    Carmine's calibration); a per-camera check measures the worst excess
//!    and pads the rectangles by it.
//!
//! Everything else — the density condition for whole-subtree misses, the
//! exact voxel tests, the max-range cut and the no-return rule (see
//! [`super::scan`]) — makes the two agree voxel for voxel; the remaining
//! differences are a few voxels per scan (see the agreement test).
//!
//! ## Storage
//! All working memory is caller-owned `u32` words
//! ([`ProjectiveIntegrator::scratch_words`], about 11 words per pixel): the
//! undistorted ray of every pixel and its neighbour spacing (kept across
//! images while the intrinsics do not change), and per image the free depth,
//! endpoint key and depth, and inverse segment vector of every pixel, plus
//! the min/max/spacing pyramid.

use super::key::{Grid, KEY_OFFSET, Key, TREE_DEPTH, cells_per_axis};
use super::scan::{
    IntegrateError, ScanOptions, ScanReport, check_frame, no_return_point, pixel_point_with_ray,
    segment,
};
use super::tree::{Node, Octree, Sweep, SweepCount, Verdict};
use crate::camera::Intrinsics;
use crate::depth::{DepthFrame, units_to_metres};
use crate::math::{Mat3, Vec3};

/// Hint from a parent: no endpoint can lie in this box.
const NO_ENDPOINT: u8 = 1;
/// Distance of the near clipping plane in front of the sensor, metres.
const NEAR: f32 = 1e-6;
/// Required ratio of a voxel's angular size to the local ray spacing for a
/// whole-subtree miss (√2 covers the lattice's covering radius; 1.5 adds
/// margin).
const DENSITY: f32 = 1.5;

/// Offsets of the scratch arrays for one image size.
#[derive(Clone, Copy, Debug)]
struct Layout {
    w: usize,
    h: usize,
    n: usize,
    levels: usize,
    pyr: [usize; 17],
    dims: [(usize, usize); 17],
    total: usize,
}

// Camera arrays (in units of `n` words): undistorted ray x, y and spacing.
const RX: usize = 0;
const RY: usize = 1;
const SP: usize = 2;
/// Endpoint depth per pixel (0 = none), per image.
const ZE_ARR: usize = 3;
// Per-image records start at `REC · n`, `RECW` words per pixel, fields:
const REC: usize = 4;
const RECW: usize = 6;
/// Free depth (camera z where the ray's free part ends; 0 = no ray).
const ZF: usize = 0;
/// Inverse of the segment vector (world frame), x, y, z.
const IX: usize = 1;
const IY: usize = 2;
const IZ: usize = 3;
/// Endpoint key x | y << 16.
const K0: usize = 4;
/// Endpoint key z | 1 << 16 when the pixel has an endpoint.
const K1: usize = 5;
const PER_PIXEL: usize = REC + RECW;

impl Layout {
    fn new(w: usize, h: usize) -> Layout {
        let n = w * h;
        let mut pyr = [0usize; 17];
        let mut dims = [(0usize, 0usize); 17];
        let mut off = PER_PIXEL * n;
        dims[0] = (w, h);
        let mut l = 0;
        while (dims[l].0 > 1 || dims[l].1 > 1) && l < 16 {
            l += 1;
            let (pw, ph) = dims[l - 1];
            dims[l] = (pw.div_ceil(2), ph.div_ceil(2));
            pyr[l] = off;
            off += 3 * dims[l].0 * dims[l].1;
        }
        Layout {
            w,
            h,
            n,
            levels: l,
            pyr,
            dims,
            total: off,
        }
    }
}

/// What the integrator keeps about the camera its ray table was built for.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CameraCache {
    k: Intrinsics,
    /// Bounds of the pixels' undistorted rays (normalised coordinates).
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    /// Padding of pixel rectangles, pixels.
    pad: f32,
}

/// The hierarchical projective integrator over caller-owned scratch of `u32`
/// words (`&mut [u32]`, `Vec<u32>`, …).
pub struct ProjectiveIntegrator<W> {
    words: W,
    len: usize,
    cam: Option<CameraCache>,
}

impl<W: AsMut<[u32]>> ProjectiveIntegrator<W> {
    /// An integrator working in `words`.
    pub fn new(mut words: W) -> ProjectiveIntegrator<W> {
        let len = words.as_mut().len();
        ProjectiveIntegrator {
            words,
            len,
            cam: None,
        }
    }

    /// Gives the scratch back.
    pub fn into_inner(self) -> W {
        self.words
    }

    /// Length of the scratch, words.
    pub fn scratch_len(&self) -> usize {
        self.len
    }

    /// `u32` words of scratch needed for images from camera `k`.
    pub fn scratch_words(k: &Intrinsics) -> usize {
        Layout::new(k.width as usize, k.height as usize).total
    }

    /// Integrates one depth frame into `tree` (see the module docs).
    pub fn integrate<S: AsRef<[Node]> + AsMut<[Node]>>(
        &mut self,
        tree: &mut Octree<S>,
        frame: &DepthFrame<'_>,
        opts: &ScanOptions,
    ) -> Result<ScanReport, IntegrateError> {
        check_frame(frame, opts)?;
        let k = frame.intrinsics;
        let lay = Layout::new(k.width as usize, k.height as usize);
        let words = self.words.as_mut();
        if words.len() < lay.total {
            return Err(IntegrateError::ScratchTooSmall { needed: lay.total });
        }
        let words = &mut words[..lay.total];
        if self.cam.map(|c| c.k) != Some(k) {
            self.cam = Some(build_camera(&k, &lay, words));
        }
        let cam = self.cam.unwrap_or_else(|| build_camera(&k, &lay, words));
        let grid = *tree.grid();
        let setup = setup_frame(&grid, frame, opts, &lay, words);
        let mut report = ScanReport {
            rays: setup.rays,
            ..ScanReport::default()
        };
        if !setup.anything {
            return Ok(report);
        }
        build_pyramid(&lay, words);
        let mut sw = ProjSweep::new(&grid, frame, &cam, &lay, words, setup);
        let mut count = SweepCount::default();
        let r = tree.sweep(&mut sw, &mut count);
        report = report.with(count);
        match r {
            Ok(()) => Ok(report),
            Err(e) => Err(IntegrateError::from_tree(e, report)),
        }
    }
}

#[inline(always)]
fn f(words: &[u32], i: usize) -> f32 {
    f32::from_bits(words[i])
}

/// Builds the ray table and spacing of a camera.
fn build_camera(k: &Intrinsics, lay: &Layout, words: &mut [u32]) -> CameraCache {
    let (w, h, n) = (lay.w, lay.h, lay.n);
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for v in 0..h {
        for u in 0..w {
            let r = k.ray(u as f32, v as f32);
            let i = v * w + u;
            words[RX * n + i] = r.x.to_bits();
            words[RY * n + i] = r.y.to_bits();
            x0 = x0.min(r.x);
            x1 = x1.max(r.x);
            y0 = y0.min(r.y);
            y1 = y1.max(r.y);
        }
    }
    let mut sp_max = 0.0f32;
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let (x, y) = (f(words, RX * n + i), f(words, RY * n + i));
            let mut s = 0.0f32;
            let mut nb = |j: usize| {
                let dx = f(words, RX * n + j) - x;
                let dy = f(words, RY * n + j) - y;
                s = s.max(libm::sqrtf(dx * dx + dy * dy));
            };
            if u > 0 {
                nb(i - 1);
            }
            if u + 1 < w {
                nb(i + 1);
            }
            if v > 0 {
                nb(i - w);
            }
            if v + 1 < h {
                nb(i + w);
            }
            // A one-pixel image has no neighbours: no lattice, never dense.
            if w * h == 1 {
                s = f32::INFINITY;
            }
            sp_max = sp_max.max(s);
            words[SP * n + i] = s.to_bits();
        }
    }
    let margin = 2.0 * sp_max.min(1.0);
    let mut cam = CameraCache {
        k: *k,
        x0: x0 - margin,
        x1: x1 + margin,
        y0: y0 - margin,
        y1: y1 + margin,
        pad: 0.0,
    };
    cam.pad = 0.05 + 1.5 * lens_excess(&cam);
    cam
}

/// Pixel coordinates of normalised coordinates through the lens.
#[inline(always)]
fn to_pixel(k: &Intrinsics, x: f32, y: f32) -> (f32, f32) {
    let (xd, yd) = k.distortion.apply(x, y);
    (k.fx * xd + k.cx, k.fy * yd + k.cy)
}

/// Pixel bounds of a normalised rectangle from its corners and the points
/// where it crosses the axes.
#[inline(always)]
fn rect_bounds(k: &Intrinsics, x0: f32, x1: f32, y0: f32, y1: f32) -> (f32, f32, f32, f32) {
    let mut b = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    let mut add = |x: f32, y: f32| {
        let (u, v) = to_pixel(k, x, y);
        b.0 = b.0.min(u);
        b.1 = b.1.max(u);
        b.2 = b.2.min(v);
        b.3 = b.3.max(v);
    };
    add(x0, y0);
    add(x1, y0);
    add(x0, y1);
    add(x1, y1);
    if k.distortion.is_none() {
        return b;
    }
    if y0 < 0.0 && y1 > 0.0 {
        add(x0, 0.0);
        add(x1, 0.0);
    }
    if x0 < 0.0 && x1 > 0.0 {
        add(0.0, y0);
        add(0.0, y1);
    }
    b
}

/// Worst amount (pixels) by which densely sampled edges of rectangles over
/// the image exceed [`rect_bounds`]: 0 for a lens monotonic over the image.
fn lens_excess(cam: &CameraCache) -> f32 {
    let k = &cam.k;
    if k.distortion.is_none() {
        return 0.0;
    }
    let mut worst = 0.0f32;
    for &cells in &[1usize, 2, 4, 8, 16] {
        for i in 0..cells {
            for j in 0..cells {
                let x0 = cam.x0 + (cam.x1 - cam.x0) * i as f32 / cells as f32;
                let x1 = cam.x0 + (cam.x1 - cam.x0) * (i + 1) as f32 / cells as f32;
                let y0 = cam.y0 + (cam.y1 - cam.y0) * j as f32 / cells as f32;
                let y1 = cam.y0 + (cam.y1 - cam.y0) * (j + 1) as f32 / cells as f32;
                let b = rect_bounds(k, x0, x1, y0, y1);
                for s in 0..=64 {
                    let t = s as f32 / 64.0;
                    for (x, y) in [
                        (x0 + (x1 - x0) * t, y0),
                        (x0 + (x1 - x0) * t, y1),
                        (x0, y0 + (y1 - y0) * t),
                        (x1, y0 + (y1 - y0) * t),
                    ] {
                        let (u, v) = to_pixel(k, x, y);
                        worst = worst.max(b.0 - u).max(u - b.1).max(b.2 - v).max(v - b.3);
                    }
                }
            }
        }
    }
    worst
}

/// What the per-pixel setup found.
#[derive(Clone, Copy, Debug)]
struct Setup {
    rays: u64,
    /// Some ray or endpoint exists.
    anything: bool,
    origin_key: Option<Key>,
    /// Some ray carves free space (so the origin voxel is free).
    origin_free: bool,
    /// Some endpoint lies in the origin voxel.
    origin_hit: bool,
}

/// Per-pixel free depth, endpoint and segment, exactly as the ray caster
/// derives them from the same points.
fn setup_frame(
    grid: &Grid,
    frame: &DepthFrame<'_>,
    opts: &ScanOptions,
    lay: &Layout,
    words: &mut [u32],
) -> Setup {
    let n = lay.n;
    let pose = &frame.world_from_camera;
    let origin = pose.translation.vector;
    let r = pose.rotation.to_rotation_matrix();
    let axis = r.matrix().column(2).into_owned();
    let ko = grid.point_to_key(&origin);
    let free_rays = match opts.max_range {
        Some(m) if opts.no_return_as_free => Some(m),
        _ => None,
    };
    let mut s = Setup {
        rays: 0,
        anything: false,
        origin_key: ko,
        origin_free: false,
        origin_hit: false,
    };
    let data = frame.image.data();
    for (i, &d) in data.iter().enumerate().take(n) {
        words[REC * n + RECW * i + ZF] = 0;
        words[ZE_ARR * n + i] = 0;
        words[REC * n + RECW * i + K1] = 0;
        let ray = Vec3::new(f(words, RX * n + i), f(words, RY * n + i), 1.0);
        let p = match (pixel_point_with_ray(pose, &ray, d), free_rays) {
            (Some(p), _) => p,
            (None, Some(m)) => no_return_point(pose, &ray, m),
            (None, None) => continue,
        };
        s.rays += 1;
        let seg = segment(&origin, &p, opts.max_range);
        if seg.endpoint {
            if let Some(kp) = grid.point_to_key(&p) {
                words[REC * n + RECW * i + K0] = u32::from(kp.0[0]) | (u32::from(kp.0[1]) << 16);
                words[REC * n + RECW * i + K1] = u32::from(kp.0[2]) | (1 << 16);
                words[ZE_ARR * n + i] = units_to_metres(d).to_bits();
                s.anything = true;
                if Some(kp) == ko {
                    s.origin_hit = true;
                }
            }
        }
        let (Some(ko), Some(ke)) = (ko, grid.point_to_key(&seg.end)) else {
            continue;
        };
        if ko == ke {
            continue;
        }
        let e = seg.end - origin;
        let z = if seg.endpoint {
            units_to_metres(d)
        } else {
            axis.dot(&e)
        };
        if !(z > 0.0) {
            continue;
        }
        words[REC * n + RECW * i + ZF] = z.to_bits();
        let inv = |c: f32| 1.0 / if c == 0.0 { 1e-30 } else { c };
        words[REC * n + RECW * i + IX] = inv(e.x).to_bits();
        words[REC * n + RECW * i + IY] = inv(e.y).to_bits();
        words[REC * n + RECW * i + IZ] = inv(e.z).to_bits();
        s.anything = true;
        s.origin_free = true;
    }
    s
}

/// Builds pyramid levels 1.. from the per-pixel arrays: per cell the minimum
/// free depth, the maximum of free and endpoint depth, and the maximum ray
/// spacing.
fn build_pyramid(lay: &Layout, words: &mut [u32]) {
    let n = lay.n;
    for l in 1..=lay.levels {
        let (pw, ph) = lay.dims[l - 1];
        let (cw, ch) = lay.dims[l];
        for cy in 0..ch {
            for cx in 0..cw {
                let mut mn = f32::MAX;
                let mut mx = 0.0f32;
                let mut sp = 0.0f32;
                for dy in 0..2 {
                    for dx in 0..2 {
                        let (x, y) = (2 * cx + dx, 2 * cy + dy);
                        if x >= pw || y >= ph {
                            continue;
                        }
                        let (a, b, c) = if l == 1 {
                            let i = y * lay.w + x;
                            let zf = f(words, REC * n + RECW * i + ZF);
                            (zf, zf.max(f(words, ZE_ARR * n + i)), f(words, SP * n + i))
                        } else {
                            let j = lay.pyr[l - 1] + 3 * (y * pw + x);
                            (f(words, j), f(words, j + 1), f(words, j + 2))
                        };
                        mn = mn.min(a);
                        mx = mx.max(b);
                        sp = sp.max(c);
                    }
                }
                let j = lay.pyr[l] + 3 * (cy * cw + cx);
                words[j] = mn.to_bits();
                words[j + 1] = mx.to_bits();
                words[j + 2] = sp.to_bits();
            }
        }
    }
}

/// `ceil` of a non-negative finite value.
#[inline(always)]
fn ceil_nonneg(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) < x { t + 1 } else { t }
}

/// Pixel rectangles larger than this (pixels) are classified voxel by voxel
/// (nearest-centre pixel first) rather than in one pass over the rectangle.
const BATCH_MAX_PIXELS: i32 = 1024;

/// A node's box as the classifier sees it.
#[derive(Clone, Copy, Debug)]
struct BoxView {
    /// Minimum corner relative to the sensor, world frame.
    lo: [f32; 3],
    /// Edge length.
    size: f32,
    zmin: f32,
    zmax: f32,
    /// Pixel rectangle (inclusive), empty when `u0 > u1`.
    u0: i32,
    u1: i32,
    v0: i32,
    v1: i32,
    /// The padded projection lies inside the image.
    inside: bool,
}

struct ProjSweep<'a> {
    k: Intrinsics,
    cam: CameraCache,
    lay: &'a Layout,
    w: &'a [u32],
    /// camera_from_world rotation.
    rt: Mat3,
    /// Origin in world coordinates, f64.
    o: [f64; 3],
    res: f64,
    /// Camera-frame offsets of the 8 corners per depth.
    off: [[Vec3; 8]; 17],
    zoff: [(f32, f32); 17],
    /// Camera-frame offsets of the centres of a depth-15 node's 8 voxels.
    coff: [Vec3; 8],
    setup: Setup,
    /// Global maximum depth reached by any ray or endpoint.
    dmax_all: f32,
    /// The view computed by the last `classify` at depth 15.
    last: Option<(Key, BoxView)>,
}

impl<'a> ProjSweep<'a> {
    fn new(
        grid: &Grid,
        frame: &DepthFrame<'_>,
        cam: &CameraCache,
        lay: &'a Layout,
        w: &'a [u32],
        setup: Setup,
    ) -> ProjSweep<'a> {
        let r = frame.world_from_camera.rotation.to_rotation_matrix();
        let rt = r.matrix().transpose();
        let t = frame.world_from_camera.translation.vector;
        let mut off = [[Vec3::zeros(); 8]; 17];
        let mut zoff = [(0.0f32, 0.0f32); 17];
        for d in 0..=TREE_DEPTH as usize {
            let s = (grid.node_size(d as u8)) as f32;
            let mut lo = f32::MAX;
            let mut hi = f32::MIN;
            for (j, o) in off[d].iter_mut().enumerate() {
                let c = Vec3::new(
                    if j & 1 != 0 { s } else { 0.0 },
                    if j & 2 != 0 { s } else { 0.0 },
                    if j & 4 != 0 { s } else { 0.0 },
                );
                *o = rt * c;
                lo = lo.min(o.z);
                hi = hi.max(o.z);
            }
            zoff[d] = (lo, hi);
        }
        let r16 = grid.resolution() as f32;
        let mut coff = [Vec3::zeros(); 8];
        for (j, c) in coff.iter_mut().enumerate() {
            let h = |bit: usize| if j & bit != 0 { 1.5 * r16 } else { 0.5 * r16 };
            *c = rt * Vec3::new(h(1), h(2), h(4));
        }
        let top = lay.levels;
        let dmax_all = if top == 0 {
            let mut m = 0.0f32;
            for i in 0..lay.n {
                m = m
                    .max(f(w, REC * lay.n + RECW * i + ZF))
                    .max(f(w, ZE_ARR * lay.n + i));
            }
            m
        } else {
            f(w, lay.pyr[top] + 1)
        };
        ProjSweep {
            k: frame.intrinsics,
            cam: *cam,
            lay,
            w,
            rt,
            o: [f64::from(t.x), f64::from(t.y), f64::from(t.z)],
            res: grid.resolution(),
            off,
            zoff,
            coff,
            setup,
            dmax_all,
            last: None,
        }
    }

    /// Projects the node box; `None` when no ray can reach it.
    #[inline]
    fn view(&self, key: Key, depth: u8) -> Option<BoxView> {
        let d = depth as usize;
        let size = self.res * f64::from(cells_per_axis(depth));
        let mut lo = [0.0f32; 3];
        for (i, l) in lo.iter_mut().enumerate() {
            *l = (f64::from(i32::from(key.0[i]) - KEY_OFFSET) * self.res - self.o[i]) as f32;
        }
        let base = self.rt * Vec3::new(lo[0], lo[1], lo[2]);
        let zmin = base.z + self.zoff[d].0;
        let zmax = base.z + self.zoff[d].1;
        if zmax <= NEAR || zmin > self.dmax_all {
            return None;
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        let corners = &self.off[d];
        let mut add = |p: Vec3| {
            let inv = 1.0 / p.z;
            let (x, y) = (p.x * inv, p.y * inv);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        };
        if zmin >= NEAR {
            for c in corners {
                add(base + c);
            }
        } else {
            // Clip the box against the near plane.
            for (j, c) in corners.iter().enumerate() {
                let a = base + c;
                if a.z >= NEAR {
                    add(a);
                }
                for bit in [1usize, 2, 4] {
                    if j & bit == 0 {
                        let b = base + corners[j | bit];
                        if (a.z < NEAR) != (b.z < NEAR) {
                            let t = (NEAR - a.z) / (b.z - a.z);
                            let mut p = a + (b - a) * t;
                            p.z = NEAR;
                            add(p);
                        }
                    }
                }
            }
        }
        let c = &self.cam;
        let (x0, x1, y0, y1) = (x0.max(c.x0), x1.min(c.x1), y0.max(c.y0), y1.min(c.y1));
        if !(x0 <= x1 && y0 <= y1) {
            return None;
        }
        let (umin, umax, vmin, vmax) = rect_bounds(&self.k, x0, x1, y0, y1);
        let pad = c.pad;
        let (umin, umax, vmin, vmax) = (umin - pad, umax + pad, vmin - pad, vmax + pad);
        let (wm, hm) = ((self.lay.w - 1) as f32, (self.lay.h - 1) as f32);
        let inside = zmin >= NEAR && umin >= 0.0 && vmin >= 0.0 && umax <= wm && vmax <= hm;
        if !(umax >= 0.0 && vmax >= 0.0 && umin <= wm && vmin <= hm) {
            return None;
        }
        let (u0, u1) = (ceil_nonneg(umin.max(0.0)), umax.min(wm) as i32);
        let (v0, v1) = (ceil_nonneg(vmin.max(0.0)), vmax.min(hm) as i32);
        if u0 > u1 || v0 > v1 {
            return None;
        }
        Some(BoxView {
            lo,
            size: size as f32,
            zmin,
            zmax,
            u0,
            u1,
            v0,
            v1,
            inside,
        })
    }

    /// (min free depth, max depth, max spacing) over a pixel rectangle,
    /// from up to 4×4 pyramid cells covering it.
    #[inline]
    fn query(&self, b: &BoxView) -> (f32, f32, f32) {
        let (u0, u1, v0, v1) = (b.u0 as usize, b.u1 as usize, b.v0 as usize, b.v1 as usize);
        let mut l = 0usize;
        while (u1 >> l) - (u0 >> l) > 3 || (v1 >> l) - (v0 >> l) > 3 {
            l += 1;
        }
        let n = self.lay.n;
        let mut mn = f32::MAX;
        let mut mx = 0.0f32;
        let mut sp = 0.0f32;
        for y in (v0 >> l)..=(v1 >> l) {
            for x in (u0 >> l)..=(u1 >> l) {
                if l == 0 {
                    let i = y * self.lay.w + x;
                    let zf = f(self.w, REC * n + RECW * i + ZF);
                    mn = mn.min(zf);
                    mx = mx.max(zf).max(f(self.w, ZE_ARR * n + i));
                    sp = sp.max(f(self.w, SP * n + i));
                } else {
                    let j = self.lay.pyr[l] + 3 * (y * self.lay.dims[l].0 + x);
                    mn = mn.min(f(self.w, j));
                    mx = mx.max(f(self.w, j + 1));
                    sp = sp.max(f(self.w, j + 2));
                }
            }
        }
        (mn, mx, sp)
    }

    /// True when pixel `i`'s segment passes through the box and leaves it
    /// before its end.
    #[inline(always)]
    fn crosses(&self, i: usize, b: &BoxView) -> bool {
        self.crosses_box(i, b.lo, b.size)
    }

    /// As [`Self::crosses`] for the box `[lo, lo + size]` (relative to the sensor).
    #[inline(always)]
    fn crosses_box(&self, i: usize, lo: [f32; 3], size: f32) -> bool {
        let o = REC * self.lay.n + RECW * i;
        let r = &self.w[o..o + RECW];
        if r[ZF] == 0 {
            return false;
        }
        let inv = [
            f32::from_bits(r[IX]),
            f32::from_bits(r[IY]),
            f32::from_bits(r[IZ]),
        ];
        let mut tin = 0.0f32;
        let mut tout = f32::MAX;
        for (lo, inv) in lo.iter().zip(inv) {
            let t1 = lo * inv;
            let t2 = (lo + size) * inv;
            tin = tin.max(t1.min(t2));
            tout = tout.min(t1.max(t2));
        }
        tin < tout && tout <= 1.0
    }

    #[inline(always)]
    fn endpoint_in(&self, i: usize, key: Key) -> bool {
        let n = self.lay.n;
        let k1 = self.w[REC * n + RECW * i + K1];
        k1 >> 16 != 0
            && self.w[REC * n + RECW * i + K0] == u32::from(key.0[0]) | (u32::from(key.0[1]) << 16)
            && (k1 & 0xFFFF) == u32::from(key.0[2])
    }

    fn voxel(&self, key: Key, hint: u8) -> Verdict {
        if Some(key) == self.setup.origin_key {
            return if self.setup.origin_hit {
                Verdict::Hit
            } else if self.setup.origin_free {
                Verdict::Miss
            } else {
                Verdict::Skip
            };
        }
        let Some(b) = self.view(key, TREE_DEPTH) else {
            return Verdict::Skip;
        };
        let (mn, mx, _) = self.query(&b);
        if b.zmin > mx {
            return Verdict::Skip;
        }
        let w = self.lay.w;
        if hint & NO_ENDPOINT != 0 || b.zmax < mn {
            // Only a crossing ray is needed: try the pixel nearest the centre.
            let h = 0.5 * b.size;
            let cc = self.rt * Vec3::new(b.lo[0] + h, b.lo[1] + h, b.lo[2] + h);
            let (pu, pv) = if cc.z > NEAR {
                to_pixel(&self.k, cc.x / cc.z, cc.y / cc.z)
            } else {
                (-1.0, -1.0)
            };
            let (cu, cv) = ((pu + 0.5) as i32, (pv + 0.5) as i32);
            if pu >= -0.5
                && pv >= -0.5
                && cu >= b.u0
                && cu <= b.u1
                && cv >= b.v0
                && cv <= b.v1
                && self.crosses(cv as usize * w + cu as usize, &b)
            {
                return Verdict::Miss;
            }
            for v in b.v0..=b.v1 {
                for u in b.u0..=b.u1 {
                    if self.crosses(v as usize * w + u as usize, &b) {
                        return Verdict::Miss;
                    }
                }
            }
            return Verdict::Skip;
        }
        let mut free = false;
        for v in b.v0..=b.v1 {
            for u in b.u0..=b.u1 {
                let i = v as usize * w + u as usize;
                if self.endpoint_in(i, key) {
                    return Verdict::Hit;
                }
                if !free && self.crosses(i, &b) {
                    free = true;
                }
            }
        }
        if free { Verdict::Miss } else { Verdict::Skip }
    }
}

impl ProjSweep<'_> {
    /// The eight voxels of a depth-15 node in one pass over its pixels: each
    /// ray's segment is cut by the node's three mid-planes into the children
    /// it passes through, in order; a child the segment leaves before its end
    /// is free, the child holding an endpoint is occupied.
    fn voxels(&mut self, key: Key, hint: u8, out: &mut [Verdict; 8]) {
        #[cfg(target_arch = "x86_64")]
        if crate::wide::enabled() {
            // SAFETY: `wide::enabled` is true only where CPUID and XGETBV
            // report AVX2 usable.
            #[allow(unsafe_code)]
            return unsafe { self.voxels_avx2(key, hint, out) };
        }
        self.voxels_with(key, hint, out, &free_children_by_events)
    }

    /// [`Self::voxels`] compiled for AVX2, the children a ray frees found
    /// with [`free_children_avx2`] (the same sets, bit for bit: tested).
    ///
    /// # Safety
    /// The processor must support AVX2 and the OS save its registers.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[target_feature(enable = "avx2")]
    unsafe fn voxels_avx2(&mut self, key: Key, hint: u8, out: &mut [Verdict; 8]) {
        self.voxels_with(key, hint, out, &|t, inv, tin, tout| {
            if t.is_finite() {
                // SAFETY: this function runs only where AVX2 is usable.
                unsafe { free_children_avx2(t) }
            } else {
                free_children_by_events(t, inv, tin, tout)
            }
        })
    }

    /// [`Self::voxels`] with `free_of` finding the children a ray leaves
    /// before its end.
    #[inline(always)]
    fn voxels_with(
        &mut self,
        key: Key,
        hint: u8,
        out: &mut [Verdict; 8],
        free_of: &impl Fn(&SlabTimes, &[f32; 3], f32, f32) -> u8,
    ) {
        *out = [Verdict::Skip; 8];
        let b = match self.last.take() {
            Some((k, v)) if k == key => Some(v),
            _ => self.view(key, TREE_DEPTH - 1),
        };
        let origin_child = self
            .setup
            .origin_key
            .filter(|k| k.at_depth(TREE_DEPTH - 1) == key)
            .map(|k| k.child_index(TREE_DEPTH - 1));
        let Some(b) = b else {
            if origin_child.is_some() {
                for (j, o) in out.iter_mut().enumerate() {
                    *o = self.voxel(key.child(j, TREE_DEPTH - 1), hint);
                }
            }
            return;
        };
        if origin_child.is_some() || (b.u1 - b.u0 + 1) * (b.v1 - b.v0 + 1) > BATCH_MAX_PIXELS {
            for (j, o) in out.iter_mut().enumerate() {
                *o = self.voxel(key.child(j, TREE_DEPTH - 1), hint);
            }
            return;
        }
        let (n, w) = (self.lay.n, self.lay.w);
        let half = 0.5 * b.size;
        let lo = b.lo;
        let hi = [lo[0] + b.size, lo[1] + b.size, lo[2] + b.size];
        let mid = [lo[0] + half, lo[1] + half, lo[2] + half];
        let (kx, ky, kz) = (
            u32::from(key.0[0]),
            u32::from(key.0[1]),
            u32::from(key.0[2]),
        );
        let mut free = 0u8;
        let mut hit = 0u8;
        let only_free = hint & NO_ENDPOINT != 0;
        if only_free {
            // Each voxel needs one witness ray: try the pixel nearest its centre.
            let base_cam = self.rt * Vec3::new(lo[0], lo[1], lo[2]);
            let vs = half;
            for j in 0..8 {
                let cc = base_cam + self.coff[j];
                if !(cc.z > NEAR) {
                    continue;
                }
                let (pu, pv) = to_pixel(&self.k, cc.x / cc.z, cc.y / cc.z);
                let (iu, iv) = ((pu + 0.5) as i32, (pv + 0.5) as i32);
                if pu < -0.5 || pv < -0.5 || iu < b.u0 || iu > b.u1 || iv < b.v0 || iv > b.v1 {
                    continue;
                }
                let clo = [
                    if j & 1 != 0 { mid[0] } else { lo[0] },
                    if j & 2 != 0 { mid[1] } else { lo[1] },
                    if j & 4 != 0 { mid[2] } else { lo[2] },
                ];
                if self.crosses_box(iv as usize * w + iu as usize, clo, vs) {
                    free |= 1 << j;
                }
            }
            if free == 0xFF {
                *out = [Verdict::Miss; 8];
                return;
            }
        }
        let base = REC * n;
        'rows: for v in b.v0..=b.v1 {
            let row = base + RECW * (v as usize * w);
            for u in b.u0..=b.u1 {
                let o = row + RECW * u as usize;
                let r = &self.w[o..o + RECW];
                let k1 = r[K1];
                if k1 >> 16 != 0 {
                    let k0 = r[K0];
                    let (x, y, z) = (k0 & 0xFFFF, k0 >> 16, k1 & 0xFFFF);
                    if (x & !1) == kx && (y & !1) == ky && (z & !1) == kz {
                        hit |= 1 << ((x & 1) | ((y & 1) << 1) | ((z & 1) << 2));
                    }
                }
                // The free part of the ray ends before the box's nearest depth
                // (or there is no ray): it cannot cross the box.
                if !(f32::from_bits(r[ZF]) > b.zmin) {
                    continue;
                }
                let inv = [
                    f32::from_bits(r[IX]),
                    f32::from_bits(r[IY]),
                    f32::from_bits(r[IZ]),
                ];
                let mut tin = 0.0f32;
                let mut tout = f32::MAX;
                let mut t = SlabTimes::default();
                for a in 0..3 {
                    t.lo[a] = lo[a] * inv[a];
                    t.hi[a] = hi[a] * inv[a];
                    tin = tin.max(t.lo[a].min(t.hi[a]));
                    tout = tout.min(t.lo[a].max(t.hi[a]));
                    t.mid[a] = mid[a] * inv[a];
                }
                if !(tin < tout) || tin >= 1.0 {
                    continue;
                }
                free |= free_of(&t, &inv, tin, tout);
                if only_free && free == 0xFF {
                    break 'rows;
                }
            }
        }
        for (j, o) in out.iter_mut().enumerate() {
            *o = if hit & (1 << j) != 0 {
                Verdict::Hit
            } else if free & (1 << j) != 0 {
                Verdict::Miss
            } else {
                Verdict::Skip
            };
        }
    }
}

/// The times at which a ray (from the sensor at t = 0 to its end at t = 1)
/// crosses a depth-15 node's planes on each axis: its low faces, its
/// mid-planes and its high faces (each plane's coordinate, relative to the
/// sensor, times the ray's inverse direction).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct SlabTimes {
    lo: [f32; 3],
    mid: [f32; 3],
    hi: [f32; 3],
}

impl SlabTimes {
    /// Whether every time is finite (the vector child test's condition; it
    /// exists on x86-64 only, and so does this).
    #[cfg(any(target_arch = "x86_64", test))]
    fn is_finite(&self) -> bool {
        self.lo
            .iter()
            .chain(&self.mid)
            .chain(&self.hi)
            .all(|t| t.is_finite())
    }
}

/// The children of a node that a ray leaves before its end, by walking it
/// (`tin`, `tout`: where it enters and leaves the node, `tin` ≥ 0): the child
/// at the entry, then one child further at each mid-plane crossing inside
/// (`tin`, `tout`), in order, until the ray's end. Any times, infinite or NaN
/// ones included (rays parallel to an axis).
#[inline(always)]
fn free_children_by_events(t: &SlabTimes, inv: &[f32; 3], tin: f32, tout: f32) -> u8 {
    let tm = t.mid;
    let mut free = 0u8;
    let mut c = 0usize;
    let mut ev = [(f32::MAX, 0usize); 3];
    let mut ne = 0;
    for a in 0..3 {
        if (tm[a] <= tin) == (inv[a] > 0.0) {
            c |= 1 << a;
        }
        if tm[a] > tin && tm[a] < tout {
            ev[ne] = (tm[a], a);
            ne += 1;
        }
    }
    if ne > 1 {
        if ev[1].0 < ev[0].0 {
            ev.swap(0, 1);
        }
        if ne > 2 {
            if ev[2].0 < ev[1].0 {
                ev.swap(1, 2);
            }
            if ev[1].0 < ev[0].0 {
                ev.swap(0, 1);
            }
        }
    }
    let mut t0 = tin;
    for &(t, a) in &ev[..ne] {
        if t > 1.0 {
            break;
        }
        if t > t0 {
            free |= 1 << c;
        }
        c ^= 1 << a;
        t0 = t;
    }
    if tout <= 1.0 && tout > t0 {
        free |= 1 << c;
    }
    free
}

/// [`free_children_by_events`] for finite times, without branches, the
/// eight children in the lanes of one 256-bit vector: child `j` (bit `a` set
/// for the upper half on axis `a`) spans [lo, mid] or [mid, hi] of each
/// axis's times, the ray is inside it from the latest of its slab entries
/// (and t = 0) to the earliest of its exits, and frees it when that interval
/// is not empty and ends by t = 1. For finite times the walk visits exactly
/// these intervals, compared the same way, so the sets are the same (tested:
/// `the_vector_child_test_frees_the_children_the_walk_frees`).
///
/// # Safety
/// The processor must support AVX2 and the OS save its registers.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn free_children_avx2(t: &SlabTimes) -> u8 {
    use core::arch::x86_64::*;
    // Lanes whose child index has bit 0, 1, 2 set take the upper half.
    const UP: [i32; 3] = [0b1010_1010, 0b1100_1100, 0b1111_0000];
    let mut tin = _mm256_setzero_ps();
    let mut tout = _mm256_set1_ps(f32::MAX);
    macro_rules! axis {
        ($a:expr) => {{
            let (l, m, h) = (t.lo[$a], t.mid[$a], t.hi[$a]);
            let (le, lx) = if l < m { (l, m) } else { (m, l) };
            let (ue, ux) = if m < h { (m, h) } else { (h, m) };
            let enter = _mm256_blend_ps::<{ UP[$a] }>(_mm256_set1_ps(le), _mm256_set1_ps(ue));
            let exit = _mm256_blend_ps::<{ UP[$a] }>(_mm256_set1_ps(lx), _mm256_set1_ps(ux));
            tin = _mm256_max_ps(tin, enter);
            tout = _mm256_min_ps(tout, exit);
        }};
    }
    axis!(0);
    axis!(1);
    axis!(2);
    let open = _mm256_cmp_ps::<_CMP_LT_OQ>(tin, tout);
    let ends = _mm256_cmp_ps::<_CMP_LE_OQ>(tout, _mm256_set1_ps(1.0));
    _mm256_movemask_ps(_mm256_and_ps(open, ends)) as u8
}

impl Sweep for ProjSweep<'_> {
    fn classify_voxels(&mut self, key: Key, hint: u8, out: &mut [Verdict; 8]) {
        self.voxels(key, hint, out);
    }

    fn classify(&mut self, key: Key, depth: u8, hint: u8) -> Verdict {
        if depth == TREE_DEPTH {
            return self.voxel(key, hint);
        }
        let holds_origin = self
            .setup
            .origin_key
            .is_some_and(|k| k.at_depth(depth) == key);
        let Some(b) = self.view(key, depth) else {
            // The sensor's voxel is free whatever its box looks like from the
            // sensor (it may lie almost wholly behind the camera plane).
            return if holds_origin {
                Verdict::Split(hint)
            } else {
                Verdict::Skip
            };
        };
        let (mn, mx, sp) = self.query(&b);
        if b.zmin > mx && !holds_origin {
            return Verdict::Skip;
        }
        let in_front = b.zmax < mn;
        if in_front && b.inside && (self.res as f32) >= DENSITY * sp * b.zmax {
            return Verdict::Miss;
        }
        if depth + 1 == TREE_DEPTH {
            self.last = Some((key, b));
        }
        Verdict::Split(if in_front { hint | NO_ENDPOINT } else { hint })
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::super::{Occupancy, OctreeConfig, RaycastIntegrator};
    use super::*;
    use crate::depth::{DepthImage, metres_to_units};
    use crate::math::{Pose, look_at};
    use std::vec;
    use std::vec::Vec;

    /// The branch-free AVX2 child test against the walk, on random rays
    /// through random nodes, many of them through the nodes' mid-planes,
    /// edges and corners exactly, ending inside the node or starting in it,
    /// or parallel to a face.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_child_test_frees_the_children_the_walk_frees() {
        if !crate::wide::available() {
            return;
        }
        let mut rng = crate::rng::Prng::new(17);
        let mut compared = 0u32;
        let mut freed = [0u32; 9];
        for case in 0..400_000u32 {
            // Coordinates on a coarse lattice half the time, so that rays
            // meet planes, edges and corners exactly.
            let q = |rng: &mut crate::rng::Prng, lo: f32, hi: f32| {
                let v = rng.uniform(lo, hi);
                if case % 2 == 0 {
                    libm::roundf(v * 8.0) / 8.0
                } else {
                    v
                }
            };
            let size = if case % 2 == 0 {
                1.0
            } else {
                rng.uniform(0.001, 2.0)
            };
            let lo = [
                q(&mut rng, -2.0, 2.0),
                q(&mut rng, -2.0, 2.0),
                q(&mut rng, -2.0, 2.0),
            ];
            // Mostly rays aimed through a point of the node, ending before,
            // in or beyond it; some anywhere.
            let mut end = if case % 5 == 4 {
                [
                    q(&mut rng, -3.0, 3.0),
                    q(&mut rng, -3.0, 3.0),
                    q(&mut rng, -3.0, 3.0),
                ]
            } else {
                let k = if case % 3 == 0 {
                    1.0
                } else {
                    rng.uniform(0.5, 3.0)
                };
                [0, 1, 2].map(|a| (lo[a] + q(&mut rng, 0.0, 1.0) * size) * k)
            };
            if case % 7 == 0 {
                end[(case / 7 % 3) as usize] = 0.0;
            }
            let inv = end.map(|c| 1.0 / if c == 0.0 { 1e-30 } else { c });
            let half = 0.5 * size;
            let mut t = SlabTimes::default();
            let (mut tin, mut tout) = (0.0f32, f32::MAX);
            for a in 0..3 {
                t.lo[a] = lo[a] * inv[a];
                t.hi[a] = (lo[a] + size) * inv[a];
                t.mid[a] = (lo[a] + half) * inv[a];
                tin = tin.max(t.lo[a].min(t.hi[a]));
                tout = tout.min(t.lo[a].max(t.hi[a]));
            }
            if !(tin < tout) || tin >= 1.0 || !t.is_finite() {
                continue;
            }
            let walk = free_children_by_events(&t, &inv, tin, tout);
            // SAFETY: AVX2 is available (checked above).
            #[allow(unsafe_code)]
            let vector = unsafe { free_children_avx2(&t) };
            assert_eq!(walk, vector, "case {case}: {t:?}, tin {tin}, tout {tout}");
            compared += 1;
            freed[walk.count_ones() as usize] += 1;
        }
        // The cases cover rays freeing none to four children.
        assert!(compared > 200_000, "{compared}");
        assert!(freed[..5].iter().all(|&n| n > 100), "{freed:?}");
    }

    fn trees(res: f64) -> (Octree<Vec<Node>>, Octree<Vec<Node>>) {
        (
            Octree::new(vec![Node::EMPTY; 4_000_000], OctreeConfig::new(res)).unwrap(),
            Octree::new(vec![Node::EMPTY; 4_000_000], OctreeConfig::new(res)).unwrap(),
        )
    }

    /// Voxel-level comparison of two trees over the union of known voxels.
    fn agree(a: &Octree<Vec<Node>>, b: &Octree<Vec<Node>>) -> (u64, u64) {
        let c = super::super::compare::compare(a, b).unwrap();
        (c.agreeing(), c.touched())
    }

    #[test]
    fn plane_seen_head_on_is_free_in_front_and_occupied_on_the_plane() {
        // An ideal 64x48 camera at z = 1 looking straight down at the plane z = 0.
        let k = Intrinsics::ideal(64, 48, 60.0);
        let pose = look_at(
            Vec3::new(0.00131, 0.00217, 1.00037),
            Vec3::new(0.00131, 0.00217, 0.0),
            Vec3::y(),
        );
        let depth = vec![metres_to_units(1.0); k.pixel_count()];
        let img = DepthImage::new(64, 48, &depth).unwrap();
        let frame = DepthFrame::new(img, k, pose).unwrap();
        let res = 0.02;
        let (mut a, mut b) = trees(res);
        let mut words = vec![0u32; ProjectiveIntegrator::<&mut [u32]>::scratch_words(&k)];
        let mut pi = ProjectiveIntegrator::new(&mut words[..]);
        pi.integrate(&mut a, &frame, &ScanOptions::default())
            .unwrap();
        let mut rw = vec![0u64; 1 << 20];
        let mut rc = RaycastIntegrator::new(&mut rw[..]);
        rc.integrate_frame(&mut b, &frame, &ScanOptions::default())
            .unwrap();
        for t in [&a, &b] {
            // On the optical axis: free from the camera down to the plane's voxel.
            for i in 1..49 {
                let p = Vec3::new(0.001, 0.001, 1.0 - 0.02 * i as f32);
                assert_eq!(t.occupancy_at(&p), Occupancy::Free, "z {}", p.z);
            }
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.001, 0.001, 0.001)),
                Occupancy::Occupied
            );
            // Behind the plane: unknown. Outside the field of view: unknown.
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.001, 0.001, -0.03)),
                Occupancy::Unknown
            );
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.9, 0.0, 0.5)),
                Occupancy::Unknown
            );
            // The sensor's own voxel is free (OctoMap adds it to every ray).
            assert_eq!(t.occupancy_at(&pose.translation.vector), Occupancy::Free);
            // The plane is occupied across the view: 64 / 60 = 1.07 m wide at 1 m.
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.4, 0.3, 0.001)),
                Occupancy::Occupied
            );
        }
        let (ok, all) = agree(&a, &b);
        assert!(ok as f64 >= 0.999 * all as f64, "{ok} of {all}");
    }

    #[test]
    fn a_box_hides_the_table_behind_it() {
        // Camera at 1 m looking down at a 0.2 m cube (top at z = 0.2) on z = 0.
        let k = Intrinsics::ideal(80, 60, 70.0);
        let pose = look_at(
            Vec3::new(0.00131, 0.00217, 1.00037),
            Vec3::new(0.00131, 0.00217, 0.0),
            Vec3::y(),
        );
        let mut depth = vec![0u16; k.pixel_count()];
        for v in 0..60 {
            for u in 0..80 {
                let r = k.ray(u as f32, v as f32);
                // Camera looks down: optical z = 1 - world z; lateral |x|,|y| = z·|r|.
                let top = 0.8f32;
                let on_top = (r.x * top).abs() <= 0.1 && (r.y * top).abs() <= 0.1;
                let z = if on_top { top } else { 1.0 };
                depth[v * 80 + u] = metres_to_units(z);
            }
        }
        let img = DepthImage::new(80, 60, &depth).unwrap();
        let frame = DepthFrame::new(img, k, pose).unwrap();
        let (mut a, mut b) = trees(0.01);
        let mut words = vec![0u32; ProjectiveIntegrator::<&mut [u32]>::scratch_words(&k)];
        ProjectiveIntegrator::new(&mut words[..])
            .integrate(&mut a, &frame, &ScanOptions::default())
            .unwrap();
        let mut rw = vec![0u64; 1 << 20];
        RaycastIntegrator::new(&mut rw[..])
            .integrate_frame(&mut b, &frame, &ScanOptions::default())
            .unwrap();
        for t in [&a, &b] {
            // Above the cube: free. Its top: occupied. Inside and under it: unknown.
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.005, 0.005, 0.5)),
                Occupancy::Free
            );
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.005, 0.005, 0.2005)),
                Occupancy::Occupied
            );
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.005, 0.005, 0.1)),
                Occupancy::Unknown
            );
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.005, 0.005, 0.005)),
                Occupancy::Unknown
            );
            // Beside the cube: free down to the table, which is occupied.
            assert_eq!(t.occupancy_at(&Vec3::new(0.3, 0.005, 0.1)), Occupancy::Free);
            assert_eq!(
                t.occupancy_at(&Vec3::new(0.3, 0.005, 0.005)),
                Occupancy::Occupied
            );
        }
        let (ok, all) = agree(&a, &b);
        assert!(ok as f64 >= 0.999 * all as f64, "{ok} of {all}");
    }

    #[test]
    fn bad_frames_are_errors_and_empty_frames_change_nothing() {
        let k = Intrinsics::ideal(64, 48, 40.0);
        let depth = vec![0u16; 64 * 48];
        let img = DepthImage::new(64, 48, &depth).unwrap();
        let frame = DepthFrame {
            image: img,
            intrinsics: k,
            world_from_camera: Pose::identity(),
        };
        let (mut a, _) = trees(0.01);
        let mut words = [0u32; 4];
        let mut pi = ProjectiveIntegrator::new(&mut words[..]);
        assert!(matches!(
            pi.integrate(&mut a, &frame, &ScanOptions::default()),
            Err(IntegrateError::ScratchTooSmall { .. })
        ));
        let mut words = vec![0u32; ProjectiveIntegrator::<&mut [u32]>::scratch_words(&k)];
        let mut pi = ProjectiveIntegrator::new(&mut words[..]);
        // No returns: nothing happens.
        let r = pi
            .integrate(&mut a, &frame, &ScanOptions::default())
            .unwrap();
        assert_eq!((r.free_voxels, r.occupied_voxels), (0, 0));
        assert!(a.is_empty());
        // No returns as free rays up to 0.5 m: free space, nothing occupied.
        let opts = ScanOptions {
            max_range: Some(0.5),
            no_return_as_free: true,
        };
        let r = pi.integrate(&mut a, &frame, &opts).unwrap();
        assert!(r.free_voxels > 0 && r.occupied_voxels == 0);
        assert_eq!(
            a.occupancy_at(&Vec3::new(0.001, 0.001, 0.3)),
            Occupancy::Free
        );
        assert_eq!(
            a.occupancy_at(&Vec3::new(0.001, 0.001, 0.6)),
            Occupancy::Unknown
        );
        // A camera whose size differs from the image's.
        let bad = DepthFrame {
            image: img,
            intrinsics: Intrinsics::ideal(65, 48, 40.0),
            world_from_camera: Pose::identity(),
        };
        assert!(matches!(
            pi.integrate(&mut a, &bad, &ScanOptions::default()),
            Err(IntegrateError::Depth(_))
        ));
        let mut nan = frame;
        nan.world_from_camera.translation.vector.x = f32::NAN;
        assert_eq!(
            pi.integrate(&mut a, &nan, &ScanOptions::default()),
            Err(IntegrateError::BadPose)
        );
    }
}
