//! One capture of a scene from a view of Ξ: what `gazegrasp scan --scene …
//! --view K --seed S --noise on|off` renders.
//!
//! A scene is named either by a built-in name (one of the 14 objects, see
//! [`crate::objects`]) or by the path of a scene file (`*.toml`, see
//! [`crate::scene_file`]). The frame is rendered by the simulated Carmine
//! (640×480, full noise model unless `noise` is off) from pose `k` of the
//! standard view set [`ViewSet::standard`], with noise seed `seed` and frame
//! number 0. Object poses are the scene's nominal ones (no randomisation).

use std::path::Path;

use gazegrasp_core::views::{ViewError, ViewSet};

use crate::camera::{Carmine, CarmineConfig, RenderError, RenderedFrame};
use crate::objects::BUILTIN_OBJECTS;
use crate::scene::{Scene, builtin_scene};
use crate::scene_file::{SceneFileError, load_scene_file};

/// Why a capture failed.
#[derive(Debug)]
pub enum CaptureError {
    /// Not a built-in name and not a `.toml` file.
    UnknownScene(String),
    /// The scene file is malformed.
    SceneFile(SceneFileError),
    /// The view index is outside Ξ.
    View(ViewError),
    /// The camera could not render.
    Render(RenderError),
}

impl std::fmt::Display for CaptureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CaptureError::UnknownScene(s) => {
                let names: Vec<&str> = BUILTIN_OBJECTS.iter().map(|o| o.name).collect();
                write!(
                    f,
                    "unknown scene {s:?}: give a scene file (*.toml) or one of: {}",
                    names.join(", ")
                )
            }
            CaptureError::SceneFile(e) => write!(f, "{e}"),
            CaptureError::View(e) => write!(f, "{e}"),
            CaptureError::Render(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CaptureError {}

/// Loads a scene by built-in name or scene-file path.
pub fn load_scene(spec: &str) -> Result<Scene, CaptureError> {
    if let Some(s) = builtin_scene(spec) {
        return Ok(s);
    }
    let p = Path::new(spec);
    let is_toml = p
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if is_toml {
        return load_scene_file(p).map_err(CaptureError::SceneFile);
    }
    Err(CaptureError::UnknownScene(spec.to_string()))
}

/// Renders view `view` of Ξ (640×480, noise as asked, seed `seed`, frame 0)
/// with ground-truth labels.
pub fn capture_view(
    scene: &Scene,
    view: usize,
    seed: u64,
    noise: bool,
) -> Result<RenderedFrame, CaptureError> {
    let cfg = if noise {
        CarmineConfig::vga()
    } else {
        CarmineConfig::vga().noise_free()
    };
    capture_view_with(scene, view, seed, &cfg)
}

/// [`capture_view`] with the camera `cfg` (e.g. with projector shadows).
pub fn capture_view_with(
    scene: &Scene,
    view: usize,
    seed: u64,
    cfg: &CarmineConfig,
) -> Result<RenderedFrame, CaptureError> {
    let xi = ViewSet::standard();
    let pose = *xi.get(view).map_err(CaptureError::View)?;
    Carmine::new(*cfg)
        .and_then(|c| c.render(scene, &pose, seed, 0, true))
        .map_err(CaptureError::Render)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_files_and_bad_views() {
        assert!(load_scene("mug1").is_ok());
        assert!(matches!(
            load_scene("teapot"),
            Err(CaptureError::UnknownScene(_))
        ));
        assert!(matches!(
            load_scene("/no/such/scene.toml"),
            Err(CaptureError::SceneFile(_))
        ));
        let s = load_scene("rennie").unwrap();
        assert!(matches!(
            capture_view(&s, 34, 0, false),
            Err(CaptureError::View(ViewError::OutOfRange { index: 34 }))
        ));
        let a = capture_view(&s, 3, 9, true).unwrap();
        let b = capture_view(&s, 3, 9, false).unwrap();
        assert_ne!(a.depth, b.depth);
        assert_eq!(a.world_from_camera, *ViewSet::standard().get(3).unwrap());
    }
}
