//! The 256-bit vector path of the hot lane loops, chosen at run time.
//!
//! The query densities' kernel sums ([`crate::grasp::QueryDensity::density`])
//! run over blocks of eight lanes. The x86-64 baseline has 128-bit vectors
//! only; on a processor with AVX2 (checked with CPUID, and with XGETBV that
//! the operating system saves the 256-bit registers) the same loops are also
//! compiled for AVX2 and used instead. Only AVX2 is enabled, not FMA: every
//! lane does the same IEEE operations in the same order either way, so the
//! results are the same bit for bit (tested:
//! `grasp::tests::the_vector_path_gives_the_same_densities_bit_for_bit`;
//! the golden traces are unchanged). The projective map integration's voxel
//! pass (`octree::projective`) takes the path too, testing a ray against a
//! node's eight children in one 8-lane pass (the same sets as the baseline's
//! walk, tested there). On other targets there is one path and these
//! functions report it off.

#[cfg(target_arch = "x86_64")]
use core::sync::atomic::{AtomicU8, Ordering};

/// Not yet probed.
#[cfg(target_arch = "x86_64")]
const UNKNOWN: u8 = 0;
/// Probed: not available, or turned off.
#[cfg(target_arch = "x86_64")]
const OFF: u8 = 1;
/// Probed and available, in use.
#[cfg(target_arch = "x86_64")]
const ON: u8 = 2;

#[cfg(target_arch = "x86_64")]
static STATE: AtomicU8 = AtomicU8::new(UNKNOWN);

/// Whether this processor and operating system support the AVX2 path.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        probe()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the AVX2 path is in use (by default it is wherever it is
/// available).
#[inline]
pub fn enabled() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        match STATE.load(Ordering::Relaxed) {
            ON => true,
            OFF => false,
            _ => {
                let on = probe();
                STATE.store(if on { ON } else { OFF }, Ordering::Relaxed);
                on
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Turns the AVX2 path on (only where it is available) or off, for every
/// thread; returns whether it is now in use. The results do not depend on it.
pub fn set_enabled(on: bool) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        let on = on && probe();
        STATE.store(if on { ON } else { OFF }, Ordering::Relaxed);
        on
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = on;
        false
    }
}

/// CPUID leaf 1 ECX: OSXSAVE (bit 27) and AVX (bit 28); XCR0 bits 1 and 2
/// (SSE and AVX state saved by the OS); CPUID leaf 7 EBX bit 5: AVX2.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[allow(unused_unsafe)] // `__cpuid` is an unsafe fn before Rust 1.87
fn probe() -> bool {
    use core::arch::x86_64::{__cpuid, __cpuid_count};
    // SAFETY: CPUID exists on every x86-64 processor.
    let leaf0 = unsafe { __cpuid(0) };
    if leaf0.eax < 7 {
        return false;
    }
    // SAFETY: as above; leaves 1 and 7 exist (the maximum leaf is ≥ 7).
    let (leaf1, leaf7) = unsafe { (__cpuid(1), __cpuid_count(7, 0)) };
    let osxsave = leaf1.ecx & (1 << 27) != 0;
    let avx = leaf1.ecx & (1 << 28) != 0;
    let avx2 = leaf7.ebx & (1 << 5) != 0;
    if !(osxsave && avx && avx2) {
        return false;
    }
    // SAFETY: OSXSAVE set means the OS enabled XSAVE, so XGETBV is valid.
    let xcr0 = unsafe { xcr0() };
    xcr0 & 0b110 == 0b110
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "xsave")]
unsafe fn xcr0() -> u64 {
    // SAFETY: the caller checked OSXSAVE.
    unsafe { core::arch::x86_64::_xgetbv(0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_turns_off_and_on_only_where_available() {
        // Other tests may run meanwhile; they give the same results on
        // either path, so toggling here cannot disturb them.
        assert!(!set_enabled(false));
        assert!(!enabled());
        assert_eq!(set_enabled(true), available());
        assert_eq!(enabled(), available());
        #[cfg(not(target_arch = "x86_64"))]
        assert!(!available());
    }
}
