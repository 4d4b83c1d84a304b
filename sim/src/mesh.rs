//! Triangle meshes built in code: the primitives the built-in objects are made of.
//!
//! A [`Mesh`] is a plain vertex and index list (metres, object frame). Objects are
//! unions of closed parts — surfaces of revolution ([`lathe`]), swept tubes
//! ([`tube`]), hexahedra ([`hexahedron`], [`cuboid`]) and extruded bands
//! ([`extrude_band`]) — that may overlap: a ray cast only needs the first surface
//! it meets, so no boolean operations are required. Every part is closed and
//! oriented outward ([`Mesh::append_closed`] flips a part whose signed volume is
//! negative), so the volume and centre of mass of a mesh whose parts do not
//! overlap much follow from the divergence theorem ([`Mesh::volume_and_centroid`]).
//! Thin walls are real two-sided shells: a vessel's profile runs up the outside,
//! over the rim and down the inside ([`vessel_profile`]), so its wall has the
//! thickness of the real object and a camera on one side never sees the other.

use gazegrasp_core::math::{Aabb, Point3, Vec3};
use parry3d::shape::TriMesh;

/// A triangle mesh: vertices and counter-clockwise (outward) index triples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, metres.
    pub vertices: Vec<Point3>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// An empty mesh.
    pub fn new() -> Mesh {
        Mesh::default()
    }

    /// Appends `other`'s triangles (indices shifted).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Appends a closed part, first flipping it if its signed volume is negative
    /// so that every part of the union faces outward.
    pub fn append_closed(&mut self, mut part: Mesh) {
        if part.signed_volume() < 0.0 {
            part.flip();
        }
        self.append(&part);
    }

    /// Reverses the orientation of every triangle.
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Applies `f` to every vertex.
    pub fn map(mut self, f: impl Fn(Point3) -> Point3) -> Mesh {
        for v in &mut self.vertices {
            *v = f(*v);
        }
        self
    }

    /// Translates every vertex by `d`.
    pub fn translated(self, d: Vec3) -> Mesh {
        self.map(|p| p + d)
    }

    /// Scales every vertex component-wise about the origin; a negative product
    /// of factors (a mirror) flips the triangles to keep them outward.
    pub fn scaled(self, s: Vec3) -> Mesh {
        let mirror = s.x * s.y * s.z < 0.0;
        let mut m = self.map(|p| Point3::new(p.x * s.x, p.y * s.y, p.z * s.z));
        if mirror {
            m.flip();
        }
        m
    }

    /// The axis-aligned bounding box of the vertices ([`Aabb::EMPTY`] when empty).
    pub fn aabb(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for v in &self.vertices {
            b.extend(&v.coords);
        }
        b
    }

    /// The signed volume enclosed (positive for an outward-oriented closed mesh).
    pub fn signed_volume(&self) -> f32 {
        self.volume_and_centroid().0
    }

    /// Signed volume and centroid of the enclosed solid, by summing the signed
    /// tetrahedra spanned by the origin and each triangle (in `f64`). Overlapping
    /// parts count twice; open meshes give meaningless values. The centroid is
    /// the origin when the volume is zero.
    pub fn volume_and_centroid(&self) -> (f32, Point3) {
        let mut vol = 0.0f64;
        let mut c = [0.0f64; 3];
        for t in &self.triangles {
            let [a, b, d] = t.map(|i| {
                let p = self.vertices[i as usize];
                [p.x as f64, p.y as f64, p.z as f64]
            });
            let v = (a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0])
                + a[2] * (b[0] * d[1] - b[1] * d[0]))
                / 6.0;
            vol += v;
            for k in 0..3 {
                c[k] += v * (a[k] + b[k] + d[k]) / 4.0;
            }
        }
        if vol.abs() < 1e-15 {
            return (vol as f32, Point3::origin());
        }
        (
            vol as f32,
            Point3::new(
                (c[0] / vol) as f32,
                (c[1] / vol) as f32,
                (c[2] / vol) as f32,
            ),
        )
    }

    /// Moves the mesh so that its bounding box is centred on the z axis and its
    /// lowest point lies at z = 0: the convention for an object resting on the
    /// table, origin at the centre of its footprint.
    pub fn rest_on_origin(self) -> Mesh {
        let b = self.aabb();
        if b.is_empty() {
            return self;
        }
        let c = b.center();
        self.translated(Vec3::new(-c.x, -c.y, -b.min.z))
    }

    /// Number of edges that break a closed, consistently oriented surface: used
    /// by other than exactly two triangles, or twice in the same direction.
    /// Zero for a closed, oriented union of parts that share no vertices (as
    /// every part built in this module).
    pub fn open_edge_count(&self) -> usize {
        let mut edges: Vec<(u32, u32, bool)> = Vec::with_capacity(self.triangles.len() * 3);
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edges.push((a.min(b), a.max(b), a < b));
            }
        }
        edges.sort_unstable();
        let mut bad = 0;
        let mut i = 0;
        while i < edges.len() {
            let mut j = i;
            while j < edges.len() && (edges[j].0, edges[j].1) == (edges[i].0, edges[i].1) {
                j += 1;
            }
            if j - i != 2 || edges[i].2 == edges[i + 1].2 {
                bad += 1;
            }
            i = j;
        }
        bad
    }

    /// Builds parry's BVH-accelerated [`TriMesh`] for ray casting.
    pub fn to_trimesh(&self) -> Result<TriMesh, MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if self
            .vertices
            .iter()
            .any(|v| !gazegrasp_core::math::is_finite3(&v.coords))
        {
            return Err(MeshError::NonFinite);
        }
        let n = self.vertices.len() as u32;
        if self.triangles.iter().flatten().any(|&i| i >= n) {
            return Err(MeshError::BadIndex);
        }
        TriMesh::new(self.vertices.clone(), self.triangles.clone()).map_err(|_| MeshError::Empty)
    }
}

