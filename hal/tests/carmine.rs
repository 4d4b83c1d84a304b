//! The Carmine driver end to end: every depth format decoded from bytes made
//! by encoders written here (independently of the crate's own encoder),
//! hand-worked PS-compressed vectors, and frame assembly through the driver
//! with dropped, duplicated, reordered and truncated packets.

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::rng::Prng;
use gazegrasp_hal::camera::{DepthCamera, Error as _, ErrorKind, FrameMeta};
use gazegrasp_hal::carmine::format::{DepthFormat, decode};
use gazegrasp_hal::carmine::frame::IncompletePolicy;
use gazegrasp_hal::carmine::replay::ReplaySource;
use gazegrasp_hal::carmine::shift::{ShiftToDepth, ShiftToDepthParams};
use gazegrasp_hal::carmine::{Carmine, CarmineConfig, encode};

// ---------------------------------------------------------------------------
// Independent encoders (bit by bit, straight from the format descriptions).

fn enc16(v: &[u16]) -> Vec<u8> {
    v.iter()
        .flat_map(|x| [(*x & 0xFF) as u8, (*x >> 8) as u8])
        .collect()
}

/// MSB-first bit packing, one bit at a time.
fn enc_bits(v: &[u16], width: u32) -> Vec<u8> {
    let mut bits = Vec::new();
    for x in v {
        for k in (0..width).rev() {
            bits.push(((x >> k) & 1) as u8);
        }
    }
    bits.chunks(8)
        .map(|c| {
            c.iter()
                .enumerate()
                .fold(0u8, |b, (i, bit)| b | (bit << (7 - i)))
        })
        .collect()
}

/// 12-bit by the DOMAIN.md formula: 2 values in 3 bytes.
fn enc12(v: &[u16]) -> Vec<u8> {
    assert!(v.len() % 2 == 0);
    v.chunks(2)
        .flat_map(|p| {
            let (a, b) = (p[0], p[1]);
            [
                (a >> 4) as u8,
                (((a & 0xF) << 4) | (b >> 8)) as u8,
                (b & 0xFF) as u8,
            ]
        })
        .collect()
}

/// PS-compressed with a different strategy from the crate's: prefers the
/// absolute code every 7th pixel, uses runs only of length 2..=4, and pads
/// with 0xD in the middle of the stream too.
fn enc_ps(v: &[u16]) -> Vec<u8> {
    let mut nib: Vec<u8> = Vec::new();
    let mut last: u16 = 0;
    let mut i = 0;
    while i < v.len() {
        let x = v[i];
        let mut run = 0;
        while run < 4 && i + run < v.len() && v[i + run] == last {
            run += 1;
        }
        if run >= 2 {
            nib.extend([0xE, (run - 1) as u8]);
            i += run;
            continue;
        }
        let d = x as i32 - last as i32;
        if i % 7 == 3 || !(-64..=63).contains(&d) {
            nib.extend([
                0xF,
                (x >> 12) as u8 & 7,
                (x >> 8) as u8 & 0xF,
                (x >> 4) as u8 & 0xF,
                x as u8 & 0xF,
            ]);
        } else if (-6..=6).contains(&d) {
            nib.push((d + 6) as u8);
        } else {
            let c = (d + 64) as u8;
            nib.extend([0xF, 0x8 | (c >> 4), c & 0xF]);
        }
        if i % 11 == 5 {
            nib.push(0xD);
        }
        last = x;
        i += 1;
    }
    if nib.len() % 2 == 1 {
        nib.push(0xD);
    }
    nib.chunks(2).map(|p| (p[0] << 4) | p[1]).collect()
}

fn random_shifts(seed: u64, n: usize) -> Vec<u16> {
    let mut rng = Prng::new(seed);
    let mut v = Vec::with_capacity(n);
    let mut x: u16 = 900;
    for _ in 0..n {
        x = match rng.below(6) {
            0 => 0,                            // no depth
            1 => x,                            // repeat
            2 => (rng.below(2046) + 1) as u16, // anywhere
            3 => x
                .saturating_add(rng.below(13) as u16)
                .saturating_sub(6)
                .min(2046),
            _ => x
                .saturating_add(rng.below(128) as u16)
                .saturating_sub(64)
                .min(2046),
        };
        v.push(x);
    }
    v
}

