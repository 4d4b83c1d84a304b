//! A fast `exp` for the planner's kernel sums (query densities, curvature
//! matching), where a relative error of a few 10⁻⁷ is far below the noise of a
//! sampled density.
//!
//! Range reduction `eˣ = 2ⁿ · 2ᶠ` with `n = round(x·log₂e)`, `f ∈ [−½, ½]`
//! (from `x − n·ln 2` in two parts, after Cody and Waite);
//! `2ᶠ` by a degree-5 polynomial fitted (weighted least squares on Chebyshev
//! nodes) for relative error, with the constant term fixed at 1 (so e⁰ = 1
//! exactly), measured at ≤ 1.8·10⁻⁷ in f32 arithmetic; `2ⁿ` by writing the
//! exponent bits. The rounding uses the add-and-subtract of
//! 1.5·2²³ (exact IEEE round-to-nearest), so the result is the same on every
//! target, bit for bit.

/// 1.5 · 2²³: adding and subtracting it rounds an f32 of magnitude < 2²² to
/// the nearest integer.
const ROUND: f32 = 12_582_912.0;

/// ln 2 to 16 bits (n · LN2_HI is exact for |n| < 2⁸).
const LN2_HI: f32 = 0.693_145_75;
/// ln 2 − LN2_HI.
const LN2_LO: f32 = 1.428_606_8e-6;

/// `eˣ` with relative error below 3·10⁻⁷ for x ∈ [−87, 88]; 0 below −87 (and
/// for −∞), +∞ above 88, NaN for NaN.
#[inline]
pub fn exp(x: f32) -> f32 {
    if !(x >= -87.0) {
        return if x.is_nan() { x } else { 0.0 };
    }
    if x > 88.0 {
        return f32::INFINITY;
    }
    let n = (x * core::f32::consts::LOG2_E + ROUND) - ROUND;
    // f = x·log₂e − n, from x − n·ln 2 in two parts (Cody–Waite: n·LN2_HI is
    // exact), so large |x| keep their precision.
    let f = ((x - n * LN2_HI) - n * LN2_LO) * core::f32::consts::LOG2_E;
    let p = 1.0
        + f * (0.693_146_9
            + f * (0.240_222_38 + f * (0.055_508_93 + f * (0.009_671_698 + f * 0.001_321_867_2))));
    // n ∈ [−126, 127]: a normal power of two.
    let bits = ((n as i32 + 127) as u32) << 23;
    p * f32::from_bits(bits)
}

/// [`exp`] without branches, for lane loops: the argument is clamped to
/// [−87, 88] first (NaN to −87), then the same arithmetic, so for x in that
/// range the result is [`exp`]'s bit for bit.
#[inline(always)]
pub fn exp_lane(x: f32) -> f32 {
    // Not `clamp`: that keeps NaN, and NaN must not reach the exponent bits.
    #[allow(clippy::manual_clamp)]
    let x = x.max(-87.0).min(88.0);
    let t = x * core::f32::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let f = ((x - n * LN2_HI) - n * LN2_LO) * core::f32::consts::LOG2_E;
    let p = 1.0
        + f * (0.693_146_9
            + f * (0.240_222_38 + f * (0.055_508_93 + f * (0.009_671_698 + f * 0.001_321_867_2))));
    // t = 1.5·2²³ + n with n ∈ [−126, 127] holds n in its low mantissa bits
    // (its ulp is 1): the exponent bits of 2ⁿ in integer arithmetic, which
    // vectorises, where `n as i32` (saturating) would not.
    let bits = t.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127) << 23;
    p * f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_libm_to_a_few_ulps() {
        let mut worst: f32 = 0.0;
        let mut x = -87.0f32;
        while x < 88.0 {
            let want = libm::expf(x);
            let got = exp(x);
            let e = ((got - want) / want).abs();
            worst = worst.max(e);
            x += 0.001_37;
        }
        assert!(worst < 3e-7, "{worst}");
        // The lane version agrees bit for bit inside its range and clamps.
        let mut x = -87.0f32;
        while x < 88.0 {
            assert_eq!(exp_lane(x).to_bits(), exp(x).to_bits(), "{x}");
            x += 0.0731;
        }
        assert_eq!(exp_lane(-1e9), exp(-87.0));
        assert_eq!(exp_lane(f32::NAN), exp(-87.0));
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
    }
}
