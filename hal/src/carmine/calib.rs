//! The camera's calibration file: intrinsics, distortion and (optionally)
//! the shift-to-depth constants, in a small `key = value` text format parsed
//! without a heap.
//!
//! ```text
//! # PrimeSense Carmine 1.09, unit 1
//! [intrinsics]
//! width = 640
//! height = 480
//! fx = 573.831
//! fy = 574.803
//! cx = 322.76
//! cy = 244.195
//! k1 = -0.0648
//! k2 = 0.3395
//! k3 = -0.7568
//! p1 = 0.00018
//! p2 = -0.000091
//! [shift_to_depth]
//! zero_plane_distance = 120
//! zero_plane_pixel_size = 0.1052
//! ```
//!
//! `#` starts a comment; section headers are accepted and only group the
//! keys (every key name is unique). The intrinsics keys `width` … `cy` are
//! required, distortion defaults to none and the shift-to-depth keys to
//! [`ShiftToDepthParams::REFERENCE`]. A repeated or unknown key is an error.

use super::shift::ShiftToDepthParams;
use gazegrasp_core::camera::{Distortion, Intrinsics};

/// A parsed calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// Intrinsics and distortion.
    pub intrinsics: Intrinsics,
    /// Shift-to-depth constants.
    pub shift_to_depth: ShiftToDepthParams,
}

/// Why a calibration file was rejected; `line` is 1-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CalibError {
    /// A line is neither blank, a comment, a section nor `key = value`.
    Syntax {
        /// The line.
        line: usize,
    },
    /// The key is not one of the known ones.
    UnknownKey {
        /// The line.
        line: usize,
    },
    /// The key was already given.
    DuplicateKey {
        /// The line.
        line: usize,
    },
    /// The value does not parse as the key's type.
    BadValue {
        /// The line.
        line: usize,
    },
    /// A required key is missing.
    Missing(&'static str),
    /// The values parse but do not describe a usable camera.
    Invalid,
}

impl core::fmt::Display for CalibError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CalibError::Syntax { line } => write!(f, "calibration line {line}: not key = value"),
            CalibError::UnknownKey { line } => write!(f, "calibration line {line}: unknown key"),
            CalibError::DuplicateKey { line } => {
                write!(f, "calibration line {line}: key given twice")
            }
            CalibError::BadValue { line } => write!(f, "calibration line {line}: bad value"),
            CalibError::Missing(k) => write!(f, "calibration lacks `{k}`"),
            CalibError::Invalid => f.write_str("calibration values are not usable"),
        }
    }
}

impl core::error::Error for CalibError {}

const KEYS: [&str; 22] = [
    "width",
    "height",
    "fx",
    "fy",
    "cx",
    "cy",
    "k1",
    "k2",
    "k3",
    "p1",
    "p2",
    "zero_plane_distance",
    "zero_plane_pixel_size",
    "emitter_dcmos_distance",
    "param_coeff",
    "const_shift",
    "shift_scale",
    "pixel_size_factor",
    "min_cutoff",
    "max_cutoff",
    // Accepted for documentation; must match what the device is set to.
    "format",
    "device",
];

/// Parses a calibration file.
pub fn parse(text: &str) -> Result<Calibration, CalibError> {
    let mut seen = [false; KEYS.len()];
    let mut k = Intrinsics {
        width: 0,
        height: 0,
        fx: 0.0,
        fy: 0.0,
        cx: 0.0,
        cy: 0.0,
        distortion: Distortion::NONE,
    };
    let mut s = ShiftToDepthParams::REFERENCE;
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        if body.starts_with('[') {
            if body.ends_with(']') {
                continue;
            }
            return Err(CalibError::Syntax { line });
        }
        let (key, value) = body.split_once('=').ok_or(CalibError::Syntax { line })?;
        let (key, value) = (key.trim(), value.trim().trim_matches('"'));
        let idx = KEYS
            .iter()
            .position(|&k| k == key)
            .ok_or(CalibError::UnknownKey { line })?;
        if core::mem::replace(&mut seen[idx], true) {
            return Err(CalibError::DuplicateKey { line });
        }
        let bad = CalibError::BadValue { line };
        let f32v = || value.parse::<f32>().map_err(|_| bad);
        let f64v = || value.parse::<f64>().map_err(|_| bad);
        let u32v = || value.parse::<u32>().map_err(|_| bad);
        let u16v = || value.parse::<u16>().map_err(|_| bad);
        match key {
            "width" => k.width = u16v()?,
            "height" => k.height = u16v()?,
            "fx" => k.fx = f32v()?,
            "fy" => k.fy = f32v()?,
            "cx" => k.cx = f32v()?,
            "cy" => k.cy = f32v()?,
            "k1" => k.distortion.k1 = f32v()?,
            "k2" => k.distortion.k2 = f32v()?,
            "k3" => k.distortion.k3 = f32v()?,
            "p1" => k.distortion.p1 = f32v()?,
            "p2" => k.distortion.p2 = f32v()?,
            "zero_plane_distance" => s.zero_plane_distance = f64v()?,
            "zero_plane_pixel_size" => s.zero_plane_pixel_size = f64v()?,
            "emitter_dcmos_distance" => s.emitter_dcmos_distance = f64v()?,
            "param_coeff" => s.param_coeff = u32v()?,
            "const_shift" => s.const_shift = u32v()?,
            "shift_scale" => s.shift_scale = u32v()?,
            "pixel_size_factor" => s.pixel_size_factor = u32v()?,
            "min_cutoff" => s.min_cutoff = u32v()?,
            "max_cutoff" => s.max_cutoff = u32v()?,
            _ => {}
        }
    }
    for (i, name) in KEYS.iter().enumerate().take(6) {
        if !seen[i] {
            return Err(CalibError::Missing(name));
        }
    }
    if k.validate().is_err() || !s.is_valid() {
        return Err(CalibError::Invalid);
    }
    Ok(Calibration {
        intrinsics: k,
        shift_to_depth: s,
    })
}

