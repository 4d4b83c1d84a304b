//! Scene files: the committed sample loads and renders; malformed files and
//! meshes are rejected with messages that name the file and line or element.

use std::path::{Path, PathBuf};

use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{CarmineConfig, render};
use gazegrasp_sim::scene::object_label;
use gazegrasp_sim::scene_file::{SceneFileErrorKind, load_scene_file};

fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sample.toml")
}

/// A fresh directory for one test's files.
fn scratch(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("scene-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sample_scene_loads_and_every_object_is_seen() {
    let s = load_scene_file(&sample()).unwrap();
    assert_eq!(s.name, "sample");
    let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["wedge", "pyramid", "coke"]);
    // The wedge is 120 × 40 × 25 mm after scaling, resting on the table.
    let b = s.objects[0].world_aabb();
    assert!(b.min.z.abs() < 1e-6 && (b.max.z - 0.025).abs() < 1e-5);
    // Pyramid mass from density × volume (60² × 50 / 3 mm³ at 700 kg/m³).
    let want = 700.0 * 0.06 * 0.06 * 0.05 / 3.0;
    assert!((s.objects[1].mass_kg - want).abs() / want < 1e-3);
    let f = render(
        &s,
        &CarmineConfig::vga(),
        ViewSet::standard().head(),
        1,
        0,
        true,
    )
    .unwrap();
    let labels = f.labels.unwrap();
    for i in 0..3 {
        let n = labels.iter().filter(|&&l| l == object_label(i)).count();
        assert!(n > 200, "object {i} seen in only {n} pixels");
    }
}

#[test]
fn malformed_scene_files_are_rejected_with_the_right_message() {
    let d = scratch("bad");
    std::fs::write(
        d.join("ok.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    std::fs::write(d.join("broken.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n").unwrap();
    let cases: [(&str, &str, SceneFileErrorKind, &[&str]); 5] = [
        (
            "syntax.toml",
            "[[object]]\nmesh = \"ok.obj\"\nscale = [1, 2 3]\nmass = 1.0\n",
            SceneFileErrorKind::Syntax,
            &["syntax.toml:3:"],
        ),
        (
            "missing.toml",
            "[[object]]\nmesh = \"nope.stl\"\n",
            SceneFileErrorKind::Mesh,
            &[
                "missing.toml: object[0].mesh:",
                "nope.stl",
                "cannot read mesh",
            ],
        ),
        (
            "broken.toml",
            "[[object]]\nmesh = \"ok.obj\"\nscale = 0.1\n[[object]]\nmesh = \"broken.obj\"\n",
            SceneFileErrorKind::Mesh,
            &[
                "object[1].mesh",
                "broken.obj:4:",
                "face index `x` is not an integer",
            ],
        ),
        (
            "scale.toml",
            "[[object]]\nmesh = \"ok.obj\"\nscale = 0.0\n",
            SceneFileErrorKind::Invalid,
            &["scale.toml: object[0].scale: must be positive and finite"],
        ),
        (
            "types.toml",
            "[[object]]\nmesh = \"ok.obj\"\nmass = \"heavy\"\n",
            SceneFileErrorKind::Syntax,
            &["types.toml:3:"],
        ),
    ];
    for (file, text, kind, needles) in cases {
        let p = d.join(file);
        std::fs::write(&p, text).unwrap();
        let e = load_scene_file(&p).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.kind, kind, "{file}: {msg}");
        for n in needles {
            assert!(msg.contains(n), "{file}: `{msg}` lacks `{n}`");
        }
    }
    // A valid file in the same directory loads, so the failures above are the
    // files' fault.
    let p = d.join("good.toml");
    std::fs::write(&p, "[[object]]\nmesh = \"ok.obj\"\nscale = 0.1\n").unwrap();
    let s = load_scene_file(&p).unwrap();
    assert_eq!(s.objects[0].name, "ok");
    let e = load_scene_file(&d.join("absent.toml")).unwrap_err();
    assert_eq!(e.kind, SceneFileErrorKind::Io);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn clutter_scenes_keep_their_objects_apart_under_any_trial_jitter() {
    use gazegrasp_sim::scene::PoseJitter;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/clutter");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 6, "{files:?}");
    for f in &files {
        let scene = load_scene_file(f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(scene.objects.len(), 3, "{}", f.display());
        let mut closest = f32::INFINITY;
        for seed in 0..100u64 {
            let mut s = scene.clone();
            s.randomise_poses(seed, 0, PoseJitter::default());
            for (i, a) in s.objects.iter().enumerate() {
                // Inside the segmentation's crop box (±0.25 m about the
                // workspace centre), so every object reaches Γ.
                let b = a.world_aabb();
                assert!(
                    b.min.x > -0.25 && b.max.x < 0.25 && b.min.y > -0.25 && b.max.y < 0.25,
                    "{}: {} leaves the crop box at seed {seed}",
                    f.display(),
                    a.name
                );
                for c in &s.objects[i + 1..] {
                    let d =
                        parry3d::query::distance(a.pose(), &*a.mesh, c.pose(), &*c.mesh).unwrap();
                    closest = closest.min(d);
                }
            }
        }
        // Apart, with room for nothing to touch at the start, and close
        // enough to be clutter: some draw brings two within a hand's width.
        assert!(
            closest > 0.005,
            "{}: objects {closest} m apart",
            f.display()
        );
        assert!(
            closest < 0.08,
            "{}: never closer than {closest} m",
            f.display()
        );
    }
}
