//! Reading user meshes: Wavefront OBJ and STL (ASCII and binary).
//!
//! Small parsers of our own rather than `tobj`/`stl_io`: the simulator needs
//! only positions and triangles, and it must say *where* a file is broken —
//! the OBJ or ASCII STL line, or the binary STL triangle — which those crates'
//! errors do not report. OBJ: `v` lines (x y z, optional w ignored) and `f`
//! lines (polygons fan-triangulated; `i`, `i/t`, `i//n`, `i/t/n` and negative
//! relative indices); every other statement (`vt`, `vn`, `o`, `g`, `s`,
//! `usemtl`, `mtllib`, `l`, comments) is ignored. STL: binary when the size is
//! exactly 84 + 50·n bytes for the count n in its header, ASCII otherwise.

use std::fmt;
use std::path::{Path, PathBuf};

use gazegrasp_core::math::Point3;

use crate::mesh::Mesh;

/// Where in a mesh file a problem is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MeshLocation {
    /// The whole file.
    File,
    /// A 1-based text line.
    Line(usize),
    /// A 0-based triangle of a binary STL.
    Triangle(usize),
}

/// A mesh file that could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeshFileError {
    /// The file.
    pub file: PathBuf,
    /// Where in it.
    pub at: MeshLocation,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for MeshFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.at {
            MeshLocation::File => write!(f, "{}: {}", self.file.display(), self.message),
            MeshLocation::Line(l) => write!(f, "{}:{l}: {}", self.file.display(), self.message),
            MeshLocation::Triangle(t) => {
                write!(f, "{}: triangle {t}: {}", self.file.display(), self.message)
            }
        }
    }
}

impl std::error::Error for MeshFileError {}

fn err(file: &Path, at: MeshLocation, message: impl Into<String>) -> MeshFileError {
    MeshFileError {
        file: file.to_path_buf(),
        at,
        message: message.into(),
    }
}

/// Reads an OBJ or STL file, chosen by extension (`.obj`, `.stl`, any case).
pub fn load_mesh(path: &Path) -> Result<Mesh, MeshFileError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let bytes = std::fs::read(path)
        .map_err(|e| err(path, MeshLocation::File, format!("cannot read mesh: {e}")))?;
    let mesh = match ext.as_deref() {
        Some("obj") => {
            let text = std::str::from_utf8(&bytes)
                .map_err(|_| err(path, MeshLocation::File, "OBJ file is not UTF-8 text"))?;
            parse_obj(path, text)?
        }
        Some("stl") => parse_stl(path, &bytes)?,
        _ => {
            return Err(err(
                path,
                MeshLocation::File,
                "unknown mesh format (expected a .obj or .stl file)",
            ));
        }
    };
    if mesh.triangles.is_empty() {
        return Err(err(path, MeshLocation::File, "mesh has no triangles"));
    }
    Ok(mesh)
}

fn parse_f32(tok: Option<&str>) -> Option<f32> {
    tok.and_then(|t| t.parse::<f32>().ok())
        .filter(|v| v.is_finite())
}

/// Parses OBJ text (see the module docs); `file` names it in errors.
pub fn parse_obj(file: &Path, text: &str) -> Result<Mesh, MeshFileError> {
    let mut m = Mesh::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut toks = line.split_whitespace();
        match toks.next() {
            Some("v") => {
                let xyz = [
                    parse_f32(toks.next()),
                    parse_f32(toks.next()),
                    parse_f32(toks.next()),
                ];
                match xyz {
                    [Some(x), Some(y), Some(z)] => m.vertices.push(Point3::new(x, y, z)),
                    _ => {
                        return Err(err(
                            file,
                            MeshLocation::Line(line_no),
                            format!("vertex needs three finite numbers: `{line}`"),
                        ));
                    }
                }
            }
            Some("f") => {
                let mut idx: Vec<u32> = Vec::new();
                for t in toks {
                    let first = t.split('/').next().unwrap_or("");
                    let n: i64 = first.parse().map_err(|_| {
                        err(
                            file,
                            MeshLocation::Line(line_no),
                            format!("face index `{t}` is not an integer"),
                        )
                    })?;
                    let count = m.vertices.len() as i64;
                    let abs = if n > 0 { n - 1 } else { count + n };
                    if n == 0 || abs < 0 || abs >= count {
                        return Err(err(
                            file,
                            MeshLocation::Line(line_no),
                            format!("face index {n} refers to no vertex ({count} defined so far)"),
                        ));
                    }
                    idx.push(abs as u32);
                }
                if idx.len() < 3 {
                    return Err(err(
                        file,
                        MeshLocation::Line(line_no),
                        format!("face needs at least three vertices: `{line}`"),
                    ));
                }
                for k in 1..idx.len() - 1 {
                    m.triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(m)
}

/// Parses an STL file, binary or ASCII; `file` names it in errors.
pub fn parse_stl(file: &Path, bytes: &[u8]) -> Result<Mesh, MeshFileError> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if n.checked_mul(50).and_then(|b| b.checked_add(84)) == Some(bytes.len()) {
            return parse_stl_binary(file, bytes, n);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        err(
            file,
            MeshLocation::File,
            "not an ASCII STL, and its size does not match a binary STL's triangle count",
        )
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(err(
            file,
            MeshLocation::Line(1),
            "ASCII STL must start with `solid` (and a binary STL's size must be 84 + 50·n bytes)",
        ));
    }
    parse_stl_ascii(file, text)
}

fn parse_stl_binary(file: &Path, bytes: &[u8], n: usize) -> Result<Mesh, MeshFileError> {
    let mut m = Mesh::new();
    for t in 0..n {
        let rec = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        let f = |k: usize| {
            let o = 12 + 4 * k;
            f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]])
        };
        let base = m.vertices.len() as u32;
        for c in 0..3 {
            let p = Point3::new(f(3 * c), f(3 * c + 1), f(3 * c + 2));
            if !gazegrasp_core::math::is_finite3(&p.coords) {
                return Err(err(
                    file,
                    MeshLocation::Triangle(t),
                    "vertex coordinate is not finite",
                ));
            }
            m.vertices.push(p);
        }
        m.triangles.push([base, base + 1, base + 2]);
    }
    Ok(m)
}

