//! Scene files: TOML that puts user meshes (OBJ or STL) or built-in objects on
//! the table.
//!
//! ```toml
//! name = "my scene"              # optional; default: the file's stem
//!
//! [table]                        # optional; these are the defaults
//! height = 0.0                   # table top, world z (m)
//! centre = [0.0, 0.0]            # (m)
//! size = [1.2, 1.0]              # (m)
//!
//! [[object]]
//! mesh = "meshes/wedge.obj"      # OBJ or STL, relative to this file
//! name = "wedge"                 # optional; default: the mesh's stem
//! scale = 0.001                  # mesh units to metres: a number or [sx, sy, sz]
//! position = [0.05, 0.0]         # on the table (m): [x, y] or [x, y, z]
//! rotation_deg = [0, 0, 30]      # roll, pitch, yaw about world x, y, z (applied in that order)
//! mass = 0.12                    # kg; default: density × the mesh's volume
//! density = 500                  # kg/m³, used only without `mass`
//! rest_on_table = true           # default true: drop so the lowest point touches the table
//!
//! [[object]]
//! builtin = "mug1"               # or one of the 14 built-in objects
//! position = [-0.2, 0.1]
//! ```
//!
//! With `rest_on_table` (the default) the object is scaled and rotated, then
//! lowered so that its lowest point lies on the table top; a `z` in `position`
//! is then not allowed. Without it, `z` is the height of the object frame's
//! origin above the table top. Unknown keys are errors. Every error names the
//! file and the line (TOML syntax), the element (`object[1].scale`) or the
//! mesh file line or triangle.

use std::fmt;
use std::path::{Path, PathBuf};

use gazegrasp_core::math::{Pose, Rot3, Vec3};
use serde::Deserialize;

use crate::mesh::Mesh;
use crate::mesh_io::{MeshFileError, load_mesh};
use crate::objects::{BUILTIN_OBJECTS, builtin_object};
use crate::scene::{Scene, SceneObject, Table};

/// What kind of problem a scene file has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneFileErrorKind {
    /// The file cannot be read.
    Io,
    /// TOML syntax or a value of the wrong type or an unknown key.
    Syntax,
    /// A value is out of range or inconsistent.
    Invalid,
    /// A referenced mesh file cannot be read or parsed.
    Mesh,
}

/// A scene file that cannot be loaded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneFileError {
    /// The scene file.
    pub file: PathBuf,
    /// The kind of problem.
    pub kind: SceneFileErrorKind,
    /// 1-based line in the scene file, when known.
    pub line: Option<usize>,
    /// The element, e.g. `object[0].scale`, when known.
    pub element: Option<String>,
    /// What is wrong (for [`SceneFileErrorKind::Mesh`], the mesh file's error,
    /// which names that file and its line or triangle).
    pub message: String,
}

