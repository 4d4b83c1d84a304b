//! Scenes: a table plane and objects, each a triangle mesh with a pose, ray-cast
//! through parry3d's BVH-accelerated `TriMesh`.
//!
//! World frame: +z up, the table top is the plane z = [`Table::height`]
//! (0 for the built-in scenes), a finite rectangle centred on the workspace
//! centre's (x, y). Every surface carries a label so the camera can report, per
//! pixel, what it saw: [`LABEL_NONE`], [`LABEL_TABLE`], or
//! [`object_label`]`(i)` for the i-th object. A built-in scene
//! ([`builtin_scene`]) is one of the paper's 14 objects resting at the
//! workspace centre; [`Scene::randomise_poses`] moves objects by a seeded
//! position jitter and yaw for each trial.

use std::sync::Arc;

use gazegrasp_core::math::{Aabb, Point3, Pose, Rot3, Vec3};
use gazegrasp_core::rng::Prng;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;

use crate::mesh::{Mesh, MeshError};
use crate::objects::{BUILTIN_OBJECTS, BuiltinObject, builtin_object};

/// Label of a pixel with no surface (or no return).
pub const LABEL_NONE: u16 = 0;
/// Label of the table surface.
pub const LABEL_TABLE: u16 = 1;

/// Label of the object at index `i` of [`Scene::objects`].
pub const fn object_label(i: usize) -> u16 {
    2 + i as u16
}

/// Index into [`Scene::objects`] of an object label, `None` for the table or
/// no surface.
pub const fn label_object_index(label: u16) -> Option<usize> {
    if label >= 2 {
        Some((label - 2) as usize)
    } else {
        None
    }
}

/// Stream tag under the trial seed for object pose randomisation.
pub const STREAM_POSE: u64 = 0x504f_5345; // "POSE"

/// Draws [`Scene::randomise_poses`] makes for one object before it keeps
/// the object where the scene placed it.
pub const JITTER_DRAWS: usize = 16;

/// The table: a horizontal rectangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Height of the table top, metres (world z).
    pub height: f32,
    /// Centre of the rectangle in (x, y).
    pub centre: [f32; 2],
    /// Size of the rectangle in (x, y), metres.
    pub size: [f32; 2],
}

impl Default for Table {
    /// A 1.2 × 1.0 m table top at z = 0 centred on the origin.
    fn default() -> Table {
        Table {
            height: 0.0,
            centre: [0.0, 0.0],
            size: [1.2, 1.0],
        }
    }
}

/// One rigid object in a scene.
#[derive(Clone)]
pub struct SceneObject {
    /// Name (the built-in's name, or from the scene file).
    pub name: String,
    /// The mesh in the object frame, with its BVH.
    pub mesh: Arc<TriMesh>,
    pose: Pose,
    /// Mass, kg.
    pub mass_kg: f32,
    /// Centre of mass in the object frame.
    pub com: Point3,
    /// Cached world-frame box (refreshed by [`SceneObject::set_pose`]).
    world_box: Aabb,
}

impl core::fmt::Debug for SceneObject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SceneObject")
            .field("name", &self.name)
            .field("triangles", &self.mesh.indices().len())
            .field("pose", &self.pose)
            .field("mass_kg", &self.mass_kg)
            .finish()
    }
}

impl SceneObject {
    /// An object from a mesh in its object frame. The centre of mass is the
    /// mesh's solid centroid when the mesh encloses a volume, else the centre
    /// of its bounding box.
    pub fn from_mesh(
        name: impl Into<String>,
        mesh: &Mesh,
        pose: Pose,
        mass_kg: f32,
    ) -> Result<SceneObject, MeshError> {
        let tri = mesh.to_trimesh()?;
        let (vol, c) = mesh.volume_and_centroid();
        let com = if vol > 1e-12 {
            c
        } else {
            Point3::from(mesh.aabb().center())
        };
        let mut o = SceneObject {
            name: name.into(),
            mesh: Arc::new(tri),
            pose,
            mass_kg,
            com,
            world_box: Aabb::EMPTY,
        };
        o.set_pose(pose);
        Ok(o)
    }

    /// Whether the surfaces of this object and `other` meet (touch or
    /// cross; one wholly inside the other is not detected).
    pub fn meets(&self, other: &SceneObject) -> bool {
        let (a, b) = (self.world_aabb(), other.world_aabb());
        let apart = (0..3).any(|k| a.max[k] < b.min[k] || b.max[k] < a.min[k]);
        if apart {
            return false;
        }
        // A shape pair parry cannot test counts as meeting.
        parry3d::query::intersection_test(&self.pose, &*self.mesh, &other.pose, &*other.mesh)
            .unwrap_or(true)
    }

