//! The shift-to-depth table: converts the PS1080's disparity codes to depth
//! along the optical axis in the core's 100 µm units.
//!
//! The formula is OpenNI2's (DOMAIN.md), with the device's constants:
//!
//! x = (s − PC·CS / PSF) / PC − 0.375;  m = x · ZPPS · PSF;
//! depth = SS · (m · ZPD / (DCL − m) + ZPD)
//!
//! with ZPD the zero-plane distance (mm), ZPPS the zero-plane pixel size (mm),
//! DCL the emitter–CMOS distance (cm, as the device reports it), PC the
//! parameter coefficient, CS the constant shift, PSF the pixel-size factor
//! (1 at full resolution) and SS the shift scale (10 gives 100 µm units).
//! Depths outside (min, max) cut-offs become 0; the value is truncated to an
//! integer as OpenNI2 does. Shift 0 and shifts ≥ 2047 have no depth.

use super::format::MAX_SHIFT;

/// Number of table entries (shifts 0…2047).
pub const TABLE_LEN: usize = MAX_SHIFT as usize + 1;

/// The device constants of the conversion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShiftToDepthParams {
    /// Zero-plane distance ZPD, mm.
    pub zero_plane_distance: f64,
    /// Zero-plane pixel size ZPPS, mm.
    pub zero_plane_pixel_size: f64,
    /// Emitter–CMOS distance DCL (the device's unit, cm).
    pub emitter_dcmos_distance: f64,
    /// Parameter coefficient PC.
    pub param_coeff: u32,
    /// Constant shift CS.
    pub const_shift: u32,
    /// Shift scale SS: 10 for 100 µm output, 1 for mm.
    pub shift_scale: u32,
    /// Pixel-size factor PSF (1 at 640×480, 2 when the device bins 2×2).
    pub pixel_size_factor: u32,
    /// Depths at or below this (output units) become 0.
    pub min_cutoff: u32,
    /// Depths at or above this (output units) become 0; at most 65 535.
    pub max_cutoff: u32,
}

impl ShiftToDepthParams {
    /// The reference (Kinect-class) constants of DOMAIN.md, 100 µm output.
    pub const REFERENCE: ShiftToDepthParams = ShiftToDepthParams {
        zero_plane_distance: 120.0,
        zero_plane_pixel_size: 0.1052,
        emitter_dcmos_distance: 7.5,
        param_coeff: 4,
        const_shift: 200,
        shift_scale: 10,
        pixel_size_factor: 1,
        min_cutoff: 0,
        max_cutoff: 65_535,
    };

    /// True when the constants can produce a table.
    pub fn is_valid(&self) -> bool {
        let finite = self.zero_plane_distance.is_finite()
            && self.zero_plane_pixel_size.is_finite()
            && self.emitter_dcmos_distance.is_finite();
        finite
            && self.zero_plane_distance > 0.0
            && self.zero_plane_pixel_size > 0.0
            && self.param_coeff > 0
            && self.pixel_size_factor > 0
            && self.shift_scale > 0
            && self.min_cutoff < self.max_cutoff
    }

    /// The depth of one shift by the formula, before cut-offs (output units).
    pub fn depth_of(&self, shift: u16) -> f64 {
        let pc = self.param_coeff as f64;
        let psf = self.pixel_size_factor as f64;
        // PC·CS / PSF in integers as OpenNI2 does, but in 64 bits: a
        // calibration file may give constants whose product overflows u32.
        let const_shift = (u64::from(self.param_coeff) * u64::from(self.const_shift)
            / u64::from(self.pixel_size_factor.max(1))) as f64;
        let x = (shift as f64 - const_shift) / pc - 0.375;
        let m = x * self.zero_plane_pixel_size * psf;
        let zpd = self.zero_plane_distance;
        self.shift_scale as f64 * (m * zpd / (self.emitter_dcmos_distance - m) + zpd)
    }
}

impl Default for ShiftToDepthParams {
    fn default() -> Self {
        ShiftToDepthParams::REFERENCE
    }
}

/// The lookup table, 4 KiB.
#[derive(Clone, Debug)]
pub struct ShiftToDepth {
    table: [u16; TABLE_LEN],
}

impl ShiftToDepth {
    /// Builds the table; `None` when the constants are unusable.
    pub fn new(p: &ShiftToDepthParams) -> Option<ShiftToDepth> {
        if !p.is_valid() {
            return None;
        }
        let mut table = [0u16; TABLE_LEN];
        let max = p.max_cutoff.min(65_535) as f64;
        for (s, slot) in table.iter_mut().enumerate().take(TABLE_LEN - 1).skip(1) {
            let d = p.depth_of(s as u16);
            if d > p.min_cutoff as f64 && d < max {
                *slot = d as u16;
            }
        }
        Some(ShiftToDepth { table })
    }

