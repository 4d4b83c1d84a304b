//! Camera captures for the hardware path: depth frames recorded as the
//! PrimeSense Carmine's USB byte stream, indexed by the view each was taken
//! from, so a replay can return the frame recorded at the arm's current view.
//!
//! A capture is made from the simulator through the hal's encoder
//! ([`gazegrasp_hal::carmine::record::Recorder`]): every frame a trial's
//! simulated camera delivers is converted to PS1080 shifts, PS-compressed and
//! split into depth packets, one continuous endpoint stream in capture order.
//! [`CaptureRecorder`] does that and, since the replayed frame is the
//! shift-quantised one (depth → shift → the driver's shift-to-depth table),
//! gives the recording trial the same quantised frame, so a replay of the
//! capture feeds the controller exactly the frames the recording trial saw.
//!
//! The file (`*.ggcap`) is a short text header, then the stream's bytes:
//!
//! ```text
//! gazegrasp-capture 1
//! scene mug1
//! seed 1
//! strategy nbv
//! noise on
//! jitter on
//! format ps-compressed
//! frame view=0 offset=0 len=148213 pose=tx,ty,tz,qi,qj,qk,qw
//! …one line per frame…
//! calibration
//! [intrinsics]
//! …the camera's calibration file (hal::carmine::calib)…
//! end
//! <the PS1080 stream: `len` bytes per frame at `offset`>
//! ```
//!
//! `pose` is the camera's `world_from_camera` when the frame was taken
//! (translation in metres, unit quaternion), written as exact `f32`s.

use anyhow::{Context, anyhow, bail};
use gazegrasp_core::math::{Pose, Rot3};
use gazegrasp_core::views::ViewSet;
use gazegrasp_hal::carmine::calib::{self, Calibration};
use gazegrasp_hal::carmine::encode;
use gazegrasp_hal::carmine::format::DepthFormat;
use gazegrasp_hal::carmine::record::Recorder;
use gazegrasp_hal::carmine::shift::ShiftToDepth;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};

/// The first line of a capture file.
pub const MAGIC: &str = "gazegrasp-capture 1";

/// Payload bytes per recorded depth packet (the PS1080's bulk packets are of
/// this order; the driver accepts up to its staging capacity).
pub const PACKET_PAYLOAD: usize = 1908;

/// Two camera poses closer than this (metres) and
/// [`SAME_POSE_RAD`] are the same view.
pub const SAME_POSE_M: f32 = 1e-3;
/// See [`SAME_POSE_M`].
pub const SAME_POSE_RAD: f32 = 0.01;

/// True when `a` and `b` are the same camera pose within
/// [`SAME_POSE_M`] and [`SAME_POSE_RAD`].
pub fn same_pose(a: &Pose, b: &Pose) -> bool {
    (a.translation.vector - b.translation.vector).norm() < SAME_POSE_M
        && a.rotation.angle_to(&b.rotation) < SAME_POSE_RAD
}

/// What a capture was recorded from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CaptureMeta {
    /// The scene's name.
    pub scene: String,
    /// The trial seed.
    pub seed: u64,
    /// The view-selection strategy of the recording trial.
    pub strategy: String,
    /// Camera noise on.
    pub noise: bool,
    /// Object pose jitter on.
    pub jitter: bool,
    /// The simulated camera's projector shadows on (written only when on,
    /// so captures recorded before the option read as off).
    pub shadows: bool,
}

/// One recorded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameEntry {
    /// Index of the view in Ξ the frame was taken from.
    pub view: usize,
    /// The camera pose, `world_from_camera`.
    pub world_from_camera: Pose,
    /// Start of the frame's packets in the stream.
    pub offset: usize,
    /// Length of the frame's packets.
    pub len: usize,
}