impl fmt::Display for SceneFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(e) = &self.element {
            write!(f, ": {e}")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SceneFileError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileDoc {
    name: Option<String>,
    table: Option<TableDoc>,
    #[serde(default)]
    object: Vec<ObjectDoc>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TableDoc {
    height: Option<f32>,
    centre: Option<[f32; 2]>,
    size: Option<[f32; 2]>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum ScaleDoc {
    Uniform(f32),
    Axes([f32; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectDoc {
    mesh: Option<String>,
    builtin: Option<String>,
    name: Option<String>,
    scale: Option<ScaleDoc>,
    #[serde(default)]
    position: Vec<f32>,
    rotation_deg: Option<[f32; 3]>,
    mass: Option<f32>,
    density: Option<f32>,
    rest_on_table: Option<bool>,
}

/// Loads a scene file (see the module docs).
pub fn load_scene_file(path: &Path) -> Result<Scene, SceneFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneFileError {
        file: path.to_path_buf(),
        kind: SceneFileErrorKind::Io,
        line: None,
        element: None,
        message: format!("cannot read scene file: {e}"),
    })?;
    parse_scene(path, &text)
}

/// Parses scene-file text; `path` names it in errors and anchors relative mesh
/// paths.
pub fn parse_scene(path: &Path, text: &str) -> Result<Scene, SceneFileError> {
    let doc: FileDoc = toml::from_str(text).map_err(|e| SceneFileError {
        file: path.to_path_buf(),
        kind: SceneFileErrorKind::Syntax,
        line: e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1),
        element: None,
        message: e.message().trim().replace('\n', "; "),
    })?;
    let invalid = |element: String, message: String| SceneFileError {
        file: path.to_path_buf(),
        kind: SceneFileErrorKind::Invalid,
        line: None,
        element: Some(element),
        message,
    };
    let mut table = Table::default();
    if let Some(t) = &doc.table {
        if let Some(h) = t.height {
            table.height = h;
        }
        if let Some(c) = t.centre {
            table.centre = c;
        }
        if let Some(s) = t.size {
            table.size = s;
        }
        let ok = table.height.is_finite()
            && table.centre.iter().all(|v| v.is_finite())
            && table.size.iter().all(|v| v.is_finite() && *v > 0.0);
        if !ok {
            return Err(invalid(
                "table".into(),
                "height and centre must be finite, size positive".into(),
            ));
        }
    }
    let name = doc.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into())
    });
    let mut scene = Scene::new(name);
    scene.table = Some(table);
    if doc.object.is_empty() {
        return Err(invalid(
            "object".into(),
            "the scene has no [[object]] entries".into(),
        ));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    for (i, o) in doc.object.iter().enumerate() {
        let el = |field: &str| format!("object[{i}].{field}");
        // The mesh, in its own units, and its default name and mass.
        let (mesh, default_name, builtin_mass): (Mesh, String, Option<f32>) =
            match (&o.mesh, &o.builtin) {
                (Some(_), Some(_)) => {
                    return Err(invalid(
                        format!("object[{i}]"),
                        "give either `mesh` or `builtin`, not both".into(),
                    ));
                }
                (None, None) => {
                    return Err(invalid(
                        format!("object[{i}]"),
                        "needs a `mesh` file or a `builtin` name".into(),
                    ));
                }
                (Some(m), None) => {
                    let mp = base.join(m);
                    let mesh = load_mesh(&mp).map_err(|e: MeshFileError| SceneFileError {
                        file: path.to_path_buf(),
                        kind: SceneFileErrorKind::Mesh,
                        line: None,
                        element: Some(el("mesh")),
                        message: e.to_string(),
                    })?;
                    let stem = mp
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| format!("object{i}"));
                    (mesh, stem, None)
                }
                (None, Some(b)) => {
                    let Some(obj) = builtin_object(b) else {
                        let names: Vec<&str> = BUILTIN_OBJECTS.iter().map(|o| o.name).collect();
                        return Err(invalid(
                            el("builtin"),
                            format!("unknown built-in `{b}` (one of: {})", names.join(", ")),
                        ));
                    };
                    (obj.mesh(), obj.name.to_string(), Some(obj.mass_kg))
                }
            };
        let scale = match &o.scale {
            None => Vec3::new(1.0, 1.0, 1.0),
            Some(ScaleDoc::Uniform(s)) => Vec3::new(*s, *s, *s),
            Some(ScaleDoc::Axes(a)) => Vec3::new(a[0], a[1], a[2]),
        };
        if !scale.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(invalid(
                el("scale"),
                format!(
                    "must be positive and finite, got [{}, {}, {}]",
                    scale.x, scale.y, scale.z
                ),
            ));
        }
        let rest = o.rest_on_table.unwrap_or(true);
        let pos = &o.position;
        if !(pos.is_empty() || pos.len() == 2 || pos.len() == 3) {
            return Err(invalid(
                el("position"),
                format!("must be [x, y] or [x, y, z], got {} numbers", pos.len()),
            ));
        }
        if !pos.iter().all(|v| v.is_finite()) {
            return Err(invalid(el("position"), "must be finite".into()));
        }
        if rest && pos.len() == 3 {
            return Err(invalid(
                el("position"),
                "a z coordinate needs `rest_on_table = false`".into(),
            ));
        }
        let rpy = o.rotation_deg.unwrap_or([0.0; 3]);
        if !rpy.iter().all(|v| v.is_finite()) {
            return Err(invalid(el("rotation_deg"), "must be finite".into()));
        }
        let rot = Rot3::from_euler_angles(
            rpy[0].to_radians(),
            rpy[1].to_radians(),
            rpy[2].to_radians(),
        );
        let mesh = mesh.scaled(scale);
        if !mesh.aabb().min.iter().all(|v| v.is_finite()) {
            return Err(invalid(el("scale"), "scaled mesh is not finite".into()));
        }
        let (x, y) = (
            pos.first().copied().unwrap_or(0.0),
            pos.get(1).copied().unwrap_or(0.0),
        );
        let z = if rest {
            let lowest = mesh
                .vertices
                .iter()
                .map(|v| (rot * v.coords).z)
                .fold(f32::INFINITY, f32::min);
            table.height - lowest
        } else {
            table.height + pos.get(2).copied().unwrap_or(0.0)
        };
        let pose = Pose::from_parts(Vec3::new(x, y, z).into(), rot);
        let mass = match (o.mass, builtin_mass) {
            (Some(m), _) => {
                if !(m.is_finite() && m > 0.0) {
                    return Err(invalid(el("mass"), format!("must be positive, got {m}")));
                }
                m
            }
            // A built-in keeps its mass, scaled with its volume.
            (None, Some(m)) => m * scale.x * scale.y * scale.z,
            (None, None) => {
                let density = o.density.unwrap_or(500.0);
                if !(density.is_finite() && density > 0.0) {
                    return Err(invalid(
                        el("density"),
                        format!("must be positive, got {density}"),
                    ));
                }
                let vol = mesh.signed_volume().abs();
                if !(vol > 1e-9) {
                    return Err(invalid(
                        el("mass"),
                        "the mesh encloses no volume (open or flat), so give its mass".into(),
                    ));
                }
                density * vol
            }
        };
        let name = o.name.clone().unwrap_or(default_name);
        let obj = SceneObject::from_mesh(name, &mesh, pose, mass)
            .map_err(|e| invalid(el("mesh"), e.to_string()))?;
        scene.add(obj);
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scene, SceneFileError> {
        parse_scene(Path::new("/nowhere/s.toml"), text)
    }