    /// The depth (100 µm units with SS = 10) of a shift; 0 for no depth.
    #[inline]
    pub fn depth(&self, shift: u16) -> u16 {
        self.table.get(shift as usize).copied().unwrap_or(0)
    }

    /// Converts shifts to depths in place.
    pub fn convert_in_place(&self, buf: &mut [u16]) {
        for v in buf {
            *v = self.depth(*v);
        }
    }

    /// Converts `shifts` into `depth` (lengths must match; the shorter wins).
    pub fn convert(&self, shifts: &[u16], depth: &mut [u16]) {
        for (d, s) in depth.iter_mut().zip(shifts) {
            *d = self.depth(*s);
        }
    }

    /// The smallest shift whose depth is at least `units` (for encoders and
    /// simulators turning depth back into shifts); `None` when no shift
    /// reaches it. A binary search.
    pub fn shift_for(&self, units: u16) -> Option<u16> {
        // The valid entries form one run over which depth increases.
        let first = self.table.iter().position(|&d| d != 0)?;
        let run = self.table[first..].iter().take_while(|&&d| d != 0).count();
        let valid = &self.table[first..first + run];
        let i = valid.partition_point(|&d| d < units);
        (i < valid.len()).then_some((first + i) as u16)
    }

    /// The valid range of depths, (nearest, farthest), output units.
    pub fn depth_range(&self) -> Option<(u16, u16)> {
        let first = self.table.iter().position(|&d| d != 0)?;
        let run = self.table[first..].iter().take_while(|&&d| d != 0).count();
        Some((self.table[first], self.table[first + run - 1]))
    }

    /// The table itself.
    pub fn table(&self) -> &[u16; TABLE_LEN] {
        &self.table
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_constants_do_not_overflow() {
        // Found by fuzzing the calibration parser: PC = 4·10⁷ with CS = 200
        // overflowed PC·CS in u32 (a panic in debug, a wrong table in
        // release). The product is exact in 64 bits.
        let p = ShiftToDepthParams {
            param_coeff: 40_000_000,
            const_shift: u32::MAX,
            ..ShiftToDepthParams::REFERENCE
        };
        let cs = 40_000_000f64 * u32::MAX as f64;
        let want = |s: f64| {
            let m = ((s - cs) / 40_000_000.0 - 0.375) * 0.1052;
            10.0 * (m * 120.0 / (7.5 - m) + 120.0)
        };
        for s in [1u16, 1000, 2046] {
            let got = p.depth_of(s);
            assert!((got - want(s as f64)).abs() <= 1e-9 * want(s as f64).abs());
        }
        let t = ShiftToDepth::new(&p).unwrap();
        assert!(t.table().iter().all(|&d| d < 65_535));
    }

    #[test]
    fn formula_by_hand() {
        // s = 1000: x = (1000 - 800)/4 - 0.375 = 49.625; m = 5.22055 mm;
        // depth = 10 (m 120 / (7.5 - m) + 120) = 10 (274.83 + 120) ≈ 3948.3.
        let p = ShiftToDepthParams::REFERENCE;
        let d = p.depth_of(1000);
        let m = 49.625 * 0.1052;
        let expect = 10.0 * (m * 120.0 / (7.5 - m) + 120.0);
        assert!((d - expect).abs() < 1e-9);
        assert!((d - 3948.3).abs() < 0.05, "{d}");
        let t = ShiftToDepth::new(&p).unwrap();
        assert_eq!(t.depth(1000), expect as u16);
    }

    #[test]
    fn table_is_monotone_where_valid_and_zero_at_ends() {
        let t = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
        assert_eq!(t.depth(0), 0);
        assert_eq!(t.depth(2047), 0);
        assert_eq!(t.depth(4000), 0);
        let valid: heapless::Vec<u16, 2048> =
            t.table().iter().copied().filter(|&d| d != 0).collect();
        assert!(valid.len() > 100);
        assert!(valid.windows(2).all(|w| w[0] <= w[1]));
        // Past the asymptote m = DCL the formula goes negative: no depth.
        assert_eq!(t.depth(2000), 0);
    }

    #[test]
    fn cutoffs_apply() {
        let mut p = ShiftToDepthParams::REFERENCE;
        p.min_cutoff = 5000;
        p.max_cutoff = 10_000;
        let t = ShiftToDepth::new(&p).unwrap();
        assert!(
            t.table()
                .iter()
                .all(|&d| d == 0 || (d > 5000 && d < 10_000))
        );
        p.param_coeff = 0;
        assert!(ShiftToDepth::new(&p).is_none());
    }

    #[test]
    fn shift_for_inverts_the_table() {
        let t = ShiftToDepth::new(&ShiftToDepthParams::REFERENCE).unwrap();
        for units in [4000u16, 7500, 12_000, 20_000] {
            let s = t.shift_for(units).unwrap();
            assert!(t.depth(s) >= units);
            assert!(t.depth(s - 1) < units || t.depth(s - 1) == 0);
        }
    }
}
