//! The simulator's STL parser (`gazegrasp_sim::mesh_io::parse_stl`, binary
//! and ASCII) on arbitrary bytes.
//!
//! Oracles: no panic; an accepted mesh has finite vertices, three of its own
//! per triangle, and valid indices; written back as binary STL and as ASCII
//! STL it parses to the same mesh both times.
#![no_main]

use std::fmt::Write;
use std::path::Path;

use gazegrasp_sim::mesh::Mesh;
use gazegrasp_sim::mesh_io::parse_stl;
use libfuzzer_sys::fuzz_target;

fn binary(m: &Mesh) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        b.extend_from_slice(&[0u8; 12]); // normal: unused by the reader
        for &i in t {
            let v = m.vertices[i as usize];
            for c in [v.x, v.y, v.z] {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

fn ascii(m: &Mesh) -> String {
    let mut s = String::from("solid fuzz\n");
    for t in &m.triangles {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for &i in t {
            let v = m.vertices[i as usize];
            let _ = writeln!(s, "      vertex {:?} {:?} {:?}", v.x, v.y, v.z);
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid fuzz\n");
    s
}

fuzz_target!(|data: &[u8]| {
    let file = Path::new("fuzz.stl");
    let Ok(m) = parse_stl(file, data) else {
        return;
    };
    assert!(
        m.vertices
            .iter()
            .all(|v| v.coords.iter().all(|c| c.is_finite()))
    );
    assert_eq!(m.vertices.len(), 3 * m.triangles.len());
    assert!(
        m.triangles
            .iter()
            .flatten()
            .all(|&i| (i as usize) < m.vertices.len())
    );
    for (name, again) in [
        ("binary", parse_stl(file, &binary(&m))),
        ("ascii", parse_stl(file, ascii(&m).as_bytes())),
    ] {
        let again = again.unwrap_or_else(|e| panic!("our own {name} STL is refused: {e}"));
        assert_eq!(again.vertices, m.vertices, "{name}");
        assert_eq!(again.triangles, m.triangles, "{name}");
    }
});