    /// Where the object is, `world_from_object`.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Moves the object.
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        let b = self.mesh.aabb(&pose);
        self.world_box = Aabb {
            min: b.mins.coords,
            max: b.maxs.coords,
        };
    }

    /// The world-frame axis-aligned bounding box.
    pub fn world_aabb(&self) -> Aabb {
        self.world_box
    }
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction, metres.
    pub t: f32,
    /// Unit surface normal at the hit, world frame, facing the ray's origin.
    pub normal: Vec3,
    /// The surface's label ([`LABEL_TABLE`] or [`object_label`]).
    pub label: u16,
}

/// A table and the objects on it.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// The table, if any.
    pub table: Option<Table>,
    /// The objects; object `i` has label [`object_label`]`(i)`.
    pub objects: Vec<SceneObject>,
}

impl Scene {
    /// An empty scene with the default table.
    pub fn new(name: impl Into<String>) -> Scene {
        Scene {
            name: name.into(),
            table: Some(Table::default()),
            objects: Vec::new(),
        }
    }

    /// Adds an object and returns its label.
    pub fn add(&mut self, obj: SceneObject) -> u16 {
        self.objects.push(obj);
        object_label(self.objects.len() - 1)
    }

    /// Casts a ray from `origin` along the unit vector `dir` up to `max_t`
    /// metres; the nearest hit on the table or any object (both faces of every
    /// triangle count).
    pub fn cast_ray(&self, origin: &Point3, dir: &Vec3, max_t: f32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut limit = max_t;
        if let Some(tab) = &self.table {
            if dir.z.abs() > 1e-9 {
                let t = (tab.height - origin.z) / dir.z;
                if t > 0.0 && t < limit {
                    let p = origin + dir * t;
                    let inside = (p.x - tab.centre[0]).abs() <= tab.size[0] * 0.5
                        && (p.y - tab.centre[1]).abs() <= tab.size[1] * 0.5;
                    if inside {
                        let n = if dir.z < 0.0 { Vec3::z() } else { -Vec3::z() };
                        best = Some(Hit {
                            t,
                            normal: n,
                            label: LABEL_TABLE,
                        });
                        limit = t;
                    }
                }
            }
        }
        let ray = Ray::new(*origin, *dir);
        let inv = Vec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        for (i, o) in self.objects.iter().enumerate() {
            // Cheap slab test against the cached world box before the BVH.
            if !slab_hits(&o.world_box, origin, &inv, limit) {
                continue;
            }
            if let Some(hit) = o.mesh.cast_ray_and_get_normal(&o.pose, &ray, limit, false) {
                if hit.time_of_impact < limit {
                    let mut n = hit.normal;
                    let len = n.norm();
                    n = if len > 1e-12 { n / len } else { -*dir };
                    if n.dot(dir) > 0.0 {
                        n = -n;
                    }
                    limit = hit.time_of_impact;
                    best = Some(Hit {
                        t: hit.time_of_impact,
                        normal: n,
                        label: object_label(i),
                    });
                }
            }
        }
        best
    }

    /// Moves every object by a random position jitter (uniform in a disc of
    /// radius `jitter.radius_m` on the table) and a random yaw (uniform in
    /// `±jitter.yaw_rad`) about the vertical through its origin, drawn from
    /// `Prng::derive(seed, &[STREAM_POSE, trial, i])` for object `i`. The same
    /// seed and trial always give the same poses.
    ///
    /// In a scene of several objects a draw that would make object `i` meet
    /// an object placed before it (one it did not meet as placed) is drawn
    /// again from the same stream, up to [`JITTER_DRAWS`] times. When every
    /// draw meets one, object `i` goes back to its pose as placed, and so
    /// does every object it (or one sent back) then meets, so that no two
    /// objects meet that did not as placed. A scene of one object takes the
    /// first draw.
    pub fn randomise_poses(&mut self, seed: u64, trial: u64, jitter: PoseJitter) {
        let n = self.objects.len();
        let placed: Vec<Pose> = self.objects.iter().map(|o| o.pose).collect();
        // met[a][b], b < a: the two met as placed (and may go on meeting).
        let met: Vec<Vec<bool>> = (0..n)
            .map(|a| {
                (0..a)
                    .map(|b| self.objects[a].meets(&self.objects[b]))
                    .collect()
            })
            .collect();
        let clashes =
            |objs: &[SceneObject], a: usize, b: usize| !met[a][b] && objs[a].meets(&objs[b]);
        for i in 0..n {
            let mut rng = Prng::derive(seed, &[STREAM_POSE, trial, i as u64]);
            let base = placed[i];
            let mut clear = false;
            for _ in 0..JITTER_DRAWS {
                let r = jitter.radius_m.max(0.0) * rng.next_f32().sqrt();
                let a = rng.uniform(0.0, core::f32::consts::TAU);
                let yaw = rng.uniform(-jitter.yaw_rad, jitter.yaw_rad);
                let shift = Vec3::new(r * a.cos(), r * a.sin(), 0.0);
                let rot = Rot3::from_axis_angle(&Vec3::z_axis(), yaw);
                let t = base.translation.vector + shift;
                self.objects[i].set_pose(Pose::from_parts(t.into(), rot * base.rotation));
                if !(0..i).any(|j| clashes(&self.objects, i, j)) {
                    clear = true;
                    break;
                }
            }
            if clear {
                continue;
            }
            // Back to as placed, with whatever that makes meet: each pass
            // sends one more object back, and all of them as placed meet
            // only where they did as placed.
            self.objects[i].set_pose(base);
            while let Some((a, b)) = (0..=i).find_map(|a| {
                (0..a)
                    .find(|&b| clashes(&self.objects, a, b))
                    .map(|b| (a, b))
            }) {
                self.objects[a].set_pose(placed[a]);
                self.objects[b].set_pose(placed[b]);
            }
        }
    }