fn decoded(format: DepthFormat, bytes: &[u8], n: usize) -> Vec<u16> {
    let mut out = vec![0xFFFF; n];
    let (got, overflow) = decode(format, bytes, &mut out);
    assert_eq!((got, overflow), (n, 0), "{format:?}");
    out
}

#[test]
fn uncompressed16_round_trip() {
    let v = random_shifts(1, 1000);
    assert_eq!(decoded(DepthFormat::Uncompressed16, &enc16(&v), v.len()), v);
}

#[test]
fn uncompressed16_values_at_or_above_2047_are_no_depth() {
    let v = [2046u16, 2047, 2048, 0xFFFF, 5];
    assert_eq!(
        decoded(DepthFormat::Uncompressed16, &enc16(&v), 5),
        [2046, 0, 0, 0, 5]
    );
}

#[test]
fn packed11_round_trip() {
    let v = random_shifts(2, 1000); // a multiple of 8: whole 11-byte groups
    let bytes = enc_bits(&v, 11);
    assert_eq!(bytes.len(), 1000 / 8 * 11);
    assert_eq!(decoded(DepthFormat::Packed11, &bytes, v.len()), v);
}

#[test]
fn packed11_group_by_hand() {
    // Eight values 1..=8 in 11 bits each: 00000000001 00000000010 ...
    let bytes = [
        0x00, 0x20, 0x08, 0x01, 0x80, 0x40, 0x0A, 0x01, 0x80, 0x38, 0x08,
    ];
    assert_eq!(
        decoded(DepthFormat::Packed11, &bytes, 8),
        [1, 2, 3, 4, 5, 6, 7, 8]
    );
    assert_eq!(enc_bits(&[1, 2, 3, 4, 5, 6, 7, 8], 11), bytes);
}

#[test]
fn packed12_round_trip() {
    let v = random_shifts(3, 1000);
    let bytes = enc12(&v);
    assert_eq!(bytes, enc_bits(&v, 12));
    assert_eq!(decoded(DepthFormat::Packed12, &bytes, v.len()), v);
}

#[test]
fn ps_compressed_round_trip() {
    let v = random_shifts(4, 5000);
    assert_eq!(decoded(DepthFormat::PsCompressed, &enc_ps(&v), v.len()), v);
}

#[test]
fn ps_compressed_hand_worked_escapes() {
    // Nibbles: F 0 3 E 8 (absolute 1000) | 7 (+1) | 0 (−6) | E 2 (995 ×3)
    //        | F 9 F (7-bit delta 0x1F − 64 = −33) | F F 0 (0x70 − 64 = +48)
    //        | D (padding) | F 0 9 C 4 (absolute 2500 ≥ 2048 → 0, running
    //        value reset) | C (+6 from 0).
    let bytes = [
        0xF0, 0x3E, 0x87, 0x0E, 0x2F, 0x9F, 0xFF, 0x0D, 0xF0, 0x9C, 0x4C,
    ];
    assert_eq!(
        decoded(DepthFormat::PsCompressed, &bytes, 10),
        [1000, 1001, 995, 995, 995, 995, 962, 1010, 0, 6]
    );
}

#[test]
fn ps_compressed_wrap_and_2047_vectors() {
    // −6 from 0 wraps to 65530 ≥ 2048 → 0 and reset; then +1.
    assert_eq!(decoded(DepthFormat::PsCompressed, &[0x07], 2), [0, 1]);
    // Absolute 2047 is "no depth" but stays the running value (< 2048);
    // +1 makes 2048, which resets to 0; +2 gives 2.
    assert_eq!(
        decoded(DepthFormat::PsCompressed, &[0xF0, 0x7F, 0xF7, 0x8D], 3),
        [0, 0, 2]
    );
    // A run of the maximum length, 16.
    assert_eq!(
        decoded(DepthFormat::PsCompressed, &[0x7E, 0xFD], 17),
        [1; 17]
    );
}