/// A capture: metadata, the camera's calibration, the frame index and the
/// PS1080 stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Capture {
    /// What it was recorded from.
    pub meta: CaptureMeta,
    /// Intrinsics and shift-to-depth constants of the recorded camera.
    pub calibration: Calibration,
    /// The stream's depth format.
    pub format: DepthFormat,
    /// The frames in capture order.
    pub frames: Vec<FrameEntry>,
    /// The depth endpoint's bytes.
    pub stream: Vec<u8>,
}

fn format_name(f: DepthFormat) -> &'static str {
    match f {
        DepthFormat::Uncompressed16 => "uncompressed-16",
        DepthFormat::Packed11 => "packed-11",
        DepthFormat::Packed12 => "packed-12",
        DepthFormat::PsCompressed => "ps-compressed",
    }
}

fn format_from_name(s: &str) -> Option<DepthFormat> {
    [
        DepthFormat::Uncompressed16,
        DepthFormat::Packed11,
        DepthFormat::Packed12,
        DepthFormat::PsCompressed,
    ]
    .into_iter()
    .find(|f| format_name(*f) == s)
}

fn on_off(b: bool) -> &'static str {
    if b { "on" } else { "off" }
}

fn parse_on_off(s: &str) -> anyhow::Result<bool> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        other => bail!("expected on or off, got {other:?}"),
    }
}

fn pose_text(p: &Pose) -> String {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    format!(
        "{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
        t.x, t.y, t.z, q.i, q.j, q.k, q.w
    )
}

fn parse_pose(s: &str) -> anyhow::Result<Pose> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("pose {s:?}"))?;
    let [tx, ty, tz, qi, qj, qk, qw] = v[..] else {
        bail!("pose {s:?} wants 7 numbers");
    };
    let q = Quaternion::new(qw, qi, qj, qk);
    let n = q.norm();
    if !v.iter().all(|x| x.is_finite()) || !((n - 1.0).abs() < 1e-4) {
        bail!("pose {s:?} is not a finite rigid transform");
    }
    let r: Rot3 = UnitQuaternion::new_unchecked(q);
    Ok(Pose::from_parts(Translation3::new(tx, ty, tz), r))
}

impl Capture {
    /// The bytes of frame `i`'s packets.
    pub fn frame_bytes(&self, i: usize) -> Option<&[u8]> {
        let f = self.frames.get(i)?;
        self.stream.get(f.offset..f.offset.checked_add(f.len)?)
    }

    /// Indices of the frames taken at `world_from_camera` (see
    /// [`same_pose`]), in capture order.
    pub fn frames_at(&self, world_from_camera: &Pose) -> Vec<usize> {
        (0..self.frames.len())
            .filter(|&i| same_pose(&self.frames[i].world_from_camera, world_from_camera))
            .collect()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let m = &self.meta;
        let mut h = String::new();
        h.push_str(MAGIC);
        h.push('\n');
        h.push_str(&format!(
            "scene {}\nseed {}\nstrategy {}\nnoise {}\njitter {}\nformat {}\n",
            m.scene,
            m.seed,
            m.strategy,
            on_off(m.noise),
            on_off(m.jitter),
            format_name(self.format)
        ));
        if m.shadows {
            // After `format`, where a reader that predates it fails loudly.
            h.push_str("shadows on\n");
        }
        for f in &self.frames {
            h.push_str(&format!(
                "frame view={} offset={} len={} pose={}\n",
                f.view,
                f.offset,
                f.len,
                pose_text(&f.world_from_camera)
            ));
        }
        h.push_str("calibration\n");
        // Writing into a String cannot fail.
        let _ = calib::write(&self.calibration, &mut h);
        h.push_str("end\n");
        let mut out = h.into_bytes();
        out.extend_from_slice(&self.stream);
        out
    }

