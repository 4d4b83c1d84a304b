//! The seeded pseudo-random generator behind every random draw in gazegrasp.
//!
//! xoshiro256** (Blackman and Vigna, 2018) seeded through SplitMix64. It is
//! small, fast on 32-bit cores, and — what matters here — fully determined by its
//! seed: the same seed gives the same sequence on every machine and thread count.
//! Sub-streams for independent consumers (a trial's camera noise, its RANSAC, its
//! grasp planner) are derived with [`Prng::derive`], so adding draws in one place
//! never shifts the draws of another.

/// SplitMix64 step: advances `state` and returns the next output.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seeded xoshiro256** generator.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Prng {
    s: [u64; 4],
}

impl Prng {
    /// A generator seeded from one 64-bit value.
    pub fn new(seed: u64) -> Prng {
        let mut st = seed;
        let s = [
            splitmix64(&mut st),
            splitmix64(&mut st),
            splitmix64(&mut st),
            splitmix64(&mut st),
        ];
        Prng { s }
    }

    /// A generator for the sub-stream named by `path` under `seed`, e.g.
    /// `Prng::derive(seed, &[object_id, trial, STREAM_CAMERA])`. Distinct paths
    /// give statistically independent streams.
    pub fn derive(seed: u64, path: &[u64]) -> Prng {
        let mut st = seed;
        let mut h = splitmix64(&mut st);
        for &p in path {
            let mut t = h ^ p.wrapping_mul(0xD6E8_FEB8_6659_FD93);
            h = splitmix64(&mut t);
        }
        Prng::new(h)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    /// Uniform in `[0, 1)` with 24 bits of precision.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in `[0, 1)` with 53 bits of precision.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }

    /// Uniform integer in `0..n` without modulo bias (Lemire's method). Returns 0
    /// when `n == 0`.
    pub fn below(&mut self, n: u32) -> u32 {
        if n == 0 {
            return 0;
        }
        let mut m = (self.next_u32() as u64) * (n as u64);
        let mut low = m as u32;
        if low < n {
            let threshold = n.wrapping_neg() % n;
            while low < threshold {
                m = (self.next_u32() as u64) * (n as u64);
                low = m as u32;
            }
        }
        (m >> 32) as u32
    }

    /// Standard normal draw (Box–Muller; one of the pair is discarded so the
    /// generator carries no hidden cache).
    pub fn normal(&mut self) -> f32 {
        // u1 in (0, 1] so the logarithm is finite.
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        (r * libm::cos(core::f64::consts::TAU * u2)) as f32
    }

    /// Normal draw with mean `mu` and standard deviation `sigma`.
    pub fn gaussian(&mut self, mu: f32, sigma: f32) -> f32 {
        mu + sigma * self.normal()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let mut a = Prng::new(42);
        let mut b = Prng::new(42);
        let mut c = Prng::new(43);
        let xa: [u64; 8] = core::array::from_fn(|_| a.next_u64());
        let xb: [u64; 8] = core::array::from_fn(|_| b.next_u64());
        let xc: [u64; 8] = core::array::from_fn(|_| c.next_u64());
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn derived_streams_differ() {
        let mut a = Prng::derive(7, &[1, 2]);
        let mut b = Prng::derive(7, &[2, 1]);
        let mut c = Prng::derive(7, &[1, 2]);
        let x = a.next_u64();
        assert_ne!(x, b.next_u64());
        assert_eq!(x, c.next_u64());
    }

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut r = Prng::new(1);
        let mut hist = [0u32; 7];
        for _ in 0..70_000 {
            let v = r.below(7);
            assert!(v < 7);
            hist[v as usize] += 1;
        }
        for h in hist {
            assert!((9_500..10_500).contains(&h), "bucket {h}");
        }
        assert_eq!(r.below(0), 0);
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = Prng::new(9);
        let n = 100_000;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let x = r.normal() as f64;
            assert!(x.is_finite());
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }

    #[test]
    fn unit_floats_in_range() {
        let mut r = Prng::new(3);
        for _ in 0..10_000 {
            let f = r.next_f32();
            assert!((0.0..1.0).contains(&f));
            let d = r.next_f64();
            assert!((0.0..1.0).contains(&d));
        }
    }
}