#[test]
fn crate_encoder_round_trips_in_every_format() {
    let v = random_shifts(5, 4000);
    for f in [
        DepthFormat::Uncompressed16,
        DepthFormat::Packed11,
        DepthFormat::Packed12,
        DepthFormat::PsCompressed,
    ] {
        let mut bytes = vec![0u8; f.max_encoded_len(v.len())];
        let n = encode::encode_shifts(f, &v, &mut bytes).unwrap();
        assert_eq!(decoded(f, &bytes[..n], v.len()), v, "{f:?}");
        assert!(encode::encode_shifts(f, &v, &mut bytes[..n - 1]).is_err());
    }
    // The crate's fixed-size encoders agree byte for byte with the ones here.
    let mut b = vec![0u8; 1500];
    let n = encode::encode_shifts(DepthFormat::Packed11, &v[..1000], &mut b).unwrap();
    assert_eq!(&b[..n], enc_bits(&v[..1000], 11));
    let n = encode::encode_shifts(DepthFormat::Packed12, &v[..1000], &mut b).unwrap();
    assert_eq!(&b[..n], enc12(&v[..1000]));
}

// ---------------------------------------------------------------------------
// Frame assembly through the driver.

const W: u16 = 16;
const H: u16 = 8;
const N: usize = W as usize * H as usize;

fn config(format: DepthFormat, policy: IncompletePolicy) -> CarmineConfig {
    CarmineConfig {
        intrinsics: Intrinsics::ideal(W, H, 20.0),
        format,
        incomplete: policy,
        ..CarmineConfig::CARMINE_1_09
    }
}

/// Frame k: shifts in the valid range, distinct per frame and pixel.
fn frame_shifts(k: usize) -> Vec<u16> {
    (0..N)
        .map(|i| 950 + ((i * 7 + k * 31) % 90) as u16)
        .collect()
}

/// Packets (each header + payload) of frame k, built here byte by byte.
fn frame_packets(k: usize, format: DepthFormat, first_id: u16, per_packet: usize) -> Vec<Vec<u8>> {
    let s = frame_shifts(k);
    let payload = match format {
        DepthFormat::Uncompressed16 => enc16(&s),
        DepthFormat::Packed11 => enc_bits(&s, 11),
        DepthFormat::Packed12 => enc12(&s),
        DepthFormat::PsCompressed => enc_ps(&s),
    };
    let chunks: Vec<&[u8]> = payload.chunks(per_packet).collect();
    let mut out = Vec::new();
    for (j, c) in chunks.iter().enumerate() {
        let kind: u16 = if j == 0 {
            0x7100
        } else if j + 1 == chunks.len() {
            0x7500
        } else {
            0x7200
        };
        let id = first_id.wrapping_add(j as u16);
        let size = (c.len() + 12) as u16;
        let ts = (k as u32 + 1) * 2_000_000; // 1/30 s at 60 MHz
        let mut p = vec![0x52, 0x42];
        p.extend(kind.to_le_bytes());
        p.extend(id.to_le_bytes());
        p.extend(size.to_be_bytes());
        p.extend(ts.to_le_bytes());
        p.extend_from_slice(c);
        out.push(p);
    }
    assert!(out.len() >= 3);
    out
}

fn stream(format: DepthFormat, frames: usize) -> Vec<Vec<u8>> {
    let mut id = 100u16;
    let mut all = Vec::new();
    for k in 0..frames {
        let p = frame_packets(k, format, id, 60);
        id = id.wrapping_add(p.len() as u16);
        all.extend(p);
    }
    all
}

/// Runs the driver over the bytes, requesting frames until the recording
/// ends; returns each delivered frame's metadata and depth.
fn capture_all(
    bytes: &[u8],
    format: DepthFormat,
    policy: IncompletePolicy,
) -> (
    Vec<(FrameMeta, Vec<u16>)>,
    gazegrasp_hal::carmine::CarmineStats,
) {
    capture_with(bytes, config(format, policy))
}

type Captured = (
    Vec<(FrameMeta, Vec<u16>)>,
    gazegrasp_hal::carmine::CarmineStats,
);

fn capture_with(bytes: &[u8], cfg: CarmineConfig) -> Captured {
    let mut cam = Carmine::new(ReplaySource::new(bytes, 37), vec![0u16; N], cfg).unwrap();
    let mut out = Vec::new();
    let mut buf = vec![0u16; N];
    cam.start_capture().unwrap();
    loop {
        match cam.poll_capture(&mut buf) {
            Ok(Some(meta)) => {
                out.push((meta, buf.clone()));
                cam.start_capture().unwrap();
            }
            Ok(None) => {}
            Err(e) => {
                assert_eq!(e.kind(), ErrorKind::Disconnected);
                break;
            }
        }
    }
    (out, cam.stats())
}