/// Why a mesh cannot be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshError {
    /// No triangles.
    Empty,
    /// A vertex has a NaN or infinite coordinate.
    NonFinite,
    /// A triangle refers to a vertex that does not exist.
    BadIndex,
}

impl core::fmt::Display for MeshError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            MeshError::Empty => "mesh has no triangles",
            MeshError::NonFinite => "mesh has a non-finite vertex coordinate",
            MeshError::BadIndex => "mesh triangle refers to a missing vertex",
        })
    }
}

impl std::error::Error for MeshError {}

/// Millimetres to metres, for readable object definitions.
pub const MM: f32 = 1.0e-3;

/// A surface of revolution about the z axis. `profile` is a polyline of
/// `(r, z)` points (r ≥ 0); points with r = 0 become single pole vertices. The
/// profile should start and end on the axis so the surface is closed. `map`
/// turns `(φ, r, z)` into a vertex, which lets callers deform the solid (an
/// elliptical body, a jug's spout); [`revolve`] is the undeformed case.
pub fn lathe(profile: &[[f32; 2]], segments: usize, map: impl Fn(f32, f32, f32) -> Point3) -> Mesh {
    let segments = segments.max(3);
    let mut m = Mesh::new();
    // Ring start index per profile point and whether it is a pole.
    let mut rings: Vec<(u32, bool)> = Vec::with_capacity(profile.len());
    for &[r, z] in profile {
        let start = m.vertices.len() as u32;
        if r <= 0.0 {
            m.vertices.push(map(0.0, 0.0, z));
            rings.push((start, true));
        } else {
            for j in 0..segments {
                let phi = j as f32 * core::f32::consts::TAU / segments as f32;
                m.vertices.push(map(phi, r, z));
            }
            rings.push((start, false));
        }
    }
    let idx = |ring: (u32, bool), j: usize| -> u32 {
        if ring.1 {
            ring.0
        } else {
            ring.0 + (j % segments) as u32
        }
    };
    for w in rings.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.1 && b.1 {
            continue;
        }
        for j in 0..segments {
            let (a0, a1, b0, b1) = (idx(a, j), idx(a, j + 1), idx(b, j), idx(b, j + 1));
            if !a.1 {
                m.triangles.push([a0, a1, b1]);
            }
            if !b.1 {
                m.triangles.push([a0, b1, b0]);
            }
        }
    }
    let mut out = Mesh::new();
    out.append_closed(m);
    out
}