    /// Parses a capture file.
    pub fn parse(bytes: &[u8]) -> anyhow::Result<Capture> {
        // The header is text up to and including the line "end".
        let mut pos = 0;
        let mut lines = Vec::new();
        loop {
            let rest = &bytes[pos..];
            let nl = rest
                .iter()
                .position(|&b| b == b'\n')
                .ok_or_else(|| anyhow!("capture header has no `end` line"))?;
            let line = std::str::from_utf8(&rest[..nl])
                .with_context(|| format!("capture header line {}", lines.len() + 1))?;
            pos += nl + 1;
            if line == "end" {
                break;
            }
            lines.push(line);
        }
        let stream = bytes[pos..].to_vec();
        let mut it = lines.iter().copied();
        if it.next() != Some(MAGIC) {
            bail!("not a gazegrasp capture (first line is not {MAGIC:?})");
        }
        let mut it = it.peekable();
        let mut field = |key: &str| header_field(&mut it, key);
        let scene = field("scene")?;
        let seed = field("seed")?.parse().context("capture seed")?;
        let strategy = field("strategy")?;
        let noise = parse_on_off(&field("noise")?).context("capture noise")?;
        let jitter = parse_on_off(&field("jitter")?).context("capture jitter")?;
        let fname = field("format")?;
        let format =
            format_from_name(&fname).ok_or_else(|| anyhow!("unknown depth format {fname:?}"))?;
        let shadows = match it.peek() {
            Some(l) if l.starts_with("shadows ") => {
                parse_on_off(&header_field(&mut it, "shadows")?).context("capture shadows")?
            }
            _ => false,
        };
        let mut frames = Vec::new();
        let mut calib_text = String::new();
        let mut in_calib = false;
        for line in it {
            if in_calib {
                calib_text.push_str(line);
                calib_text.push('\n');
            } else if line == "calibration" {
                in_calib = true;
            } else if let Some(rest) = line.strip_prefix("frame ") {
                frames.push(parse_frame(rest, stream.len())?);
            } else {
                bail!("capture header: unexpected line {line:?}");
            }
        }
        let calibration =
            calib::parse(&calib_text).map_err(|e| anyhow!("capture calibration: {e}"))?;
        Ok(Capture {
            meta: CaptureMeta {
                scene,
                seed,
                strategy,
                noise,
                jitter,
                shadows,
            },
            calibration,
            format,
            frames,
            stream,
        })
    }
}

/// The value of the next header line, which must be `key value`.
fn header_field<'a>(it: &mut impl Iterator<Item = &'a str>, key: &str) -> anyhow::Result<String> {
    let line = it
        .next()
        .ok_or_else(|| anyhow!("capture header ends before `{key}`"))?;
    line.strip_prefix(key)
        .and_then(|r| r.strip_prefix(' '))
        .map(str::to_string)
        .ok_or_else(|| anyhow!("capture header: expected `{key} …`, got {line:?}"))
}

fn parse_frame(rest: &str, stream_len: usize) -> anyhow::Result<FrameEntry> {
    let mut view = None;
    let mut offset = None;
    let mut len = None;
    let mut pose = None;
    for kv in rest.split_whitespace() {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| anyhow!("capture frame field {kv:?} is not key=value"))?;
        match k {
            "view" => view = Some(v.parse::<usize>().context("frame view")?),
            "offset" => offset = Some(v.parse::<usize>().context("frame offset")?),
            "len" => len = Some(v.parse::<usize>().context("frame len")?),
            "pose" => pose = Some(parse_pose(v)?),
            other => bail!("capture frame: unknown field {other:?}"),
        }
    }
    let f = FrameEntry {
        view: view.ok_or_else(|| anyhow!("capture frame lacks view="))?,
        world_from_camera: pose.ok_or_else(|| anyhow!("capture frame lacks pose="))?,
        offset: offset.ok_or_else(|| anyhow!("capture frame lacks offset="))?,
        len: len.ok_or_else(|| anyhow!("capture frame lacks len="))?,
    };
    if f.offset
        .checked_add(f.len)
        .is_none_or(|end| end > stream_len)
    {
        bail!(
            "capture frame at {} (+{}) lies beyond the stream's {stream_len} bytes",
            f.offset,
            f.len
        );
    }
    Ok(f)
}