fn depth_of(k: usize) -> Vec<u16> {
    let t = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
    frame_shifts(k).iter().map(|&s| t.depth(s)).collect()
}

fn flat(p: &[Vec<u8>]) -> Vec<u8> {
    p.concat()
}

#[test]
fn clean_stream_delivers_every_frame_in_every_format() {
    for f in [
        DepthFormat::Uncompressed16,
        DepthFormat::Packed11,
        DepthFormat::Packed12,
        DepthFormat::PsCompressed,
    ] {
        let (frames, stats) = capture_all(&flat(&stream(f, 4)), f, IncompletePolicy::Deliver);
        assert_eq!(frames.len(), 4, "{f:?}");
        for (k, (meta, depth)) in frames.iter().enumerate() {
            assert!(meta.complete);
            assert_eq!(meta.frame_id, k as u32 + 1);
            assert_eq!(meta.device_time_us, (k as u64 + 1) * 2_000_000 / 60);
            assert_eq!(depth, &depth_of(k), "{f:?} frame {k}");
            assert!(depth.iter().all(|&d| d > 2000 && d < 20_000));
        }
        assert_eq!(stats.stream.sequence_gaps, 0);
        assert_eq!(stats.stream.frames_complete, 4);
    }
}

/// The pixels of a delivered frame are its own or 0, never another frame's.
fn assert_not_mixed(depth: &[u16], k: usize) {
    let own = depth_of(k);
    for (i, (&d, &o)) in depth.iter().zip(&own).enumerate() {
        assert!(d == o || d == 0, "pixel {i}: {d} is not frame {k}'s {o}");
    }
}

#[test]
fn dropped_packet_marks_frame_incomplete_or_drops_it() {
    let f = DepthFormat::PsCompressed;
    let mut p = stream(f, 3);
    let per_frame = p.len() / 3;
    p.remove(per_frame + 2); // a middle packet of frame 2
    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 3);
    assert!(frames[0].0.complete && frames[2].0.complete);
    assert!(!frames[1].0.complete);
    assert_not_mixed(&frames[1].1, 1);
    assert!(frames[1].1.iter().filter(|&&d| d == 0).count() > 0);
    assert!(
        frames[1].1[..10] == depth_of(1)[..10],
        "pixels before the gap are kept"
    );
    assert_eq!(frames[2].1, depth_of(2));
    assert_eq!(
        (stats.stream.sequence_gaps, stats.stream.packets_lost),
        (1, 1)
    );

    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Drop);
    assert_eq!(frames.len(), 2);
    assert!(frames.iter().all(|(m, _)| m.complete));
    assert_eq!(frames[0].1, depth_of(0));
    assert_eq!(frames[1].1, depth_of(2));
    assert_eq!(
        frames[1].0.frame_id, 3,
        "the frame id shows the dropped frame"
    );
    assert_eq!(stats.stream.frames_dropped, 1);
}

#[test]
fn duplicated_packet_is_ignored() {
    let f = DepthFormat::Packed11;
    let mut p = stream(f, 2);
    let dup = p[3].clone();
    p.insert(4, dup);
    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 2);
    assert!(frames.iter().all(|(m, _)| m.complete));
    assert_eq!(frames[0].1, depth_of(0));
    assert_eq!(stats.stream.duplicates, 1);
    assert_eq!(stats.stream.sequence_gaps, 0);
}

#[test]
fn reordered_packets_never_mix() {
    let f = DepthFormat::Uncompressed16;
    let mut p = stream(f, 3);
    let per_frame = p.len() / 3;
    p.swap(per_frame + 1, per_frame + 2);
    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 3);
    assert!(!frames[1].0.complete);
    assert_not_mixed(&frames[1].1, 1);
    assert_eq!(frames[2].1, depth_of(2));
    assert_eq!(stats.stream.out_of_order, 1);
    assert_eq!(stats.stream.sequence_gaps, 1);
}

