//! The Carmine calibration file parser on arbitrary text.
//!
//! Oracles: no panic; an accepted calibration describes a usable camera (its
//! intrinsics validate, its shift-to-depth constants build a table); and
//! written back out with `calib::write` it parses to the same calibration.
#![no_main]

use gazegrasp_hal::carmine::calib::{parse, write};
use gazegrasp_hal::carmine::shift::ShiftToDepth;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(c) = parse(text) else {
        return;
    };
    assert!(c.intrinsics.validate().is_ok(), "{c:?}");
    assert!(c.shift_to_depth.is_valid(), "{c:?}");
    let table = ShiftToDepth::new(&c.shift_to_depth).expect("valid constants build a table");
    // The table is total: every shift has a depth or none, never a panic.
    assert_eq!(table.depth(u16::MAX), 0);
    let mut out = String::new();
    write(&c, &mut out).expect("writing to a String");
    assert_eq!(parse(&out), Ok(c), "{out}");
});
