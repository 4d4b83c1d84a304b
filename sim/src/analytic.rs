//! Built-in analytic scenes, rendered exactly (no noise) by ray casting
//! boxes and a table plane: the fixtures for the occupancy map and its
//! benchmarks, with a ground truth that needs no mesh.
//!
//! `box-on-table`: the table top is the plane z = 0 (world frame, +z up); a
//! 0.2 m cube stands on it centred on the origin; the camera (a Carmine 1.09
//! with its calibrated intrinsics and distortion, 640×480) hangs 0.75 m above
//! the table, offset 0.10 m in x and −0.14 m in y, and looks at the cube's
//! centre, so the top and two side faces are visible. Every pixel sees the
//! plane or the cube; depth is the optical-axis distance of the first hit,
//! rounded to the 100 µm unit of the Carmine's `DEPTH_100_UM` format.

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::depth::metres_to_units;
use gazegrasp_core::math::{Aabb, Pose, Vec3, look_at};

/// An analytic scene: an optional horizontal plane and axis-aligned boxes.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalyticScene {
    /// Height of the infinite horizontal table plane, if any.
    pub plane_z: Option<f32>,
    /// Solid axis-aligned boxes.
    pub boxes: Vec<Aabb>,
}

/// Names of the built-in analytic scenes.
pub const SCENES: &[&str] = &["box-on-table"];

/// Edge of the cube of `box-on-table`, metres.
pub const BOX_EDGE: f32 = 0.2;
/// Height of the camera above the table in `box-on-table`, metres.
pub const CAMERA_HEIGHT: f32 = 0.75;

impl AnalyticScene {
    /// The `box-on-table` scene.
    pub fn box_on_table() -> AnalyticScene {
        let h = 0.5 * BOX_EDGE;
        AnalyticScene {
            plane_z: Some(0.0),
            boxes: vec![Aabb {
                min: Vec3::new(-h, -h, 0.0),
                max: Vec3::new(h, h, BOX_EDGE),
            }],
        }
    }

    /// A built-in scene by name.
    pub fn by_name(name: &str) -> Option<AnalyticScene> {
        match name {
            "box-on-table" => Some(AnalyticScene::box_on_table()),
            _ => None,
        }
    }

    /// The camera of `box-on-table`: intrinsics and `world_from_camera`.
    pub fn box_on_table_view() -> (Intrinsics, Pose) {
        let eye = Vec3::new(0.10, -0.14, CAMERA_HEIGHT);
        let target = Vec3::new(0.0, 0.0, 0.5 * BOX_EDGE);
        (Intrinsics::CARMINE_1_09, look_at(eye, target, Vec3::y()))
    }

    /// Distance along the world ray `o + t·d` (t > 0) to the first surface.
    pub fn first_hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<f64> {
        let mut best = f64::INFINITY;
        if let Some(z) = self.plane_z {
            if d[2] < 0.0 && o[2] > f64::from(z) {
                best = (f64::from(z) - o[2]) / d[2];
            }
        }
        for b in &self.boxes {
            let lo = [f64::from(b.min.x), f64::from(b.min.y), f64::from(b.min.z)];
            let hi = [f64::from(b.max.x), f64::from(b.max.y), f64::from(b.max.z)];
            let mut t0 = 0.0f64;
            let mut t1 = f64::INFINITY;
            let mut hit = true;
            for i in 0..3 {
                if d[i] == 0.0 {
                    if o[i] < lo[i] || o[i] > hi[i] {
                        hit = false;
                    }
                    continue;
                }
                let a = (lo[i] - o[i]) / d[i];
                let c = (hi[i] - o[i]) / d[i];
                t0 = t0.max(a.min(c));
                t1 = t1.min(a.max(c));
            }
            if hit && t0 <= t1 && t0 > 0.0 && t0 < best {
                best = t0;
            }
        }
        best.is_finite().then_some(best)
    }

    /// Renders the exact depth image (100 µm units, 0 = no return) seen by a
    /// camera, row-major into `out` (`width · height` pixels). Rays follow the
    /// lens model: pixel `(u, v)` looks along `k.ray(u, v)`. Returns false and
    /// leaves `out` untouched when its length does not match the camera.
    pub fn render(&self, k: &Intrinsics, world_from_camera: &Pose, out: &mut [u16]) -> bool {
        if out.len() != k.pixel_count() {
            return false;
        }
        let r = world_from_camera.rotation.to_rotation_matrix();
        let m = r.matrix();
        let t = world_from_camera.translation.vector;
        let o = [f64::from(t.x), f64::from(t.y), f64::from(t.z)];
        let w = k.width as usize;
        for (i, px) in out.iter_mut().enumerate() {
            let (u, v) = ((i % w) as f32, (i / w) as f32);
            let ray = k.ray(u, v);
            let rc = [f64::from(ray.x), f64::from(ray.y), f64::from(ray.z)];
            let mut d = [0.0f64; 3];
            for (row, di) in d.iter_mut().enumerate() {
                *di = (0..3).map(|c| f64::from(m[(row, c)]) * rc[c]).sum();
            }
            // The camera-frame ray has z = 1, so the distance parameter along
            // it is the optical-axis depth.
            *px = match self.first_hit(o, d) {
                Some(z) => metres_to_units(z as f32),
                None => 0,
            };
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::depth::units_to_metres;

    #[test]
    fn box_on_table_sees_cube_top_and_table() {
        let s = AnalyticScene::box_on_table();
        let (k, pose) = AnalyticScene::box_on_table_view();
        let mut img = vec![0u16; k.pixel_count()];
        assert!(s.render(&k, &pose, &mut img));
        assert!(
            img.iter().all(|&d| d > 0),
            "every pixel sees the table or the cube"
        );
        // The principal point looks at the cube's centre: its ray enters the top face.
        let c = img[k.cy.round() as usize * k.width as usize + k.cx.round() as usize];
        let eye = pose.translation.vector;
        let top_dist =
            (eye - Vec3::new(0.0, 0.0, 0.1)).norm() * (CAMERA_HEIGHT - 0.2) / (CAMERA_HEIGHT - 0.1);
        assert!(
            (units_to_metres(c) - top_dist).abs() < 0.003,
            "{}",
            units_to_metres(c)
        );
        // Table pixels are farther than the cube's top face.
        let max = *img.iter().max().unwrap();
        let min = *img.iter().min().unwrap();
        assert!(units_to_metres(min) > 0.5 && units_to_metres(max) < 1.3);
        assert!(!s.render(&k, &pose, &mut img[..10]));
    }

    #[test]
    fn rays_hit_the_right_surfaces() {
        let s = AnalyticScene::box_on_table();
        let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-6);
        // Straight down onto the cube top from above.
        assert!(near(s.first_hit([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]), 0.8));
        // Straight down beside the cube: the table.
        assert!(near(s.first_hit([0.5, 0.0, 1.0], [0.0, 0.0, -1.0]), 1.0));
        // Upward: nothing.
        assert_eq!(s.first_hit([0.5, 0.0, 1.0], [0.0, 0.0, 1.0]), None);
        // Horizontal into a side face.
        assert!(near(s.first_hit([-1.0, 0.0, 0.1], [1.0, 0.0, 0.0]), 0.9));
    }
}
