//! The demonstration file format (`.ggd`): one demonstrated grasp, the training
//! object's cloud and the hand's pose and configurations.
//!
//! Kopicki et al. (IJRR 2015) learn a grasp type from a single demonstration:
//! the object's point cloud with surface features, and the hand's pose and joint
//! configuration at the grasp (plus the pre-grasp configuration, the start of the
//! configuration model's path). The simulator writes such files (`gazegrasp demo`)
//! and the core reads them without a heap.
//!
//! Layout, all integers little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `GGDM` |
//! | 2 | format version ([`DEMO_VERSION`]) |
//! | 4 | payload length `L` |
//! | L | payload: postcard [`DemoHeader`], then `header.points` postcard [`SurfacePoint`]s |
//! | 4 | CRC-32 (IEEE 802.3, as zlib) of every byte before it |
//!
//! Readers reject a wrong magic, an unknown version, a length that does not
//! match the file, a bad checksum, and a payload that does not decode to exactly
//! the announced number of points.

use crate::hand::HandConfig;
use crate::math::{Pose, Vec3};
use crate::surface::SurfacePoint;

/// File magic.
pub const DEMO_MAGIC: [u8; 4] = *b"GGDM";
/// Current format version.
pub const DEMO_VERSION: u16 = 1;
/// Bytes before the payload.
const PREFIX: usize = 10;

/// A grasp type: the demonstrated grasp a model is learned from.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum GraspType {
    /// Thumb against one or two fingertips.
    Pinch,
    /// All five fingers wrapped around the object.
    Power,
}

impl GraspType {
    /// Both types.
    pub const ALL: [GraspType; 2] = [GraspType::Pinch, GraspType::Power];

    /// Lower-case name (`pinch`, `power`).
    pub const fn name(self) -> &'static str {
        match self {
            GraspType::Pinch => "pinch",
            GraspType::Power => "power",
        }
    }

    /// Parses a name written by [`GraspType::name`].
    pub fn from_name(s: &str) -> Option<GraspType> {
        match s {
            "pinch" => Some(GraspType::Pinch),
            "power" => Some(GraspType::Power),
            _ => None,
        }
    }
}

/// Everything of a demonstration except the cloud.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemoHeader {
    /// The grasp type demonstrated.
    pub grasp_type: GraspType,
    /// Name of the training object.
    pub object: heapless::String<32>,
    /// Pose of the hand at the grasp, in the cloud's frame.
    pub world_from_hand: Pose,
    /// Joint configuration at the grasp (fingers in contact).
    pub grasp: HandConfig,
    /// Joint configuration at the pre-grasp (fingers open).
    pub pre_grasp: HandConfig,
    /// Approach direction in the hand frame (the direction the hand moves in
    /// toward the object; unit).
    pub approach: Vec3,
    /// Number of cloud points that follow.
    pub points: u32,
}

/// Errors reading or writing demonstration files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoError {
    /// The file is shorter than its framing says.
    Truncated,
    /// The magic is not `GGDM`.
    BadMagic,
    /// The version is not one this build reads.
    UnsupportedVersion(u16),
    /// The checksum does not match.
    BadChecksum,
    /// The payload does not decode (or has trailing bytes).
    Malformed,
    /// The output buffer is too small.
    BufferTooSmall,
}

impl core::fmt::Display for DemoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DemoError::Truncated => f.write_str("demonstration file truncated"),
            DemoError::BadMagic => f.write_str("not a demonstration file (bad magic)"),
            DemoError::UnsupportedVersion(v) => {
                write!(f, "unsupported demonstration format version {v}")
            }
            DemoError::BadChecksum => f.write_str("demonstration file checksum mismatch"),
            DemoError::Malformed => f.write_str("demonstration payload malformed"),
            DemoError::BufferTooSmall => f.write_str("output buffer too small"),
        }
    }
}

impl core::error::Error for DemoError {}

/// CRC-32 (IEEE 802.3 polynomial, reflected, as zlib's `crc32`).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c: u32 = 0xFFFF_FFFF;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            let mask = (c & 1).wrapping_neg();
            c = (c >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !c
}

/// Writes a demonstration into `out`; returns the number of bytes written.
/// `header.points` is set from `points`.
pub fn encode(
    header: &DemoHeader,
    points: &[SurfacePoint],
    out: &mut [u8],
) -> Result<usize, DemoError> {
    if out.len() < PREFIX + 4 {
        return Err(DemoError::BufferTooSmall);
    }
    let mut h = header.clone();
    h.points = points.len() as u32;
    let mut pos = PREFIX;
    let used = postcard::to_slice(&h, &mut out[pos..])
        .map_err(|_| DemoError::BufferTooSmall)?
        .len();
    pos += used;
    for p in points {
        let used = postcard::to_slice(p, &mut out[pos..])
            .map_err(|_| DemoError::BufferTooSmall)?
            .len();
        pos += used;
    }
    if out.len() < pos + 4 {
        return Err(DemoError::BufferTooSmall);
    }
    let payload = (pos - PREFIX) as u32;
    out[0..4].copy_from_slice(&DEMO_MAGIC);
    out[4..6].copy_from_slice(&DEMO_VERSION.to_le_bytes());
    out[6..10].copy_from_slice(&payload.to_le_bytes());
    let crc = crc32(&out[..pos]);
    out[pos..pos + 4].copy_from_slice(&crc.to_le_bytes());
    Ok(pos + 4)
}

