//! Cross-checks against files written by OctoMap 1.9.7 itself (see
//! `fixtures/box_80x60/README.md` for how they were made). OctoMap is not
//! needed to run these tests.

use std::path::PathBuf;

use gazegrasp_core::math::Vec3;
use gazegrasp_core::octree::{
    Node, Occupancy, Octree, OctreeConfig, RaycastIntegrator, compare, read_bt, write_bt,
};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/box_80x60")
        .join(name)
}

/// The points and sensor origin of `points.ply` (binary little-endian floats).
fn read_ply() -> (Vec3, Vec<Vec3>) {
    let bytes = std::fs::read(fixture("points.ply")).unwrap();
    let end = b"end_header\n";
    let pos = bytes.windows(end.len()).position(|w| w == end).unwrap();
    let header = std::str::from_utf8(&bytes[..pos]).unwrap();
    let mut origin = None;
    let mut n = 0usize;
    for line in header.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() == 5 && t[0] == "comment" && t[1] == "sensor_origin" {
            origin = Some(Vec3::new(
                t[2].parse().unwrap(),
                t[3].parse().unwrap(),
                t[4].parse().unwrap(),
            ));
        }
        if t.len() == 3 && t[0] == "element" && t[1] == "vertex" {
            n = t[2].parse().unwrap();
        }
    }
    let data = &bytes[pos + end.len()..];
    assert_eq!(data.len(), 12 * n);
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let pts = data
        .chunks_exact(12)
        .map(|c| Vec3::new(f(&c[0..4]), f(&c[4..8]), f(&c[8..12])))
        .collect();
    (origin.unwrap(), pts)
}

fn tree(res: f64) -> Octree<Vec<Node>> {
    Octree::new(vec![Node::EMPTY; 1 << 20], OctreeConfig::new(res)).unwrap()
}

fn bt_bytes(t: &Octree<Vec<Node>>) -> Vec<u8> {
    let mut out = Vec::new();
    write_bt(t, |b: &[u8]| {
        out.extend_from_slice(b);
        Ok::<(), ()>(())
    })
    .unwrap();
    out
}

/// The leaf summary OctoMap printed for its reading of the file: node count,
/// leaf count, FNV-1a 64 of the sorted lines `x y z depth occ` (OctoMap's
/// centred node keys), counts per depth, a few sample lines.
struct Summary {
    size: usize,
    leaves: usize,
    hash: u64,
    per_depth: Vec<(u8, usize, usize)>,
    samples: Vec<String>,
}

fn read_summary(name: &str) -> Summary {
    let text = std::fs::read_to_string(fixture(name)).unwrap();
    let mut s = Summary {
        size: 0,
        leaves: 0,
        hash: 0,
        per_depth: Vec::new(),
        samples: Vec::new(),
    };
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first().copied() {
            Some("size") => s.size = t[1].parse().unwrap(),
            Some("leaves") => s.leaves = t[1].parse().unwrap(),
            Some("fnv1a64") => s.hash = u64::from_str_radix(t[1], 16).unwrap(),
            Some("depth") => s.per_depth.push((
                t[1].parse().unwrap(),
                t[3].parse().unwrap(),
                t[5].parse().unwrap(),
            )),
            Some("sample") => s.samples.push(line["sample ".len()..].to_string() + "\n"),
            _ => {}
        }
    }
    s
}

fn summarise(t: &Octree<Vec<Node>>) -> (Vec<String>, u64, Vec<(u8, usize, usize)>) {
    let occ = t.log_odds_model().occupied;
    let mut lines = Vec::new();
    let mut cnt = [[0usize; 2]; 17];
    for l in t.leaves() {
        let k = l.key.octomap_at_depth(l.depth);
        let o = usize::from(l.log_odds >= occ);
        cnt[l.depth as usize][o] += 1;
        lines.push(format!(
            "{:05} {:05} {:05} {:02} {}\n",
            k.0[0], k.0[1], k.0[2], l.depth, o
        ));
    }
    lines.sort();
    let mut h: u64 = 1469598103934665603;
    for l in &lines {
        for &c in l.as_bytes() {
            h ^= u64::from(c);
            h = h.wrapping_mul(1099511628211);
        }
    }
    let per_depth = (0..17u8)
        .filter(|&d| cnt[d as usize] != [0, 0])
        .map(|d| (d, cnt[d as usize][0], cnt[d as usize][1]))
        .collect();
    (lines, h, per_depth)
}

fn check_import(bt: &str, leaves: &str) -> Octree<Vec<Node>> {
    let bytes = std::fs::read(fixture(bt)).unwrap();
    let want = read_summary(leaves);
    let mut t = tree(0.1);
    let h = read_bt(&mut t, &bytes).unwrap();
    assert_eq!(h.resolution, 0.01);
    assert_eq!(t.resolution(), 0.01);
    assert_eq!(t.num_nodes(), want.size);
    let (lines, hash, per_depth) = summarise(&t);
    assert_eq!(lines.len(), want.leaves);
    assert_eq!(per_depth, want.per_depth);
    for s in &want.samples {
        assert!(lines.binary_search(s).is_ok(), "sample leaf {s:?} missing");
    }
    assert_eq!(hash, want.hash, "leaf set differs from OctoMap's reading");
    // Leaves carry OctoMap's reader values: the clamping bounds.
    let m = *t.log_odds_model();
    assert!(
        t.leaves()
            .all(|l| l.log_odds == m.min || l.log_odds == m.max)
    );
    // Writing the imported map gives OctoMap's file back, byte for byte.
    assert_eq!(bt_bytes(&t), bytes);
    t
}

#[test]
fn importer_reads_octomaps_file_to_the_same_leaves() {
    check_import("octomap_1cm.bt", "octomap_1cm.leaves.txt");
    check_import(
        "octomap_1cm_maxrange0.8.bt",
        "octomap_1cm_maxrange0.8.leaves.txt",
    );
}

fn check_raycast(max_range: Option<f64>, bt: &str) {
    let (origin, pts) = read_ply();
    assert_eq!(pts.len(), 80 * 60);
    let mut ours = tree(0.01);
    let mut words = vec![0u64; 1 << 20];
    let rep = RaycastIntegrator::new(&mut words[..])
        .insert_point_cloud(&mut ours, &origin, &pts, max_range)
        .unwrap();
    assert_eq!(rep.rays, pts.len() as u64);
    let bytes = std::fs::read(fixture(bt)).unwrap();
    let mut theirs = tree(0.01);
    read_bt(&mut theirs, &bytes).unwrap();
    // The same voxels free and the same occupied...
    let c = compare(&ours, &theirs).unwrap();
    assert_eq!(c.agreeing(), c.touched(), "{c:?}");
    assert!(c.both_free > 0 && c.both_occupied > 0);
    assert_eq!(c.both_free, rep.free_voxels);
    assert_eq!(c.both_occupied, rep.occupied_voxels);
    // ...and, written out, the very same file OctoMap wrote.
    assert_eq!(bt_bytes(&ours), bytes);
    // Spot checks: the sensor's voxel is free, the endpoints are occupied.
    assert_eq!(ours.occupancy_at(&origin), Occupancy::Free);
    if max_range.is_none() {
        assert!(
            pts.iter()
                .all(|p| ours.occupancy_at(p) == Occupancy::Occupied)
        );
    }
}

#[test]
fn reference_integrator_marks_the_voxels_octomap_marks() {
    check_raycast(None, "octomap_1cm.bt");
}

#[test]
fn reference_integrator_applies_octomaps_max_range_rule() {
    check_raycast(Some(0.8), "octomap_1cm_maxrange0.8.bt");
}