    /// Mass-weighted centre of mass of all objects, world frame (`None` with no
    /// objects).
    pub fn objects_com(&self) -> Option<Point3> {
        let m: f32 = self.objects.iter().map(|o| o.mass_kg).sum();
        if self.objects.is_empty() || !(m > 0.0) {
            return None;
        }
        let s = self.objects.iter().fold(Vec3::zeros(), |acc, o| {
            acc + (o.pose * o.com).coords * o.mass_kg
        });
        Some(Point3::from(s / m))
    }
}

/// Ray–box slab test: does the ray `origin + t·dir`, `0 ≤ t ≤ limit`, with
/// `inv = 1/dir` component-wise, meet the box?
fn slab_hits(b: &Aabb, origin: &Point3, inv: &Vec3, limit: f32) -> bool {
    let mut t0 = 0.0f32;
    let mut t1 = limit;
    for k in 0..3 {
        let a = (b.min[k] - origin[k]) * inv[k];
        let c = (b.max[k] - origin[k]) * inv[k];
        let (lo, hi) = if a < c { (a, c) } else { (c, a) };
        // NaN (origin on a slab face with a zero direction) keeps the ray in.
        if lo > t0 {
            t0 = lo;
        }
        if hi < t1 {
            t1 = hi;
        }
    }
    t0 <= t1
}

/// Per-trial pose randomisation bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseJitter {
    /// Maximum horizontal displacement, metres.
    pub radius_m: f32,
    /// Maximum yaw either way, radians.
    pub yaw_rad: f32,
}

impl Default for PoseJitter {
    /// ±2 cm position, any yaw.
    fn default() -> PoseJitter {
        PoseJitter {
            radius_m: 0.02,
            yaw_rad: core::f32::consts::PI,
        }
    }
}

/// The scene of one built-in object resting on the default table at the
/// origin (the workspace centre's foot).
pub fn object_scene(obj: &BuiltinObject) -> Scene {
    let mut s = Scene::new(obj.name);
    let mesh = obj.mesh();
    // Built-in meshes are never empty or non-finite (tested), so this holds.
    if let Ok(o) = SceneObject::from_mesh(obj.name, &mesh, Pose::identity(), obj.mass_kg) {
        s.add(o);
    }
    s
}

/// A built-in scene by name: one of the 14 objects (see [`crate::objects`]).
pub fn builtin_scene(name: &str) -> Option<Scene> {
    builtin_object(name).map(object_scene)
}