fn parse_stl_ascii(file: &Path, text: &str) -> Result<Mesh, MeshFileError> {
    let mut m = Mesh::new();
    let mut in_facet = false;
    let mut corners: Vec<Point3> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        let mut toks = line.split_whitespace();
        let here = MeshLocation::Line(line_no);
        match toks.next() {
            Some("facet") => {
                if in_facet {
                    return Err(err(file, here, "`facet` inside a facet"));
                }
                in_facet = true;
                corners.clear();
            }
            Some("vertex") => {
                if !in_facet {
                    return Err(err(file, here, "`vertex` outside a facet"));
                }
                match [
                    parse_f32(toks.next()),
                    parse_f32(toks.next()),
                    parse_f32(toks.next()),
                ] {
                    [Some(x), Some(y), Some(z)] => corners.push(Point3::new(x, y, z)),
                    _ => {
                        return Err(err(
                            file,
                            here,
                            format!("vertex needs three finite numbers: `{line}`"),
                        ));
                    }
                }
            }
            Some("endfacet") => {
                if !in_facet || corners.len() != 3 {
                    return Err(err(
                        file,
                        here,
                        format!("facet has {} vertices, expected 3", corners.len()),
                    ));
                }
                let base = m.vertices.len() as u32;
                m.vertices.extend_from_slice(&corners);
                m.triangles.push([base, base + 1, base + 2]);
                in_facet = false;
            }
            Some("solid") | Some("outer") | Some("endloop") | Some("endsolid") | None => {}
            Some(other) => {
                return Err(err(
                    file,
                    here,
                    format!("unexpected `{other}` in ASCII STL"),
                ));
            }
        }
    }
    if in_facet {
        return Err(err(file, MeshLocation::File, "file ends inside a facet"));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.obj")
    }

    #[test]
    fn obj_polygons_and_index_forms() {
        let src = "# a unit square as one quad, then a triangle\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nf 1/1 2//1 3/1/1 4\nf -4 -3 -2\n";
        let m = parse_obj(p(), src).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn obj_errors_name_the_line() {
        let e = parse_obj(p(), "v 0 0 0\nv 1 0\n").unwrap_err();
        assert_eq!(e.at, MeshLocation::Line(2));
        assert!(e.to_string().starts_with("t.obj:2: vertex needs three"));
        let e = parse_obj(p(), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap_err();
        assert_eq!(e.at, MeshLocation::Line(4));
        assert!(e.message.contains("refers to no vertex"));
        let e = parse_obj(p(), "v 0 0 0\nf 1 x 1\n").unwrap_err();
        assert!(e.message.contains("not an integer"));
        let e = parse_obj(p(), "v 0 0 0\nv 0 0 nan\n").unwrap_err();
        assert_eq!(e.at, MeshLocation::Line(2));
    }

    #[test]
    fn stl_ascii_and_binary_agree() {
        let ascii = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let a = parse_stl(Path::new("t.stl"), ascii.as_bytes()).unwrap();
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&1u32.to_le_bytes());
        for v in [
            0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ] {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        bin.extend_from_slice(&[0, 0]);
        let b = parse_stl(Path::new("t.stl"), &bin).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.triangles.len(), 1);
    }

    #[test]
    fn stl_errors_name_the_line_or_triangle() {
        let bad = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n";
        let e = parse_stl(Path::new("t.stl"), bad.as_bytes()).unwrap_err();
        assert_eq!(e.at, MeshLocation::Line(7));
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&1u32.to_le_bytes());
        for v in [
            0.0f32,
            0.0,
            1.0,
            f32::NAN,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        ] {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        bin.extend_from_slice(&[0, 0]);
        let e = parse_stl(Path::new("t.stl"), &bin).unwrap_err();
        assert_eq!(e.at, MeshLocation::Triangle(0));
        let e = parse_stl(Path::new("t.stl"), b"garbage").unwrap_err();
        assert_eq!(e.at, MeshLocation::Line(1));
    }
}
