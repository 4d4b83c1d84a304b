//! The `scan` and `map` commands end to end, through the built binary:
//! files written, OctoMap's own map reproduced, and clear failures on bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
}

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../core/tests/fixtures/box_80x60")
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Copies the fixture scan (camera.json and depth.png) into `dir`.
fn copy_scan(dir: &Path) {
    for f in ["camera.json", "depth.png"] {
        std::fs::copy(fixture().join(f), dir.join(f)).unwrap();
    }
}

fn assert_fails(o: &Output, needle: &str) {
    assert!(
        !o.status.success(),
        "expected failure, got success: {}",
        stderr(o)
    );
    let e = stderr(o);
    assert!(
        e.contains(needle),
        "stderr {e:?} does not mention {needle:?}"
    );
}

#[test]
fn scan_writes_a_scan_directory() {
    let d = scratch("scan");
    let out = d.join("s");
    let o = run(&["scan", "--out", out.to_str().unwrap(), "--decimate", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("camera.json")).unwrap()).unwrap();
    assert_eq!(cam["width"], 160);
    assert_eq!(cam["height"], 120);
    assert_eq!(cam["depth_unit_m"].as_f64(), Some(1e-4));
    let m = cam["world_from_camera"].as_array().unwrap();
    assert_eq!(m.len(), 16);
    assert_eq!(m[15].as_f64(), Some(1.0));
    // The camera hangs 0.75 m above the table.
    assert!((m[11].as_f64().unwrap() - 0.75).abs() < 1e-6);
    for k in ["fx", "fy", "cx", "cy", "distortion"] {
        assert!(!cam[k].is_null(), "{k}");
    }
    // 16-bit greyscale PNG, 160×120.
    let png = std::fs::read(out.join("depth.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(
        u32::from_be_bytes([png[16], png[17], png[18], png[19]]),
        160
    );
    assert_eq!(
        u32::from_be_bytes([png[20], png[21], png[22], png[23]]),
        120
    );
    assert_eq!(
        (png[24], png[25]),
        (16, 0),
        "bit depth 16, colour type greyscale"
    );
    // One point per pixel (every pixel sees the table or the cube), origin in the header.
    let ply = std::fs::read(out.join("points.ply")).unwrap();
    let end = b"end_header\n";
    let pos = ply.windows(end.len()).position(|w| w == end).unwrap();
    let header = std::str::from_utf8(&ply[..pos]).unwrap();
    assert!(header.contains("format binary_little_endian 1.0"));
    assert!(header.contains("element vertex 19200"));
    assert!(header.contains("comment sensor_origin 0.1 -0.14 0.75"));
    assert_eq!(ply.len() - pos - end.len(), 19200 * 12);
    let _ = std::fs::remove_dir_all(&d);
}

/// Both integrators, through the command line, write the very file OctoMap
/// 1.9.7 wrote for the same scan (fixture), with and without a max range.
#[test]
fn map_reproduces_octomaps_file() {
    let d = scratch("octomap");
    for integrator in ["raycast", "projective"] {
        for (extra, want) in [
            (&[][..], "octomap_1cm.bt"),
            (&["--max-range", "0.8"][..], "octomap_1cm_maxrange0.8.bt"),
        ] {
            let out = d.join(format!("{integrator}.bt"));
            let (f, o_s) = (fixture(), out.to_str().unwrap().to_string());
            let mut args = vec![
                "map",
                f.to_str().unwrap(),
                "--resolution",
                "0.01",
                "--integrator",
                integrator,
                "--out",
                &o_s,
                "--json",
            ];
            args.extend_from_slice(extra);
            let o = run(&args);
            assert!(o.status.success(), "{}", stderr(&o));
            let ours = std::fs::read(&out).unwrap();
            let theirs = std::fs::read(fixture().join(want)).unwrap();
            assert!(
                ours == theirs,
                "{integrator} {extra:?}: .bt differs from OctoMap's {want}"
            );
            // JSON lines: one per scan, then the summary.
            let text = String::from_utf8(o.stdout).unwrap();
            let lines: Vec<serde_json::Value> = text
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect();
            assert_eq!(lines.len(), 2);
            for k in ["scan", "integrate_ms", "nodes", "bytes"] {
                assert!(!lines[0][k].is_null(), "{k}");
            }
            let s = &lines[1]["summary"];
            assert_eq!(s["nodes"], lines[0]["nodes"]);
            assert!(
                s["bytes"].as_u64().unwrap() < 8 * 64 * 1024 * 1024 / 8,
                "bytes in use, not capacity"
            );
            assert_eq!(s["bt_bytes"].as_u64(), Some(theirs.len() as u64));
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn map_integrates_several_scans_in_order() {
    let d = scratch("multi");
    let out = d.join("m.bt");
    let f = fixture();
    let o = run(&[
        "map",
        f.to_str().unwrap(),
        f.to_str().unwrap(),
        "--resolution",
        "0.02",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.lines().count(), 3);
    assert!(
        std::fs::read(&out)
            .unwrap()
            .starts_with(b"# Octomap OcTree binary file\n")
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn map_rejects_missing_and_malformed_input() {
    let d = scratch("bad");
    let out = d.join("out.bt");
    let out_s = out.to_str().unwrap();
    // A directory that does not exist.
    let o = run(&["map", d.join("nope").to_str().unwrap(), "--out", out_s]);
    assert_fails(&o, "does not exist");
    // No camera.json.
    let s = d.join("s1");
    std::fs::create_dir_all(&s).unwrap();
    std::fs::copy(fixture().join("depth.png"), s.join("depth.png")).unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "camera.json",
    );
    // Malformed camera.json.
    std::fs::write(s.join("camera.json"), "{ \"width\": 80, ").unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "malformed",
    );
    // A pose that is not a rigid transform.
    copy_scan(&s);
    let cam = std::fs::read_to_string(s.join("camera.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&cam).unwrap();
    v["world_from_camera"][0] = serde_json::json!(3.0);
    std::fs::write(s.join("camera.json"), v.to_string()).unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "not a rotation",
    );
    // Image size differs from the camera's.
    v = serde_json::from_str(&cam).unwrap();
    v["width"] = serde_json::json!(81);
    std::fs::write(s.join("camera.json"), v.to_string()).unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "camera.json says 81",
    );
    // No depth.png; a file that is not a PNG; a truncated PNG.
    std::fs::write(s.join("camera.json"), &cam).unwrap();
    std::fs::remove_file(s.join("depth.png")).unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "depth.png",
    );
    std::fs::write(s.join("depth.png"), b"this is not a png").unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "not a valid PNG",
    );
    let png = std::fs::read(fixture().join("depth.png")).unwrap();
    std::fs::write(s.join("depth.png"), &png[..png.len() / 2]).unwrap();
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s]),
        "depth.png",
    );
    // A bad max range, a bad resolution.
    copy_scan(&s);
    assert_fails(
        &run(&["map", s.to_str().unwrap(), "--out", out_s, "--max-range=-1"]),
        "max-range",
    );
    assert_fails(
        &run(&[
            "map",
            s.to_str().unwrap(),
            "--out",
            out_s,
            "--resolution",
            "0",
        ]),
        "resolution",
    );
    assert!(!out.exists(), "no map is written on failure");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn map_reports_pool_exhaustion() {
    let d = scratch("pool");
    let out = d.join("out.bt");
    for integrator in ["raycast", "projective"] {
        let o = run(&[
            "map",
            fixture().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--resolution",
            "0.01",
            "--integrator",
            integrator,
            "--pool-mib",
            "0",
        ]);
        assert_fails(&o, "exhausted");
        assert!(
            stderr(&o).contains("voxel updates went in"),
            "{}",
            stderr(&o)
        );
        assert!(!out.exists());
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn scan_rejects_an_unknown_scene() {
    let d = scratch("scene");
    let o = run(&[
        "scan",
        "--out",
        d.join("s").to_str().unwrap(),
        "--scene",
        "teapot",
    ]);
    assert_fails(&o, "unknown scene");
    let _ = std::fs::remove_dir_all(&d);
}