/// The names of all built-in scenes.
pub fn builtin_scene_names() -> impl Iterator<Item = &'static str> {
    BUILTIN_OBJECTS.iter().map(|o| o.name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_table_then_object_in_front() {
        let s = builtin_scene("rennie").unwrap();
        let down = -Vec3::z();
        // Straight down onto the box top (20 mm) from 1 m.
        let h = s
            .cast_ray(&Point3::new(0.0, 0.0, 1.0), &down, 10.0)
            .unwrap();
        assert_eq!(h.label, object_label(0));
        assert!((h.t - 0.98).abs() < 1e-5);
        assert!((h.normal - Vec3::z()).norm() < 1e-5);
        // Beside it, the table.
        let h = s
            .cast_ray(&Point3::new(0.3, 0.0, 1.0), &down, 10.0)
            .unwrap();
        assert_eq!(h.label, LABEL_TABLE);
        assert!((h.t - 1.0).abs() < 1e-6);
        // Off the table: nothing.
        assert!(
            s.cast_ray(&Point3::new(2.0, 0.0, 1.0), &down, 10.0)
                .is_none()
        );
        // Beyond max range: nothing.
        assert!(
            s.cast_ray(&Point3::new(0.3, 0.0, 1.0), &down, 0.5)
                .is_none()
        );
    }

    #[test]
    fn randomised_poses_are_seeded_and_bounded() {
        let base = builtin_scene("mug1").unwrap();
        let j = PoseJitter::default();
        let mut a = base.clone();
        let mut b = base.clone();
        let mut c = base.clone();
        a.randomise_poses(5, 1, j);
        b.randomise_poses(5, 1, j);
        c.randomise_poses(5, 2, j);
        assert_eq!(a.objects[0].pose(), b.objects[0].pose());
        assert_ne!(a.objects[0].pose(), c.objects[0].pose());
        for s in [&a, &c] {
            let p = *s.objects[0].pose();
            let t = p.translation.vector;
            assert!(t.xy().norm() <= j.radius_m + 1e-6);
            assert_eq!(t.z, 0.0);
            // Still upright: the object's z axis stays vertical.
            assert!((p.rotation * Vec3::z() - Vec3::z()).norm() < 1e-6);
        }
    }

    #[test]
    fn jitter_never_makes_objects_meet_that_did_not_as_placed() {
        // Two 3 cm cubes 5 mm apart: a 2 cm jitter and any yaw would make
        // them meet on most draws.
        let h = Vec3::repeat(0.015);
        let cube = |x: f32| {
            SceneObject::from_mesh(
                "cube",
                &crate::mesh::cuboid(-h, h),
                Pose::translation(x, 0.0, 0.015),
                0.05,
            )
            .unwrap()
        };
        let mut scene = Scene::new("two cubes");
        scene.add(cube(0.0));
        scene.add(cube(0.035));
        assert!(!scene.objects[0].meets(&scene.objects[1]));
        let mut moved = 0;
        for seed in 0..40 {
            let mut s = scene.clone();
            s.randomise_poses(seed, 0, PoseJitter::default());
            assert!(!s.objects[0].meets(&s.objects[1]), "seed {seed}");
            let kept_clear = s.objects[1].pose() != scene.objects[1].pose();
            moved += kept_clear as u32;
            // The first object has nothing before it: its first draw, as
            // in a scene of one, unless the second one sent it back.
            let mut alone = Scene::new("one");
            alone.add(cube(0.0));
            alone.randomise_poses(seed, 0, PoseJitter::default());
            let first = s.objects[0].pose();
            if kept_clear {
                assert_eq!(first, alone.objects[0].pose(), "seed {seed}");
            } else {
                assert!(first == alone.objects[0].pose() || first == scene.objects[0].pose());
            }
        }
        assert!(
            moved > 30,
            "a draw that keeps clear is found: {moved} of 40"
        );
        // Boxes that overlap while the meshes do not: a cube turned 45°
        // about z beside a corner of another, on the diagonal.
        let turned = SceneObject::from_mesh(
            "turned",
            &crate::mesh::cuboid(-h, h),
            Pose::from_parts(
                Vec3::new(0.03, 0.03, 0.015).into(),
                Rot3::from_axis_angle(&Vec3::z_axis(), core::f32::consts::FRAC_PI_4),
            ),
            0.05,
        )
        .unwrap();
        let corner = cube(0.0);
        let (a, b) = (corner.world_aabb(), turned.world_aabb());
        assert!((0..3).all(|k| a.max[k] > b.min[k] && b.max[k] > a.min[k]));
        assert!(!corner.meets(&turned));
        // Meeting is symmetric and seen through a face.
        let mut over = Scene::new("overlap");
        over.add(cube(0.0));
        over.add(cube(0.02));
        assert!(over.objects[0].meets(&over.objects[1]));
        assert!(over.objects[1].meets(&over.objects[0]));
        // Objects that met as placed are left to meet (stacked objects the
        // scene file put there): the jitter does not try to part them.
        let mut s = over.clone();
        s.randomise_poses(3, 0, PoseJitter::default());
        assert_ne!(s.objects[1].pose(), over.objects[1].pose());
    }

    #[test]
    fn labels_round_trip() {
        assert_eq!(label_object_index(object_label(3)), Some(3));
        assert_eq!(label_object_index(LABEL_TABLE), None);
        assert_eq!(label_object_index(LABEL_NONE), None);
    }
}
