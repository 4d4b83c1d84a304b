//! Demonstration files (`.ggd`, `gazegrasp_core::grasp::demo`) on arbitrary
//! bytes, and learning a grasp model from whatever they accept.
//!
//! The first byte picks the mode: raw file bytes, or a payload that the
//! target frames with the magic, version, length and a correct CRC — without
//! that, nearly every mutation dies at the checksum and the postcard decoder
//! behind it is never reached.
//!
//! Oracles: no panic; an accepted file yields exactly `header.points`
//! points; re-encoding what was read and reading that again is a fixed
//! point (same bytes); a model learned from an accepted file holds only
//! finite numbers (the planner trusts it), its rotations are unit
//! quaternions, its configurations are within the joint limits and its
//! approach direction is a unit vector.
#![no_main]

use gazegrasp_core::grasp::demo::{DEMO_MAGIC, DEMO_VERSION, Demonstration, crc32, encode};
use gazegrasp_core::grasp::model::{GraspModel, LearnConfig};
use gazegrasp_core::math::pose_is_finite;
use gazegrasp_core::surface::SurfacePoint;
use libfuzzer_sys::fuzz_target;

fn framed(payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(payload.len() + 14);
    f.extend_from_slice(&DEMO_MAGIC);
    f.extend_from_slice(&DEMO_VERSION.to_le_bytes());
    f.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    f.extend_from_slice(payload);
    let crc = crc32(&f);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

fn reencode(d: &Demonstration<'_>) -> Vec<u8> {
    let pts: Vec<SurfacePoint> = d.points().collect();
    assert_eq!(
        pts.len() as u32,
        d.header.points,
        "points() disagrees with the header"
    );
    // Worst case per point: 11 f32 and framing; the header is < 256 bytes.
    let mut out = vec![0u8; 512 + 64 * pts.len()];
    let n = encode(&d.header, &pts, &mut out).expect("room for what was read");
    out.truncate(n);
    out
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let bytes = if mode & 1 == 0 {
        rest.to_vec()
    } else {
        framed(rest)
    };
    let Ok(d) = Demonstration::parse(&bytes) else {
        return;
    };
    let e1 = reencode(&d);
    let d1 = Demonstration::parse(&e1).expect("our own encoding is refused");
    assert_eq!(reencode(&d1), e1, "encode(parse(encode(x))) != encode(x)");

    // Small capacities keep each run quick.
    let Ok(m) = GraspModel::<8, 4>::learn(&d, &LearnConfig::default()) else {
        return;
    };
    let unit = |p: &gazegrasp_core::math::Pose| (p.rotation.coords.norm() - 1.0).abs() < 1e-3;
    assert!(
        pose_is_finite(&m.demo_pose) && unit(&m.demo_pose),
        "{:?}",
        m.demo_pose
    );
    assert!(finite(m.approach.as_slice()) && (m.approach.norm() - 1.0).abs() < 1e-3);
    assert!(finite(m.grasp_center.as_slice()), "{:?}", m.grasp_center);
    assert!(m.grasp_config.within_limits() && m.pre_grasp.within_limits());
    assert!(m.config.kernels.iter().all(|q| q.within_limits()));
    for (l, c) in m.contacts.iter().enumerate() {
        assert!(
            c.total_weight.is_finite() && c.total_weight >= 0.0,
            "link {l}"
        );
        for k in &c.kernels {
            assert!(
                pose_is_finite(&k.point_from_link) && unit(&k.point_from_link),
                "link {l}: {k:?}"
            );
            assert!(finite(&[k.k1, k.k2, k.weight]), "link {l}: {k:?}");
        }
    }
});