#[test]
fn truncated_packet_is_not_delivered_complete() {
    let f = DepthFormat::PsCompressed;
    let mut p = stream(f, 4);
    let per_frame = p.len() / 4;
    let victim = &mut p[per_frame + 1];
    victim.truncate(victim.len() - 20); // the transfer was cut short
    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Deliver);
    // Frame 2 is either incomplete or lost; frames 1, 3 and 4 arrive whole.
    let ids: Vec<u32> = frames
        .iter()
        .filter(|(m, _)| m.complete)
        .map(|(m, _)| m.frame_id)
        .collect();
    assert!(
        ids.contains(&1) && ids.contains(&3) && ids.contains(&4),
        "{ids:?}"
    );
    for (meta, depth) in &frames {
        let k = meta.frame_id as usize - 1;
        if meta.complete {
            assert_eq!(depth, &depth_of(k));
        } else {
            assert_eq!(k, 1);
            assert_not_mixed(depth, k);
        }
    }
    assert!(stats.stream.sequence_gaps >= 1);
}

#[test]
fn cut_end_packet_never_delivers_a_mixed_frame() {
    // Frame 2's end packet loses its last 2 bytes (one pixel); its declared
    // length then takes the magic of frame 3's start packet as that pixel.
    // The pixel count is right, so only the missing header after it tells.
    let f = DepthFormat::Uncompressed16;
    let mut p = stream(f, 4);
    let per_frame = p.len() / 4;
    let end = &mut p[2 * per_frame - 1];
    assert_eq!(u16::from_le_bytes([end[2], end[3]]), 0x7500);
    end.truncate(end.len() - 2);
    for policy in [IncompletePolicy::Deliver, IncompletePolicy::Drop] {
        let (frames, stats) = capture_all(&flat(&p), f, policy);
        // Frame ids count start packets (frame 3's is lost): tell the frames
        // apart by their timestamps.
        let sent = |m: &FrameMeta| {
            (0..4)
                .find(|&k| m.device_time_us == (k as u64 + 1) * 2_000_000 / 60)
                .unwrap()
        };
        for (meta, depth) in &frames {
            let k = sent(meta);
            if meta.complete {
                assert_eq!(depth, &depth_of(k), "complete frame {k} is its own");
            } else {
                assert_eq!(k, 1);
                assert_not_mixed(depth, k);
                assert_eq!(depth[N - 1], 0, "the swallowed pixel is not kept");
            }
        }
        let got: Vec<(usize, bool)> = frames.iter().map(|(m, _)| (sent(m), m.complete)).collect();
        match policy {
            IncompletePolicy::Deliver => assert_eq!(got, [(0, true), (1, false), (3, true)]),
            IncompletePolicy::Drop => assert_eq!(got, [(0, true), (3, true)]),
        }
        assert_eq!(stats.stream.sequence_gaps, 1, "frame 3's start packet");
    }
}

#[test]
fn lost_end_or_start_packet_drops_only_that_frame() {
    let f = DepthFormat::Packed12;
    let p = stream(f, 3);
    let per_frame = p.len() / 3;
    let mut no_end = p.clone();
    no_end.remove(2 * per_frame - 1); // frame 2's end packet
    let (frames, stats) = capture_all(&flat(&no_end), f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].1, depth_of(0));
    assert_eq!(frames[1].1, depth_of(2));
    assert_eq!(stats.stream.frames_dropped, 1);

    let mut no_start = p;
    no_start.remove(per_frame); // frame 2's start packet
    let (frames, _) = capture_all(&flat(&no_start), f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[1].1, depth_of(2));
}

#[test]
fn far_behind_packet_id_restarts_the_sequence() {
    let f = DepthFormat::Packed11;
    let mut p = stream(f, 3);
    let per_frame = p.len() / 3;
    // Frame 1's last buffer packet gets an id 0x8000 ahead (a corrupted id):
    // every later id then looks far behind it.
    let victim = &mut p[per_frame - 2];
    let id = u16::from_le_bytes([victim[4], victim[5]]).wrapping_add(0x8000);
    victim[4..6].copy_from_slice(&id.to_le_bytes());
    let (frames, stats) = capture_all(&flat(&p), f, IncompletePolicy::Drop);
    assert_eq!(frames.len(), 2, "frames 2 and 3 are not locked out");
    assert_eq!(frames[0].1, depth_of(1));
    assert_eq!(frames[1].1, depth_of(2));
    assert!(stats.stream.resyncs >= 1);
}