/// [`lathe`] without deformation.
pub fn revolve(profile: &[[f32; 2]], segments: usize) -> Mesh {
    lathe(profile, segments, |phi, r, z| {
        Point3::new(r * phi.cos(), r * phi.sin(), z)
    })
}

/// The closed `(r, z)` profile of a thin-walled open vessel (cup, glass, bowl,
/// bucket): from the axis at z = 0 along `outer` (bottom to rim), across the rim,
/// down the inner wall — `outer` offset inward by `wall` along its normals —
/// to the inner floor at z = `base`, and back to the axis. Wall thickness is
/// measured normal to the wall.
pub fn vessel_profile(outer: &[[f32; 2]], wall: f32, base: f32) -> Vec<[f32; 2]> {
    let n = outer.len();
    let mut inner: Vec<[f32; 2]> = Vec::with_capacity(n);
    for i in 0..n {
        // Inward normal of the polyline at vertex i (average of segment normals).
        let seg_normal = |a: [f32; 2], b: [f32; 2]| {
            let (dr, dz) = (b[0] - a[0], b[1] - a[1]);
            let l = (dr * dr + dz * dz).sqrt().max(1e-9);
            // Going up the outside, inward is to the left of (dr, dz): (-dz, dr).
            [-dz / l, dr / l]
        };
        let nrm = if i == 0 {
            seg_normal(outer[0], outer[1])
        } else if i == n - 1 {
            seg_normal(outer[n - 2], outer[n - 1])
        } else {
            let a = seg_normal(outer[i - 1], outer[i]);
            let b = seg_normal(outer[i], outer[i + 1]);
            let s = [a[0] + b[0], a[1] + b[1]];
            let l = (s[0] * s[0] + s[1] * s[1]).sqrt().max(1e-9);
            // Miter length so that both adjacent walls keep thickness `wall`.
            let cos_half = (s[0] * a[0] + s[1] * a[1]) / l;
            let k = 1.0 / cos_half.max(0.5);
            [s[0] / l * k, s[1] / l * k]
        };
        let mut p = [outer[i][0] + wall * nrm[0], outer[i][1] + wall * nrm[1]];
        if i == n - 1 {
            // The rim is flat: the inner wall's top is level with the outer's.
            p[1] = outer[i][1];
        }
        inner.push(p);
    }
    // Keep the inner wall above the floor, cutting it where it crosses z = base.
    let mut kept: Vec<[f32; 2]> = Vec::new();
    for i in (0..n).rev() {
        let p = inner[i];
        if p[1] >= base {
            kept.push(p);
        } else {
            if let Some(&q) = kept.last() {
                let t = (q[1] - base) / (q[1] - p[1]);
                kept.push([q[0] + t * (p[0] - q[0]), base]);
            }
            break;
        }
    }
    let mut prof = vec![[0.0, 0.0]];
    prof.extend_from_slice(outer);
    prof.extend_from_slice(&kept);
    if kept.last().is_some_and(|p| p[1] > base) {
        let p = kept[kept.len() - 1];
        prof.push([p[0], base]);
    }
    prof.push([0.0, base]);
    prof
}

/// A closed hexahedron from its eight corners: bottom face `c[0..4]` and top
/// face `c[4..8]`, each counter-clockwise seen from above, `c[i + 4]` above
/// `c[i]`. Faces may be non-planar (split into two triangles each).
pub fn hexahedron(c: [Vec3; 8]) -> Mesh {
    let mut m = Mesh::new();
    m.vertices = c.iter().map(|v| Point3::from(*v)).collect();
    let quads = [
        [0, 3, 2, 1], // bottom, facing down
        [4, 5, 6, 7], // top
        [0, 1, 5, 4],
        [1, 2, 6, 5],
        [2, 3, 7, 6],
        [3, 0, 4, 7],
    ];
    for q in quads {
        m.triangles.push([q[0], q[1], q[2]]);
        m.triangles.push([q[0], q[2], q[3]]);
    }
    let mut out = Mesh::new();
    out.append_closed(m);
    out
}