/// Builds a [`Capture`] frame by frame.
pub struct CaptureRecorder {
    meta: CaptureMeta,
    calibration: Calibration,
    views: ViewSet,
    table: ShiftToDepth,
    recorder: Recorder,
    frames: Vec<FrameEntry>,
    shifts: Vec<u16>,
}

impl CaptureRecorder {
    /// A recorder for frames of `calibration`'s camera taken from the views
    /// of `views`, PS-compressed.
    pub fn new(
        meta: CaptureMeta,
        calibration: Calibration,
        views: ViewSet,
    ) -> anyhow::Result<CaptureRecorder> {
        let params = calibration.shift_to_depth;
        Ok(CaptureRecorder {
            meta,
            calibration,
            views,
            table: ShiftToDepth::new(&params)
                .ok_or_else(|| anyhow!("unusable shift-to-depth constants"))?,
            recorder: Recorder::new(&params, DepthFormat::PsCompressed, PACKET_PAYLOAD)
                .ok_or_else(|| anyhow!("unusable shift-to-depth constants"))?,
            frames: Vec::new(),
            shifts: Vec::new(),
        })
    }

    /// Records `depth` (100 µm units) taken at `world_from_camera`, one of the
    /// views of Ξ, and replaces it by what the driver will decode from the
    /// recording: each depth quantised to the shift table.
    pub fn record(&mut self, world_from_camera: &Pose, depth: &mut [u16]) -> anyhow::Result<()> {
        let view = self
            .views
            .poses()
            .iter()
            .position(|p| same_pose(p, world_from_camera))
            .ok_or_else(|| anyhow!("frame taken away from every view of Ξ"))?;
        let offset = self.recorder.bytes().len();
        self.recorder
            .push_depth(depth)
            .map_err(|e| anyhow!("recording a frame: {e}"))?;
        let len = self.recorder.bytes().len() - offset;
        self.frames.push(FrameEntry {
            view,
            world_from_camera: *world_from_camera,
            offset,
            len,
        });
        self.shifts.resize(depth.len(), 0);
        encode::depth_to_shifts(&self.table, depth, &mut self.shifts);
        self.table.convert(&self.shifts, depth);
        Ok(())
    }

