//! Information-gain prediction for one voxel: Eqs 7–12.
//!
//! A voxel with occupancy probability p has Bernoulli entropy
//! H = −p ln p − (1 − p) ln(1 − p)  (Eq 7). An imaginary measurement o′ —
//! occupied or free with probability ½ each — would move its log-odds by the
//! inverse sensor model L_occ or L_miss (Eqs 8–9), giving p_{|o′} (Eq 10) and
//! the expected entropy H′ = ½ H(p_{|occ}) + ½ H(p_{|free})  (Eq 11). The gain
//! of looking at it is I = H − H′  (Eq 12). Unknown voxels are p = ½.
//!
//! Like the map itself, the predicted log-odds is clamped to the map's
//! clamping bounds: a voxel already at a bound gains nothing from a
//! measurement that would push it further.
//!
//! [`GainTable`] tabulates I over quantised log-odds so the visibility pass
//! reads it with one lookup per voxel.

/// Bernoulli entropy of Eq 7, in nats; 0 at p ∈ {0, 1}.
pub fn entropy(p: f32) -> f32 {
    let h = |x: f32| if x > 0.0 { -x * libm::logf(x) } else { 0.0 };
    if !(p > 0.0 && p < 1.0) {
        return 0.0;
    }
    h(p) + h(1.0 - p)
}

/// Probability from log-odds (Eq 10).
pub fn probability(l: f32) -> f32 {
    1.0 - 1.0 / (1.0 + libm::expf(l))
}

/// Log-odds from probability.
pub fn logodds(p: f32) -> f32 {
    libm::logf(p / (1.0 - p))
}

/// The sensor model the prediction uses.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorModel {
    /// L_occ, log-odds added by a hit (OctoMap: logodds(0.7)).
    pub l_occ: f32,
    /// L_miss, log-odds added by a miss (OctoMap: logodds(0.4)).
    pub l_miss: f32,
    /// Lower clamping bound in log-odds (OctoMap: logodds(0.1192)).
    pub l_min: f32,
    /// Upper clamping bound in log-odds (OctoMap: logodds(0.971)).
    pub l_max: f32,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            l_occ: logodds(0.7),
            l_miss: logodds(0.4),
            l_min: logodds(0.1192),
            l_max: logodds(0.971),
        }
    }
}

impl SensorModel {
    /// Eq 11: expected entropy after one imaginary measurement, p(o′) = ½.
    pub fn predicted_entropy(&self, l: f32) -> f32 {
        let occ = (l + self.l_occ).clamp(self.l_min, self.l_max);
        let free = (l + self.l_miss).clamp(self.l_min, self.l_max);
        0.5 * entropy(probability(occ)) + 0.5 * entropy(probability(free))
    }

    /// Eq 12: I = H − H′ for a voxel at log-odds `l` (use 0 for unknown).
    pub fn gain(&self, l: f32) -> f32 {
        entropy(probability(l)) - self.predicted_entropy(l)
    }
}

/// Quantisation of log-odds in [`GainTable`]: steps per unit log-odds.
pub const GAIN_STEPS_PER_UNIT: f32 = 256.0;
/// Log-odds range covered by [`GainTable`] (beyond it the ends are used).
pub const GAIN_RANGE: f32 = 8.0;
const GAIN_LEN: usize = (2.0 * GAIN_RANGE * GAIN_STEPS_PER_UNIT) as usize + 1;

/// I(l) tabulated over l ∈ [−8, 8] in steps of 1/256.
pub struct GainTable {
    table: [f32; GAIN_LEN],
    unknown: f32,
}

impl GainTable {
    /// Tabulates the gain of `model`.
    pub fn new(model: &SensorModel) -> GainTable {
        let mut table = [0.0; GAIN_LEN];
        for (i, t) in table.iter_mut().enumerate() {
            let l = i as f32 / GAIN_STEPS_PER_UNIT - GAIN_RANGE;
            *t = model.gain(l);
        }
        GainTable {
            table,
            unknown: model.gain(0.0),
        }
    }

    /// I for a known voxel at log-odds `l`.
    pub fn gain(&self, l: f32) -> f32 {
        let x = (l + GAIN_RANGE) * GAIN_STEPS_PER_UNIT + 0.5;
        let i = if x > 0.0 { x as usize } else { 0 };
        self.table[i.min(GAIN_LEN - 1)]
    }

    /// I for an unknown voxel (p = ½).
    pub fn unknown(&self) -> f32 {
        self.unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entropy_of_bernoulli() {
        assert!((entropy(0.5) - core::f32::consts::LN_2).abs() < 1e-6);
        assert_eq!(entropy(0.0), 0.0);
        assert_eq!(entropy(1.0), 0.0);
        assert!((entropy(0.1) - entropy(0.9)).abs() < 1e-6);
        assert_eq!(entropy(f32::NAN), 0.0);
    }

    #[test]
    fn unknown_voxel_gain_hand_computed() {
        let m = SensorModel::default();
        // From p = ½: after a hit p = 0.7, after a miss p = 0.4.
        let h07 = -(0.7f32 * 0.7f32.ln() + 0.3 * 0.3f32.ln());
        let h04 = -(0.4f32 * 0.4f32.ln() + 0.6 * 0.6f32.ln());
        let want = core::f32::consts::LN_2 - 0.5 * (h07 + h04);
        assert!(
            (m.gain(0.0) - want).abs() < 1e-5,
            "{} vs {want}",
            m.gain(0.0)
        );
        assert!(want > 0.0);
    }

    #[test]
    fn clamped_voxels_gain_less_than_unknown_ones() {
        let m = SensorModel::default();
        let free = m.gain(m.l_min);
        let occ = m.gain(m.l_max);
        assert!(free < m.gain(0.0) && occ < m.gain(0.0));
        // At the free bound, a miss changes nothing; only the hit half moves.
        let p_min = probability(m.l_min);
        let want =
            entropy(p_min) - 0.5 * entropy(probability(m.l_min + m.l_occ)) - 0.5 * entropy(p_min);
        assert!((free - want).abs() < 1e-5);
    }

    #[test]
    fn table_matches_direct_computation() {
        let m = SensorModel::default();
        let t = GainTable::new(&m);
        for i in -40..=40 {
            let l = i as f32 * 0.1;
            assert!((t.gain(l) - m.gain(l)).abs() < 2e-3, "l = {l}");
        }
        assert_eq!(t.unknown(), m.gain(0.0));
        // Far outside the range the ends are used, never an out-of-bounds read.
        let _ = t.gain(1e9);
        let _ = t.gain(-1e9);
        let _ = t.gain(f32::NAN);
    }
}