/// An axis-aligned box between two corners.
pub fn cuboid(min: Vec3, max: Vec3) -> Mesh {
    let (a, b) = (min.inf(&max), min.sup(&max));
    hexahedron([
        Vec3::new(a.x, a.y, a.z),
        Vec3::new(b.x, a.y, a.z),
        Vec3::new(b.x, b.y, a.z),
        Vec3::new(a.x, b.y, a.z),
        Vec3::new(a.x, a.y, b.z),
        Vec3::new(b.x, a.y, b.z),
        Vec3::new(b.x, b.y, b.z),
        Vec3::new(a.x, b.y, b.z),
    ])
}

/// A thin plate: the box spanned from corner `origin` by edge vectors `u` and
/// `v`, thickened by `thickness` along `u × v` (normalised).
pub fn plate(origin: Vec3, u: Vec3, v: Vec3, thickness: f32) -> Mesh {
    let n = u.cross(&v).normalize() * thickness;
    let o = origin;
    hexahedron([
        o,
        o + u,
        o + u + v,
        o + v,
        o + n,
        o + u + n,
        o + u + v + n,
        o + v + n,
    ])
}

/// A tube of circular cross-section `radius` swept along the polyline `path`
/// (at least two points), with flat end caps. Frames are parallel-transported
/// along the path so the tube does not twist.
pub fn tube(path: &[Vec3], radius: f32, sides: usize) -> Mesh {
    let sides = sides.max(3);
    let mut m = Mesh::new();
    if path.len() < 2 {
        return m;
    }
    let tangent = |i: usize| -> Vec3 {
        let t = if i == 0 {
            path[1] - path[0]
        } else if i == path.len() - 1 {
            path[i] - path[i - 1]
        } else {
            (path[i + 1] - path[i]).normalize() + (path[i] - path[i - 1]).normalize()
        };
        t.normalize()
    };
    let t0 = tangent(0);
    let mut nrm = gazegrasp_core::surface::any_perpendicular(&t0);
    let mut prev_t = t0;
    for (i, p) in path.iter().enumerate() {
        let t = tangent(i);
        // Parallel transport: rotate the normal by the rotation taking prev_t to t.
        let axis = prev_t.cross(&t);
        let s = axis.norm();
        if s > 1e-9 {
            let angle = s.atan2(prev_t.dot(&t));
            let rot = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                angle,
            );
            nrm = rot * nrm;
        }
        nrm = (nrm - t * t.dot(&nrm)).normalize();
        let bin = t.cross(&nrm);
        prev_t = t;
        for j in 0..sides {
            let a = j as f32 * core::f32::consts::TAU / sides as f32;
            let q = p + (nrm * a.cos() + bin * a.sin()) * radius;
            m.vertices.push(Point3::from(q));
        }
    }
    let ring = |i: usize, j: usize| (i * sides + j % sides) as u32;
    for i in 0..path.len() - 1 {
        for j in 0..sides {
            m.triangles
                .push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            m.triangles
                .push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    let c0 = m.vertices.len() as u32;
    m.vertices.push(Point3::from(path[0]));
    let c1 = c0 + 1;
    m.vertices.push(Point3::from(path[path.len() - 1]));
    let last = path.len() - 1;
    for j in 0..sides {
        m.triangles.push([c0, ring(0, j), ring(0, j + 1)]);
        m.triangles.push([c1, ring(last, j + 1), ring(last, j)]);
    }
    let mut out = Mesh::new();
    out.append_closed(m);
    out
}

/// Points of the cubic Bézier curve `p0 → p3` with control points `p1`, `p2`,
/// sampled at `n + 1` evenly spaced parameters.
pub fn bezier(p0: Vec3, p1: Vec3, p2: Vec3, p3: Vec3, n: usize) -> Vec<Vec3> {
    let n = n.max(1);
    (0..=n)
        .map(|i| {
            let t = i as f32 / n as f32;
            let s = 1.0 - t;
            p0 * (s * s * s) + p1 * (3.0 * s * s * t) + p2 * (3.0 * s * t * t) + p3 * (t * t * t)
        })
        .collect()
}

/// A closed prism: the band between two polylines `a` and `b` of equal length
/// in the (y, z) plane (the cross-section, e.g. the outer and inner arcs of a
/// half-pipe), extruded along x from `x0` to `x1`.
pub fn extrude_band(a: &[[f32; 2]], b: &[[f32; 2]], x0: f32, x1: f32) -> Mesh {
    let n = a.len().min(b.len());
    let mut m = Mesh::new();
    if n < 2 {
        return m;
    }
    // Cross-section loop: a forwards, then b backwards.
    let mut lp: Vec<[f32; 2]> = a[..n].to_vec();
    lp.extend(b[..n].iter().rev());
    let k = lp.len() as u32;
    for x in [x0, x1] {
        for p in &lp {
            m.vertices.push(Point3::new(x, p[0], p[1]));
        }
    }
    // Side walls around the loop.
    for i in 0..k {
        let j = (i + 1) % k;
        m.triangles.push([i, j, k + j]);
        m.triangles.push([i, k + j, k + i]);
    }
    // End caps: quads between a[i], a[i+1], b[i+1], b[i].
    let bi = |i: usize| (2 * n - 1 - i) as u32;
    for i in 0..n - 1 {
        let (a0, a1, b0, b1) = (i as u32, i as u32 + 1, bi(i), bi(i + 1));
        m.triangles.push([a0, b1, a1]);
        m.triangles.push([a0, b0, b1]);
        m.triangles.push([k + a0, k + a1, k + b1]);
        m.triangles.push([k + a0, k + b1, k + b0]);
    }
    let mut out = Mesh::new();
    out.append_closed(m);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_volume_centroid_and_closed() {
        let m = cuboid(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.2, 0.1, 0.05));
        let (v, c) = m.volume_and_centroid();
        assert!((v - 0.001).abs() < 1e-7, "{v}");
        assert!((c.coords - Vec3::new(0.1, 0.05, 0.025)).norm() < 1e-6);
        assert_eq!(m.open_edge_count(), 0);
    }

    #[test]
    fn revolved_cylinder_approaches_analytic_volume() {
        let r = 0.05;
        let h = 0.1;
        let m = revolve(&[[0.0, 0.0], [r, 0.0], [r, h], [0.0, h]], 128);
        let (v, c) = m.volume_and_centroid();
        let want = core::f32::consts::PI * r * r * h;
        assert!((v - want).abs() / want < 2e-3, "{v} vs {want}");
        assert!((c.z - h / 2.0).abs() < 1e-5);
        assert_eq!(m.open_edge_count(), 0);
    }

    #[test]
    fn vessel_wall_has_the_requested_thickness() {
        let outer = [[0.03, 0.0], [0.04, 0.1]];
        let prof = vessel_profile(&outer, 0.002, 0.005);
        // The inner rim sits 2 mm (normal) inside the outer rim.
        let slope = (0.01f32).atan2(0.1);
        let rim_inner = prof[3];
        assert!((rim_inner[1] - 0.1).abs() < 1e-6);
        let dr = 0.04 - rim_inner[0];
        assert!((dr * slope.cos() - 0.002).abs() < 2e-4, "dr {dr}");
        // Closed from axis to axis.
        assert_eq!(prof[0], [0.0, 0.0]);
        assert_eq!(*prof.last().unwrap(), [0.0, 0.005]);
        let m = revolve(&prof, 64);
        assert_eq!(m.open_edge_count(), 0);
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn tube_is_closed_with_cylinder_volume() {
        let path = [Vec3::zeros(), Vec3::new(0.0, 0.0, 0.1)];
        let m = tube(&path, 0.01, 64);
        assert_eq!(m.open_edge_count(), 0);
        let want = core::f32::consts::PI * 1e-4 * 0.1;
        assert!((m.signed_volume() - want).abs() / want < 5e-3);
    }

    #[test]
    fn band_extrusion_of_a_square_band() {
        // A 1×1 square cross-section as the band between two edges.
        let a = [[0.0, 0.0], [1.0, 0.0]];
        let b = [[0.0, 1.0], [1.0, 1.0]];
        let m = extrude_band(&a, &b, 0.0, 2.0);
        assert_eq!(m.open_edge_count(), 0);
        assert!((m.signed_volume() - 2.0).abs() < 1e-5);
    }
}
