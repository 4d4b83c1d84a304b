//! `gazegrasp console` driven through a pipe: a scripted session and the
//! replies it must give. Refused lines answer `error:` and change nothing;
//! `save`/`reset`/`load` bring a trial back where it was.

use std::io::Write;
use std::process::{Command, Stdio};

fn session(script: &str) -> Vec<String> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
        .args([
            "console", "--scene", "rennie", "--seed", "2", "--type", "pinch",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gazegrasp console");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(script.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "console exited with {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

/// The value of `key=` in a status line.
fn field<'a>(line: &'a str, key: &str) -> &'a str {
    line.split(' ')
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

#[test]
fn scripted_console_session() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("console");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let snap = dir.join("a.snap");
    let snap = snap.to_str().unwrap();
    let missing = dir.join("missing.snap");
    let missing = missing.to_str().unwrap();
    let script = format!(
        "help\n\
         status\n\
         jump around\n\
         set alpha 2\n\
         set gamma 1\n\
         step 0\n\
         \u{7f}\u{1b}[A garbage \u{ff}\n\
         status\n\
         set alpha 0.2\n\
         step\n\
         map\n\
         trace on\n\
         step\n\
         trace off\n\
         save {snap}\n\
         step\n\
         status\n\
         load {missing}\n\
         reset 5\n\
         status\n\
         load {snap}\n\
         step\n\
         status\n"
    );
    let lines = session(&script);
    let mut it = lines.iter().map(String::as_str);
    let mut next = || it.next().expect("a reply");

    assert!(next().starts_with("gazegrasp console: scene rennie seed 2"));
    // help: the command list, one per line, ending with load.
    let help: Vec<&str> = (0..12).map(|_| next()).collect();
    assert!(help[0].starts_with("help "));
    for cmd in [
        "status", "step", "run", "views", "map", "set", "reset", "trace", "stop", "save", "load",
    ] {
        assert!(
            help.iter().any(|l| l.starts_with(cmd)),
            "help lists {cmd}: {help:?}"
        );
    }
    let status0 = next();
    assert!(status0.starts_with("phase=Explore views=0 "), "{status0}");
    assert_eq!(field(status0, "alpha"), "0.1");
    assert_eq!(field(status0, "seed"), "2");
    // Five refused lines: each one error line.
    for _ in 0..5 {
        let l = next();
        assert!(l.starts_with("error: "), "{l}");
    }
    // ... and nothing changed.
    assert_eq!(next(), status0);
    assert_eq!(next(), "ok alpha=0.2 beta=0.01 max_views=7");
    // step: the head view integrated and planned on.
    let s1 = next();
    assert!(s1.starts_with("phase="), "{s1}");
    assert_eq!(field(s1, "views"), "1");
    assert_eq!(field(s1, "alpha"), "0.2");
    let map = next();
    assert!(map.starts_with("nodes="), "{map}");
    let nodes: u64 = field(map, "nodes").parse().unwrap();
    let points: u64 = field(map, "cloud_points").parse().unwrap();
    assert!(nodes > 1000 && points > 100, "{map}");
    assert_eq!(next(), "ok trace on");
    // A traced step: JSON trace lines, then the status.
    let mut traced = Vec::new();
    let s2 = loop {
        let l = next();
        match l.strip_prefix("trace ") {
            Some(json) => traced.push(json.to_string()),
            None => break l,
        }
    };
    assert!(!traced.is_empty());
    for t in &traced {
        assert!(
            t.starts_with("{\"seq\":") && t.contains("\"event\":"),
            "{t}"
        );
    }
    assert!(s2.starts_with("phase="));
    assert_eq!(next(), "ok trace off");
    let saved = next();
    assert!(
        saved.starts_with(&format!("ok saved {snap} bytes=")),
        "{saved}"
    );
    let s3 = next();
    let status_after = next();
    assert!(next().starts_with(&format!("error: cannot read {missing}")));
    assert_eq!(next(), "ok reset seed=5");
    let reset = next();
    assert!(reset.starts_with("phase=Explore views=0 "), "{reset}");
    assert_eq!(field(reset, "seed"), "5");
    assert_eq!(field(reset, "alpha"), "0.2", "reset keeps what was set");
    // load brings back seed 2 where it was saved (after the traced step),
    // with the α that was set then.
    let loaded = next();
    assert_eq!(loaded, format!("ok loaded {snap} {s2}"));
    // Stepping on gives what the uninterrupted session gave.
    assert_eq!(next(), s3);
    assert_eq!(next(), status_after);
    assert!(it.next().is_none(), "no further output");
    let _ = std::fs::remove_dir_all(&dir);
}