#[test]
fn garbage_between_packets_is_skipped() {
    let f = DepthFormat::PsCompressed;
    let p = stream(f, 2);
    let mut bytes = Vec::new();
    for (i, pk) in p.iter().enumerate() {
        if i % 3 == 1 {
            bytes.extend([0x00, 0x52, 0x99, 0x41]);
        }
        bytes.extend(pk);
    }
    let (frames, stats) = capture_all(&bytes, f, IncompletePolicy::Deliver);
    assert_eq!(frames.len(), 2);
    assert!(frames.iter().all(|(m, _)| m.complete));
    assert!(stats.parser.skipped_bytes > 0);
}

#[test]
fn capture_is_fresh_and_checks_the_buffer() {
    let f = DepthFormat::PsCompressed;
    let bytes = flat(&stream(f, 3));
    let cfg = CarmineConfig {
        reads_per_poll: 1,
        ..config(f, IncompletePolicy::Deliver)
    };
    let mut cam = Carmine::new(ReplaySource::new(&bytes, 37), vec![0u16; N], cfg).unwrap();
    let mut small = vec![0u16; N - 1];
    let e = cam.poll_capture(&mut small).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BufferSize);
    let mut buf = vec![0u16; N];
    // Without a request frames are consumed but not delivered.
    while cam.stats().frames_skipped == 0 {
        assert_eq!(cam.poll_capture(&mut buf).unwrap(), None);
    }
    let skipped = cam.stats().stream.frames_complete;
    cam.start_capture().unwrap();
    let meta = loop {
        if let Some(m) = cam.poll_capture(&mut buf).unwrap() {
            break m;
        }
    };
    assert!(
        meta.frame_id as u32 > skipped,
        "a frame assembled before the request is not delivered"
    );
    assert_eq!(buf, depth_of(meta.frame_id as usize - 1));
}

#[test]
fn simulated_depth_image_survives_the_whole_pipeline() {
    // The recording path of the firmware: depth image → shifts → PS packets
    // → driver → depth image, with the crate's encoder.
    let t = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
    let mut rng = Prng::new(9);
    let depth_in: Vec<u16> = (0..N)
        .map(|i| {
            if i % 13 == 0 {
                0
            } else {
                5000 + rng.below(6000) as u16
            }
        })
        .collect();
    let mut shifts = vec![0u16; N];
    encode::depth_to_shifts(&t, &depth_in, &mut shifts);
    let mut payload = vec![0u8; DepthFormat::PsCompressed.max_encoded_len(N)];
    let n = encode::encode_shifts(DepthFormat::PsCompressed, &shifts, &mut payload).unwrap();
    let mut rec = vec![0u8; n + 64 * 12];
    let w = encode::write_frame_packets(&payload[..n], 0xFFFE, 77, 50, &mut rec).unwrap();
    assert!(w.packets >= 3);
    let (frames, _) = capture_all(
        &rec[..w.len],
        DepthFormat::PsCompressed,
        IncompletePolicy::Deliver,
    );
    assert_eq!(frames.len(), 1);
    let out = &frames[0].1;
    for (i, (&a, &b)) in depth_in.iter().zip(out).enumerate() {
        if a == 0 {
            assert_eq!(b, 0);
        } else {
            // The table's quantisation: at most one shift step above.
            let s = (0..2047u16).find(|&s| t.depth(s) == b).unwrap();
            assert!(b >= a && t.depth(s - 1) < a, "pixel {i}: {a} -> {b}");
        }
    }
}

// ---------------------------------------------------------------------------
// Robustness: nothing from outside can panic the driver or mix frames.

