//! The simulator's Wavefront OBJ parser (`gazegrasp_sim::mesh_io::parse_obj`)
//! on arbitrary text.
//!
//! Oracles: no panic; an accepted mesh has finite vertices and only valid
//! triangle indices; written back as OBJ (exact `f32` text, 1-based faces)
//! it parses to the same vertices and triangles.
#![no_main]

use std::fmt::Write;
use std::path::Path;

use gazegrasp_sim::mesh::Mesh;
use gazegrasp_sim::mesh_io::parse_obj;
use libfuzzer_sys::fuzz_target;

fn check(m: &Mesh) {
    let n = m.vertices.len();
    assert!(
        m.vertices
            .iter()
            .all(|v| v.coords.iter().all(|c| c.is_finite()))
    );
    assert!(
        m.triangles.iter().flatten().all(|&i| (i as usize) < n),
        "bad index"
    );
}

fn write_obj(m: &Mesh) -> String {
    let mut s = String::from("# written by the fuzz target\n");
    for v in &m.vertices {
        // `{:?}` of an f32 is exact.
        let _ = writeln!(s, "v {:?} {:?} {:?}", v.x, v.y, v.z);
    }
    for t in &m.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let file = Path::new("fuzz.obj");
    let Ok(m) = parse_obj(file, text) else {
        return;
    };
    check(&m);
    let again = parse_obj(file, &write_obj(&m)).expect("our own OBJ is refused");
    assert_eq!(again.vertices, m.vertices);
    assert_eq!(again.triangles, m.triangles);
});
