//! Writes the seed corpora under `fuzz/corpus/<target>/` from the crates' own
//! encoders and the test vectors of their unit tests. Run from `fuzz/`:
//! `cargo run --example make_corpus` (stable is enough). Deterministic: the
//! same files every time.

use std::fs;
use std::path::Path;

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::controller::{Event, FailReason, GraspId, Phase, TraceEvent, ViewRule};
use gazegrasp_core::grasp::demo::{Demonstration, encode};
use gazegrasp_core::hand::HandModel;
use gazegrasp_core::octree::key::Key;
use gazegrasp_core::octree::{Node, Octree, OctreeConfig, write_bt};
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_hal::carmine::calib::{self, Calibration};
use gazegrasp_hal::carmine::encode::{encode_shifts, write_frame_packets};
use gazegrasp_hal::carmine::format::DepthFormat;
use gazegrasp_hal::carmine::packet::HEADER_LEN;
use gazegrasp_hal::carmine::shift::ShiftToDepthParams;
use gazegrasp_hal::dlr::protocol::{HEADER_LEN as DLR_HEADER, PACKET_LEN};

const FORMATS: [(DepthFormat, &str); 4] = [
    (DepthFormat::Uncompressed16, "u16"),
    (DepthFormat::Packed11, "p11"),
    (DepthFormat::Packed12, "p12"),
    (DepthFormat::PsCompressed, "ps"),
];

fn put(target: &str, name: &str, bytes: &[u8]) {
    let dir = Path::new("corpus").join(target);
    fs::create_dir_all(&dir).expect("corpus dir");
    fs::write(dir.join(name), bytes).expect("write seed");
}

/// An 8×6 frame of shifts: a depth ramp with a hole and a flat run, so every
/// PS code (runs, small and 7-bit deltas, absolutes, resets) appears.
fn frame(k: u16) -> Vec<u16> {
    (0..48u16)
        .map(|i| match i {
            10..=13 => 0,
            20..=27 => 700 + k,
            _ => 600 + 9 * i + 40 * k,
        })
        .collect()
}

fn encoded(format: DepthFormat, shifts: &[u16]) -> Vec<u8> {
    let mut b = vec![0u8; format.max_encoded_len(shifts.len())];
    let n = encode_shifts(format, shifts, &mut b).expect("bound");
    b.truncate(n);
    b
}

fn packets(payload: &[u8], first_id: u16, ts: u32, max_payload: usize) -> (Vec<u8>, u16) {
    let mut out = vec![0u8; payload.len() + (payload.len() / max_payload + 2) * HEADER_LEN];
    let w = write_frame_packets(payload, first_id, ts, max_payload, &mut out).expect("room");
    out.truncate(w.len);
    (out, w.next_id)
}