    #[test]
    fn builtin_entries_rest_on_a_raised_table() {
        let s = parse(
            "name = \"two\"\n[table]\nheight = 0.7\n[[object]]\nbuiltin = \"mug1\"\nposition = [0.1, 0.0]\nrotation_deg = [0, 0, 90]\n[[object]]\nbuiltin = \"coke\"\nscale = 2.0\n",
        )
        .unwrap();
        assert_eq!(s.name, "two");
        assert_eq!(s.objects.len(), 2);
        let b = s.objects[0].world_aabb();
        assert!((b.min.z - 0.7).abs() < 1e-5);
        // Yawed 90°: the handle (−x in the object frame) now points to −y.
        assert!(b.max.y - b.min.y > 0.11 && b.max.x - b.min.x < 0.09);
        let coke = s.objects[1].world_aabb();
        assert!((coke.max.z - coke.min.z - 0.2304).abs() < 1e-4);
        assert!((s.objects[1].mass_kg - 0.35 * 8.0).abs() < 1e-4);
    }

    #[test]
    fn errors_name_line_or_element() {
        let e = parse("[[object]]\nbuiltin = \"mug1\"\nscale = \n").unwrap_err();
        assert_eq!(e.kind, SceneFileErrorKind::Syntax);
        assert_eq!(e.line, Some(3));
        let e = parse("[[object]]\nbuiltin = \"mug1\"\ncolour = 3\n").unwrap_err();
        assert_eq!(e.kind, SceneFileErrorKind::Syntax);
        assert!(e.message.contains("colour"), "{e}");
        let e =
            parse("[[object]]\nbuiltin = \"mug1\"\n[[object]]\nbuiltin = \"mug1\"\nscale = -1\n")
                .unwrap_err();
        assert_eq!(e.element.as_deref(), Some("object[1].scale"));
        assert!(e.to_string().contains("object[1].scale: must be positive"));
        let e = parse("[[object]]\nbuiltin = \"teapot\"\n").unwrap_err();
        assert_eq!(e.element.as_deref(), Some("object[0].builtin"));
        let e = parse("[[object]]\nbuiltin = \"mug1\"\nposition = [0, 0, 0.1]\n").unwrap_err();
        assert_eq!(e.element.as_deref(), Some("object[0].position"));
        let e = parse("[[object]]\nmesh = \"missing.obj\"\n").unwrap_err();
        assert_eq!(e.kind, SceneFileErrorKind::Mesh);
        assert!(e.message.contains("missing.obj") && e.message.contains("cannot read"));
        let e = parse("name = \"empty\"\n").unwrap_err();
        assert_eq!(e.kind, SceneFileErrorKind::Invalid);
    }
}