    /// Frames recorded so far.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// The capture.
    pub fn finish(self) -> Capture {
        Capture {
            meta: self.meta,
            calibration: self.calibration,
            format: DepthFormat::PsCompressed,
            frames: self.frames,
            stream: self.recorder.into_bytes(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::camera::Intrinsics;
    use gazegrasp_hal::carmine::shift::ShiftToDepthParams;

    fn small_calibration() -> Calibration {
        Calibration {
            intrinsics: Intrinsics::CARMINE_1_09.decimated(16),
            shift_to_depth: ShiftToDepthParams::REFERENCE,
        }
    }

    fn meta() -> CaptureMeta {
        CaptureMeta {
            scene: "mug1".into(),
            seed: 7,
            strategy: "nbv".into(),
            noise: true,
            jitter: false,
            shadows: false,
        }
    }

    #[test]
    fn file_round_trips_and_indexes_frames_by_pose() {
        let views = ViewSet::standard();
        let cal = small_calibration();
        let n = cal.intrinsics.pixel_count();
        let mut rec = CaptureRecorder::new(meta(), cal, views.clone()).unwrap();
        let mut a: Vec<u16> = (0..n).map(|i| 5000 + 7 * i as u16).collect();
        let mut b: Vec<u16> = (0..n).map(|i| if i % 3 == 0 { 0 } else { 9000 }).collect();
        let a_raw = a.clone();
        rec.record(views.get(5).unwrap(), &mut a).unwrap();
        rec.record(views.get(2).unwrap(), &mut b).unwrap();
        rec.record(views.get(5).unwrap(), &mut b.clone()).unwrap();
        // Away from Ξ: refused, nothing recorded.
        let mut off = *views.get(5).unwrap();
        off.translation.vector.x += 0.01;
        assert!(rec.record(&off, &mut a.clone()).is_err());
        assert_eq!(rec.frames(), 3);
        // Quantised: every depth is the table's at or above the raw one.
        let table = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
        for (q, r) in a.iter().zip(&a_raw) {
            assert!(*q >= *r && *q == table.depth(table.shift_for(*r).unwrap()));
        }
        let cap = rec.finish();
        let bytes = cap.to_bytes();
        let back = Capture::parse(&bytes).unwrap();
        assert_eq!(back, cap, "exact round trip, poses bit for bit");
        assert_eq!(back.frames_at(views.get(5).unwrap()), vec![0, 2]);
        assert_eq!(back.frames_at(views.get(2).unwrap()), vec![1]);
        assert!(back.frames_at(views.get(3).unwrap()).is_empty());
        assert_eq!(back.frames[1].view, 2);
        let f0 = back.frame_bytes(0).unwrap();
        assert_eq!(f0.len(), back.frames[0].len);
        assert_eq!(back.frames[1].offset, f0.len(), "one continuous stream");
    }

    #[test]
    fn malformed_headers_are_errors() {
        let views = ViewSet::standard();
        let mut rec = CaptureRecorder::new(meta(), small_calibration(), views.clone()).unwrap();
        let n = small_calibration().intrinsics.pixel_count();
        rec.record(views.head(), &mut vec![6000; n]).unwrap();
        let full = rec.finish().to_bytes();
        let hlen = full.windows(5).position(|w| w == b"\nend\n").unwrap() + 5;
        let good = std::str::from_utf8(&full[..hlen]).unwrap();
        let with = |header: &str| [header.as_bytes(), &full[hlen..]].concat();
        let bad = [
            good.replacen(MAGIC, "gazegrasp-capture 2", 1),
            good.replacen("seed 7", "seed x", 1),
            good.replacen("format ps-compressed", "format jpeg", 1),
            good.replacen("view=0", "view=zero", 1),
            good.replacen(" len=", " length=", 1),
            good.replacen("offset=0", "offset=999999", 1),
            good.replacen("\nend\n", "\n", 1),
            good.replacen("width = ", "wide = ", 1),
        ];
        for (i, b) in bad.iter().enumerate() {
            assert_ne!(b, good, "case {i} changes the header");
            assert!(Capture::parse(&with(b)).is_err(), "case {i} accepted");
        }
        assert!(Capture::parse(&with(good)).is_ok());
    }

    #[test]
    fn projector_shadows_are_in_the_header_only_when_on() {
        let views = ViewSet::standard();
        let n = small_calibration().intrinsics.pixel_count();
        let capture = |shadows: bool| {
            let m = CaptureMeta { shadows, ..meta() };
            let mut rec = CaptureRecorder::new(m, small_calibration(), views.clone()).unwrap();
            rec.record(views.head(), &mut vec![6000; n]).unwrap();
            rec.finish()
        };
        let (off, on) = (capture(false), capture(true));
        let header = |c: &Capture| {
            let b = c.to_bytes();
            let end = b.windows(5).position(|w| w == b"\nend\n").unwrap();
            String::from_utf8(b[..end].to_vec()).unwrap()
        };
        // Off, the header is the one captures had before the option.
        assert!(!header(&off).contains("shadows"));
        assert!(header(&on).contains("\nformat ps-compressed\nshadows on\n"));
        for c in [&off, &on] {
            assert_eq!(&Capture::parse(&c.to_bytes()).unwrap(), c);
        }
        let b = on.to_bytes();
        let h = header(&on);
        let with = |head: &str| [head.as_bytes(), &b[h.len()..]].concat();
        assert!(Capture::parse(&with(&h)).is_ok());
        assert!(Capture::parse(&with(&h.replacen("shadows on", "shadows maybe", 1))).is_err());
    }
}