fn main() {
    // Console lines: every command, and the refusals of the unit tests.
    for (i, line) in [
        "help",
        "status",
        "step 12",
        "run",
        "views",
        "map",
        "set alpha 0.2",
        "set beta 0",
        "set max-views 9",
        "reset 77",
        "trace on",
        "stop",
        "save a.snap",
        "load b",
        "set alpha 1e-3\r",
        "step 1000000",
        "reset 18446744073709551615",
        "st\u{e4}tus",
    ]
    .iter()
    .enumerate()
    {
        put("console_parse", &format!("line{i:02}"), line.as_bytes());
    }
    put(
        "console_lines",
        "session",
        b"help\r\nstatus\nstep 3\n\nset alpha 0.5\r\nrun\n",
    );
    put(
        "console_lines",
        "overlong",
        b"set max-views 12345678901234567890\nmap\n",
    );
    put(
        "console_lines",
        "not_text",
        b"st\xc3\xa4tus\n\xff\r\nstop\n",
    );

    // Decoders: [format, cut] + one encoded frame.
    for (sel, (format, name)) in FORMATS.iter().enumerate() {
        let mut seed = vec![sel as u8, 17];
        seed.extend(encoded(*format, &frame(0)));
        put("carmine_decode", name, &seed);
    }
    // The hand-made PS vector of the format unit test.
    put(
        "carmine_decode",
        "ps_vector",
        &[3, 5, 0xF0, 0x32, 0x06, 0x7E, 0x2F, 0x9A, 0xDC, 0xF0, 0x12],
    );

    // Streams: [format|policy, max_packet (LE), read size] + two frames of
    // packets, then the same with a packet cut short in the middle.
    for (sel, (format, name)) in FORMATS.iter().enumerate() {
        let (a, next) = packets(&encoded(*format, &frame(0)), 100, 5000, 24);
        let (b, _) = packets(&encoded(*format, &frame(1)), next, 7000, 24);
        let mut seed = vec![sel as u8];
        seed.extend(200u16.to_le_bytes());
        seed.push(13);
        seed.extend(&a);
        seed.extend(&b);
        put("carmine_stream", name, &seed);
        if sel == 0 {
            let mut cut = seed.clone();
            cut.drain(4 + 40..4 + 50);
            put("carmine_stream", "u16_cut", &cut);
        }
    }

    // Structured targets (arbitrary-derived input): a few small blobs.
    for target in ["carmine_roundtrip", "carmine_frames", "dlr_driver"] {
        put(target, "zeros", &[0u8; 64]);
        put(target, "ramp", &(0..=255u8).collect::<Vec<_>>());
        put(
            target,
            "mixed",
            &(0..200u32)
                .map(|i| (i * 37 + 11) as u8 ^ (i >> 3) as u8)
                .collect::<Vec<_>>(),
        );
    }

    // Calibration files: Golem's unit, and a full one as `write` makes it.
    let golem = "# Carmine 1.09 (Golem's unit)\n[intrinsics]\nwidth = 640\nheight = 480\n\
        fx = 573.831\nfy = 574.803 # comment after a value\ncx = 322.76\ncy = 244.195\n\
        k1 = -0.0648\nk2 = 0.3395\nk3 = -0.7568\np1 = 1.8e-4\np2 = -9.1e-5\n";
    put("carmine_calib", "golem", golem.as_bytes());
    let mut full = String::new();
    calib::write(
        &Calibration {
            intrinsics: Intrinsics::CARMINE_1_09,
            shift_to_depth: ShiftToDepthParams {
                max_cutoff: 40_000,
                ..ShiftToDepthParams::REFERENCE
            },
        },
        &mut full,
    )
    .expect("write");
    put("carmine_calib", "full", full.as_bytes());
    put(
        "carmine_calib",
        "errors",
        b"width 640\nfocal = 3\nfx = abc\n[intrinsics\n",
    );

    // Feedback datagrams: a hand at rest, one moving, one with a NaN.
    let fb = |deg: f32, comm: f32| {
        let mut b = vec![0u8; PACKET_LEN];
        b[0..4].copy_from_slice(&7u32.to_be_bytes());
        let mut p = |idx: usize, v: f32| {
            let o = DLR_HEADER + 4 * idx;
            b[o..o + 4].copy_from_slice(&v.to_be_bytes())
        };
        for i in 0..15 {
            p(i, deg * i as f32);
            p(15 + i, 0.01 * i as f32);
            p(30 + i, 2.0 * deg);
        }
        for f in 0..5 {
            p(45 + f, 1.0);
        }
        p(51, 1.0);
        p(53, comm);
        b
    };
    put("dlr_feedback", "rest", &fb(0.0, 0.0));
    put("dlr_feedback", "moving", &fb(3.5, 0.0));
    put("dlr_feedback", "no_hand", &fb(1.0, 5.0));
    let mut nan = fb(1.0, 0.0);
    nan[DLR_HEADER + 4 * 7..DLR_HEADER + 4 * 8].copy_from_slice(&f32::NAN.to_be_bytes());
    put("dlr_feedback", "nan", &nan);

    // Trace events as the controller writes them.
    for (i, (phase, event)) in [
        (Phase::Explore, Event::Started { seed: 42 }),
        (
            Phase::ContactNbv,
            Event::ViewChosen {
                view: 7,
                rule: ViewRule::Contact,
                utility: 0.25,
            },
        ),
        (
            Phase::Safety,
            Event::GraspFound {
                grasp: GraspId(3),
                score: -1.5,
                contacts: 12,
            },
        ),
        (
            Phase::Failed(FailReason::NoViewsLeft),
            Event::Failed {
                reason: FailReason::NoViewsLeft,
            },
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let ev = TraceEvent {
            seq: i as u32,
            t_us: 1_000_000 * i as u64,
            phase,
            views: i as u8,
            trajectories: 1,
            event,
        };
        let mut buf = [0u8; TraceEvent::MAX_ENCODED];
        let b = ev.encode(&mut buf).expect("fits");
        put("trace_event", &format!("event{i}"), b);
    }

    // .bt files: an empty map, one voxel, and a small block of both classes.
    let bt = |cells: &[(u16, u16, u16, bool)]| {
        let mut t = Octree::new(vec![Node::EMPTY; 4096], OctreeConfig::new(0.05)).expect("tree");
        for &(x, y, z, occ) in cells {
            for _ in 0..4 {
                t.integrate(Key::new(x, y, z), occ).expect("room");
            }
        }
        let mut out = Vec::new();
        write_bt(&t, |b: &[u8]| {
            out.extend_from_slice(b);
            Ok::<(), ()>(())
        })
        .expect("vec");
        out
    };
    put("octree_bt", "empty.bt", &bt(&[]));
    put("octree_bt", "voxel.bt", &bt(&[(32768, 32768, 32768, true)]));
    let block: Vec<(u16, u16, u16, bool)> = (0..4u16)
        .flat_map(|x| (0..4u16).map(move |y| (32760 + x, 32760 + y, 32768, (x + y) % 3 == 0)))
        .collect();
    put("octree_bt", "block.bt", &bt(&block));

    // Demonstrations: the committed pinch demo cut to the points nearest the
    // hand's boxes (enough for a model to be learned), raw and as a payload
    // for the target's framing mode.
    let pinch = std::fs::read("../sim/demos/pinch.ggd").expect("sim/demos/pinch.ggd");
    let d = Demonstration::parse(&pinch).expect("the committed demo parses");
    let boxes = HandModel::dlr_hit_ii().collision_boxes(&d.header.world_from_hand, &d.header.grasp);
    let mut pts: Vec<(f32, SurfacePoint)> = d
        .points()
        .map(|p| {
            let dist = boxes
                .iter()
                .map(|b| b.signed_distance(&p.p))
                .fold(f32::INFINITY, f32::min);
            (dist, p)
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let near: Vec<SurfacePoint> = pts.iter().take(40).map(|x| x.1).collect();
    let mut out = vec![0u8; 8192];
    let n = encode(&d.header, &near, &mut out).expect("room");
    let mut raw = vec![0u8];
    raw.extend_from_slice(&out[..n]);
    put("grasp_demo", "pinch40_raw", &raw);
    let mut framed = vec![1u8];
    framed.extend_from_slice(&out[10..n - 4]);
    put("grasp_demo", "pinch40_payload", &framed);
    let n = encode(&d.header, &near[..3], &mut out).expect("room");
    let mut few = vec![1u8];
    few.extend_from_slice(&out[10..n - 4]);
    put("grasp_demo", "pinch3_payload", &few);

    // Meshes: the sample scene's, and the unit tests' vectors.
    let wedge = std::fs::read("../sim/scenes/meshes/wedge.obj").expect("wedge.obj");
    let pyramid = std::fs::read("../sim/scenes/meshes/pyramid.stl").expect("pyramid.stl");
    put("mesh_obj", "wedge.obj", &wedge);
    put(
        "mesh_obj",
        "quad.obj",
        b"# a unit square as one quad, then a triangle\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nf 1/1 2//1 3/1/1 4\nf -4 -3 -2\n",
    );
    put("mesh_stl", "pyramid.stl", &pyramid);
    put(
        "mesh_stl",
        "ascii.stl",
        b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n",
    );

    // Scenes: the sample scene, and one with its own mesh after a NUL.
    let sample = std::fs::read("../sim/scenes/sample.toml").expect("sample.toml");
    put("scene_file", "sample.toml", &sample);
    let mut own = b"name = \"own\"\n[table]\nheight = 0.7\n[[object]]\nmesh = \"m.obj\"\nscale = 0.001\nrotation_deg = [90, 0, 15]\n[[object]]\nbuiltin = \"mug1\"\nposition = [0.2, 0.0]\n".to_vec();
    own.push(0);
    own.extend_from_slice(&wedge);
    put("scene_file", "own_mesh", &own);
    let mut stl = b"[[object]]\nmesh = \"m.stl\"\nrest_on_table = false\nposition = [0, 0, 0.1]\nmass = 0.2\n".to_vec();
    stl.push(0);
    stl.extend_from_slice(&pyramid);
    put("scene_file", "own_stl", &stl);
}
