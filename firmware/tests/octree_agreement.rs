//! The fast projective integrator against the reference ray caster on the
//! full `box-on-table` scan: at least 99% of the voxels either touches must
//! get the same class (the requirement); in fact they differ on a
//! handful of voxels at ray-grazing ties. Also checks the hand-checkable
//! geometry of the scene in both maps.

use gazegrasp_core::depth::{DepthFrame, DepthImage};
use gazegrasp_core::math::Vec3;
use gazegrasp_core::octree::{
    Node, Occupancy, Octree, OctreeConfig, ProjectiveIntegrator, RaycastIntegrator, ScanOptions,
    compare,
};
use gazegrasp_sim::analytic::AnalyticScene;

fn maps(res: f64, opts: &ScanOptions) -> (Octree<Vec<Node>>, Octree<Vec<Node>>) {
    let scene = AnalyticScene::box_on_table();
    let (k, pose) = AnalyticScene::box_on_table_view();
    let mut depth = vec![0u16; k.pixel_count()];
    assert!(scene.render(&k, &pose, &mut depth));
    let frame =
        DepthFrame::new(DepthImage::new(k.width, k.height, &depth).unwrap(), k, pose).unwrap();
    let mut fast = Octree::new(vec![Node::EMPTY; 4 << 20], OctreeConfig::new(res)).unwrap();
    let mut reference = Octree::new(vec![Node::EMPTY; 4 << 20], OctreeConfig::new(res)).unwrap();
    let words = ProjectiveIntegrator::<Vec<u32>>::scratch_words(&k);
    let rf = ProjectiveIntegrator::new(vec![0u32; words])
        .integrate(&mut fast, &frame, opts)
        .unwrap();
    let rr = RaycastIntegrator::new(vec![0u64; 4 << 20])
        .integrate_frame(&mut reference, &frame, opts)
        .unwrap();
    assert_eq!(rf.rays, rr.rays);
    (fast, reference)
}

fn check(res: f64, opts: ScanOptions) {
    let (fast, reference) = maps(res, &opts);
    let c = compare(&fast, &reference).unwrap();
    println!("{res} m {opts:?}: {c:?}, agreement {:.7}", c.fraction());
    assert!(c.touched() > 100_000);
    assert!(c.fraction() >= 0.99, "{c:?}");
    // What the fast path is expected to achieve here: all but a few voxels.
    assert!(c.touched() - c.agreeing() < 100, "{c:?}");
    assert_eq!(c.free_occupied + c.occupied_free, 0);
    for t in [&fast, &reference] {
        // Above the cube's top: free. Its top face: occupied. Inside it and
        // under the table: unknown. Beside it, between camera and table: free.
        assert_eq!(t.occupancy_at(&Vec3::new(0.0, 0.0, 0.4)), Occupancy::Free);
        assert_eq!(
            t.occupancy_at(&Vec3::new(0.01, -0.02, 0.2 + 0.2 * res as f32)),
            Occupancy::Occupied
        );
        assert_eq!(
            t.occupancy_at(&Vec3::new(0.0, 0.0, 0.1)),
            Occupancy::Unknown
        );
        // Along the ray of a pixel that sees the table beside the cube: free
        // half-way, occupied at the table, unknown beneath it.
        let (k, pose) = AnalyticScene::box_on_table_view();
        let o = pose.translation.vector;
        let d = pose.rotation * k.ray(600.0, 400.0);
        let hit = o + d * (o.z / -d.z);
        assert!(
            hit.x.abs() > 0.12 || hit.y.abs() > 0.12,
            "beside the cube: {hit:?}"
        );
        assert_eq!(t.occupancy_at(&(o + (hit - o) * 0.5)), Occupancy::Free);
        assert_eq!(t.occupancy_at(&(o + (hit - o) * 1.1)), Occupancy::Unknown);
        assert_eq!(
            t.occupancy_at(&(hit + Vec3::new(0.0, 0.0, 0.2 * res as f32))),
            Occupancy::Occupied
        );
        // The camera's own voxel is free (the sensor sits within 1e-7 m of a
        // voxel corner here, with its voxel almost wholly behind the camera).
        assert_eq!(t.occupancy_at(&o), Occupancy::Free);
    }
}

#[test]
fn projective_agrees_with_the_ray_caster_at_2_5_mm() {
    check(0.0025, ScanOptions::default());
}

#[test]
fn projective_agrees_with_the_ray_caster_with_a_max_range() {
    check(
        0.005,
        ScanOptions {
            max_range: Some(0.85),
            no_return_as_free: false,
        },
    );
}