/// A parsed demonstration borrowing the file's bytes.
#[derive(Clone, Debug)]
pub struct Demonstration<'a> {
    /// The header.
    pub header: DemoHeader,
    cloud: &'a [u8],
}

impl<'a> Demonstration<'a> {
    /// Checks the framing and the checksum, decodes the header and verifies
    /// that the cloud decodes to exactly `header.points` points.
    pub fn parse(bytes: &'a [u8]) -> Result<Demonstration<'a>, DemoError> {
        if bytes.len() < PREFIX + 4 {
            return Err(DemoError::Truncated);
        }
        if bytes[0..4] != DEMO_MAGIC {
            return Err(DemoError::BadMagic);
        }
        let version = u16::from_le_bytes([bytes[4], bytes[5]]);
        if version != DEMO_VERSION {
            return Err(DemoError::UnsupportedVersion(version));
        }
        let len = u32::from_le_bytes([bytes[6], bytes[7], bytes[8], bytes[9]]) as usize;
        let end = PREFIX.checked_add(len).ok_or(DemoError::Truncated)?;
        if bytes.len() < end + 4 {
            return Err(DemoError::Truncated);
        }
        if bytes.len() != end + 4 {
            return Err(DemoError::Malformed);
        }
        let crc = u32::from_le_bytes([bytes[end], bytes[end + 1], bytes[end + 2], bytes[end + 3]]);
        if crc != crc32(&bytes[..end]) {
            return Err(DemoError::BadChecksum);
        }
        let (header, rest): (DemoHeader, &[u8]) =
            postcard::take_from_bytes(&bytes[PREFIX..end]).map_err(|_| DemoError::Malformed)?;
        let d = Demonstration {
            header,
            cloud: rest,
        };
        let mut n = 0u32;
        let mut r = d.cloud;
        while !r.is_empty() {
            let (_, t): (SurfacePoint, &[u8]) =
                postcard::take_from_bytes(r).map_err(|_| DemoError::Malformed)?;
            r = t;
            n += 1;
        }
        if n != d.header.points {
            return Err(DemoError::Malformed);
        }
        Ok(d)
    }

    /// The cloud's points in file order.
    pub fn points(&self) -> impl Iterator<Item = SurfacePoint> + '_ {
        let mut r = self.cloud;
        core::iter::from_fn(move || {
            if r.is_empty() {
                return None;
            }
            match postcard::take_from_bytes::<SurfacePoint>(r) {
                Ok((p, t)) => {
                    r = t;
                    Some(p)
                }
                Err(_) => {
                    r = &[];
                    None
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> DemoHeader {
        DemoHeader {
            grasp_type: GraspType::Pinch,
            object: heapless::String::try_from("box").unwrap(),
            world_from_hand: Pose::translation(0.1, 0.2, 0.3),
            grasp: HandConfig::new([[0.0, 0.5, 0.4]; 5]),
            pre_grasp: HandConfig::OPEN,
            approach: Vec3::x(),
            points: 0,
        }
    }

    #[test]
    fn crc32_matches_zlib() {
        // zlib.crc32(b"123456789") == 0xCBF43926 (the standard check value).
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn round_trip_and_corruption() {
        let pts: [SurfacePoint; 3] = core::array::from_fn(|i| {
            let mut p = SurfacePoint::flat(Vec3::new(i as f32, 0.0, 0.0), Vec3::z());
            p.k1 = 3.0;
            p
        });
        let mut buf = [0u8; 1024];
        let n = encode(&header(), &pts, &mut buf).unwrap();
        let d = Demonstration::parse(&buf[..n]).unwrap();
        assert_eq!(d.header.points, 3);
        assert_eq!(d.header.grasp, header().grasp);
        let back: heapless::Vec<SurfacePoint, 4> = d.points().collect();
        assert_eq!(&back[..], &pts[..]);
        // Every single-byte corruption is caught.
        for i in 0..n {
            let mut c = buf;
            c[i] ^= 0x40;
            assert!(Demonstration::parse(&c[..n]).is_err(), "byte {i}");
        }
        assert_eq!(
            Demonstration::parse(&buf[..n - 1]).unwrap_err(),
            DemoError::Truncated
        );
        let mut v = buf;
        v[4] = 9;
        assert_eq!(
            Demonstration::parse(&v[..n]).unwrap_err(),
            DemoError::UnsupportedVersion(9)
        );
        assert_eq!(Demonstration::parse(&[]).unwrap_err(), DemoError::Truncated);
        let mut small = [0u8; 40];
        assert_eq!(
            encode(&header(), &pts, &mut small),
            Err(DemoError::BufferTooSmall)
        );
    }
}