/// Writes a calibration in the format [`parse`] reads.
pub fn write(c: &Calibration, w: &mut impl core::fmt::Write) -> core::fmt::Result {
    let k = &c.intrinsics;
    let d = &k.distortion;
    let s = &c.shift_to_depth;
    writeln!(w, "[intrinsics]")?;
    writeln!(w, "width = {}\nheight = {}", k.width, k.height)?;
    writeln!(
        w,
        "fx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}",
        k.fx, k.fy, k.cx, k.cy
    )?;
    writeln!(
        w,
        "k1 = {:?}\nk2 = {:?}\nk3 = {:?}\np1 = {:?}\np2 = {:?}",
        d.k1, d.k2, d.k3, d.p1, d.p2
    )?;
    writeln!(w, "[shift_to_depth]")?;
    writeln!(
        w,
        "zero_plane_distance = {:?}\nzero_plane_pixel_size = {:?}\nemitter_dcmos_distance = {:?}",
        s.zero_plane_distance, s.zero_plane_pixel_size, s.emitter_dcmos_distance
    )?;
    writeln!(
        w,
        "param_coeff = {}\nconst_shift = {}\nshift_scale = {}\npixel_size_factor = {}\nmin_cutoff = {}\nmax_cutoff = {}",
        s.param_coeff,
        s.const_shift,
        s.shift_scale,
        s.pixel_size_factor,
        s.min_cutoff,
        s.max_cutoff
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOLEM: &str = "# Carmine 1.09 (Golem's unit)\n[intrinsics]\nwidth = 640\nheight = 480\n\
        fx = 573.831\nfy = 574.803 # comment after a value\ncx = 322.76\ncy = 244.195\n\
        k1 = -0.0648\nk2 = 0.3395\nk3 = -0.7568\np1 = 1.8e-4\np2 = -9.1e-5\n";

    #[test]
    fn parses_the_golem_calibration() {
        let c = parse(GOLEM).unwrap();
        assert_eq!(c.intrinsics, Intrinsics::CARMINE_1_09);
        assert_eq!(c.shift_to_depth, ShiftToDepthParams::REFERENCE);
    }

    #[test]
    fn write_then_parse_round_trips() {
        let mut c = parse(GOLEM).unwrap();
        c.shift_to_depth.zero_plane_pixel_size = 0.1042;
        c.shift_to_depth.max_cutoff = 40_000;
        let mut text: heapless::String<1024> = heapless::String::new();
        write(&c, &mut text).unwrap();
        assert_eq!(parse(&text).unwrap(), c);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(parse("width 640"), Err(CalibError::Syntax { line: 1 }));
        assert_eq!(
            parse("\nfocal = 3"),
            Err(CalibError::UnknownKey { line: 2 })
        );
        assert_eq!(parse("fx = abc"), Err(CalibError::BadValue { line: 1 }));
        assert_eq!(
            parse("fx = 1\nfx = 2"),
            Err(CalibError::DuplicateKey { line: 2 })
        );
        assert_eq!(parse("fx = 1"), Err(CalibError::Missing("width")));
        let negative_f = GOLEM.replace("fx = 573.831", "fx = -1");
        assert_eq!(parse(&negative_f), Err(CalibError::Invalid));
        assert_eq!(parse("[intrinsics"), Err(CalibError::Syntax { line: 1 }));
    }
}