#[test]
fn random_bytes_never_panic() {
    let mut rng = Prng::new(11);
    let mut bytes: Vec<u8> = (0..200_000).map(|_| rng.next_u32() as u8).collect();
    // Sprinkle plausible headers so the parser gets past the magic.
    for k in 0..2000 {
        let at = (k * 97) % (bytes.len() - 12);
        bytes[at] = 0x52;
        bytes[at + 1] = 0x42;
        bytes[at + 3] = [0x71, 0x72, 0x75][k % 3];
        bytes[at + 2] = 0;
    }
    for f in [DepthFormat::PsCompressed, DepthFormat::Packed11] {
        let (frames, stats) = capture_all(&bytes, f, IncompletePolicy::Deliver);
        assert!(stats.parser.packets > 0);
        for (meta, depth) in &frames {
            assert_eq!(depth.len(), N);
            assert_eq!(meta.intrinsics.width, W);
        }
    }
}

#[test]
fn corrupted_streams_never_mix_frames() {
    let f = DepthFormat::PsCompressed;
    let packets = stream(f, 6);
    let per_frame = packets.len() / 6;
    let mut frame_ranges = Vec::new();
    let mut at = 0;
    for k in 0..6 {
        let len: usize = packets[k * per_frame..(k + 1) * per_frame]
            .iter()
            .map(Vec::len)
            .sum();
        frame_ranges.push(at..at + len);
        at += len;
    }
    let clean = flat(&packets);
    for seed in 0..40 {
        let mut rng = Prng::new(1000 + seed);
        let mut bytes = clean.clone();
        // A corrupted size field can swallow up to `MAX_PACKET` bytes after
        // the flip, so a frame counts as untouched when no flip lies in it,
        // in the `MAX_PACKET` bytes before it, or in the header after it
        // (the one that vouches for its end packet).
        const MAX_PACKET: usize = 100;
        let mut untouched = [true; 6];
        for _ in 0..3 {
            let i = rng.below(bytes.len() as u32) as usize;
            bytes[i] ^= 1 << rng.below(8);
            for (k, r) in frame_ranges.iter().enumerate() {
                if i < r.end + 12 && i + MAX_PACKET >= r.start {
                    untouched[k] = false;
                }
            }
        }
        let cfg = CarmineConfig {
            max_packet: MAX_PACKET as u16,
            ..config(f, IncompletePolicy::Deliver)
        };
        let (frames, _) = capture_with(&bytes, cfg);
        // Frames are told apart by their timestamps (frame ids count start
        // packets, which corruption can add or remove).
        let mut delivered = [0; 6];
        for (meta, depth) in &frames {
            let Some(k) = (0..6).find(|&k| meta.device_time_us == (k as u64 + 1) * 2_000_000 / 60)
            else {
                continue; // a corrupted timestamp: a hit frame
            };
            if untouched[k] {
                delivered[k] += 1;
                assert!(meta.complete, "seed {seed} frame {k}");
                assert_eq!(depth, &depth_of(k), "seed {seed} frame {k}");
            }
            // A frame whose own bytes were flipped may hold wrong pixels: the
            // protocol has no checksum.
        }
        for k in 0..6 {
            if untouched[k] {
                assert_eq!(
                    delivered[k], 1,
                    "seed {seed}: untouched frame {k} delivered once"
                );
            }
        }
    }
}

#[cfg(feature = "std")]
#[test]
fn recorder_output_replays_through_the_driver() {
    use gazegrasp_hal::carmine::record::Recorder;
    let mut rec = Recorder::new(
        &ShiftToDepthParams::REFERENCE,
        DepthFormat::PsCompressed,
        64,
    )
    .unwrap();
    let images: Vec<Vec<u16>> = (0..3)
        .map(|k| {
            (0..N)
                .map(|i| {
                    if i % 5 == k {
                        0
                    } else {
                        6000 + (i as u16) * 10 + k as u16 * 500
                    }
                })
                .collect()
        })
        .collect();
    for im in &images {
        rec.push_depth(im).unwrap();
    }
    let (frames, stats) = capture_all(
        rec.bytes(),
        DepthFormat::PsCompressed,
        IncompletePolicy::Deliver,
    );
    assert_eq!(frames.len(), 3);
    assert_eq!(stats.stream.sequence_gaps, 0);
    let t = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
    for (im, (meta, out)) in images.iter().zip(&frames) {
        assert!(meta.complete);
        for (&a, &b) in im.iter().zip(out) {
            if a == 0 {
                assert_eq!(b, 0);
            } else {
                let s = t.shift_for(a).unwrap();
                assert_eq!(b, t.depth(s), "nearest table depth at or above {a}");
            }
        }
    }
}
