//! The log-odds occupancy model of OctoMap (Hornung et al. 2013) and the
//! per-voxel Bernoulli entropy of the paper's Eq (7).
//!
//! Each voxel holds `l = log(p / (1 − p))`. A hit adds `logodds(p_hit)`, a miss
//! adds `logodds(p_miss)`; the result is clamped to
//! `[logodds(clamp_min), logodds(clamp_max)]`. A voxel is occupied when
//! `l ≥ logodds(occupancy_threshold)` — OctoMap's `isNodeOccupied`, so that a
//! map exported by gazegrasp classifies every voxel as OctoMap would (with the
//! default threshold 0.5 this is "above 0.5" for every reachable value except
//! an exact 0.5). All log-odds are `f32`, computed from `f64` probabilities as
//! OctoMap's `logodds()` does.

/// Errors in the occupancy parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// A probability is not strictly between 0 and 1.
    ProbabilityOutOfRange,
    /// The clamping bounds are reversed.
    ClampingReversed,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ParamError::ProbabilityOutOfRange => {
                f.write_str("occupancy probabilities must lie strictly between 0 and 1")
            }
            ParamError::ClampingReversed => f.write_str("clamping minimum exceeds the maximum"),
        }
    }
}

impl core::error::Error for ParamError {}

/// Sensor-model probabilities, OctoMap's defaults by [`Default`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OccupancyParams {
    /// Probability that a voxel holding a ray's endpoint is occupied (0.7).
    pub prob_hit: f64,
    /// Probability that a voxel a ray passes through is occupied (0.4).
    pub prob_miss: f64,
    /// Lower clamping bound as a probability (0.1192).
    pub clamp_min: f64,
    /// Upper clamping bound as a probability (0.971).
    pub clamp_max: f64,
    /// Occupancy threshold as a probability (0.5).
    pub occupancy_threshold: f64,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        OccupancyParams {
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamp_min: 0.1192,
            clamp_max: 0.971,
            occupancy_threshold: 0.5,
        }
    }
}

/// OctoMap's `logodds(p)`: `log(p / (1 − p))` in `f64`, rounded to `f32`.
pub fn logodds(p: f64) -> f32 {
    libm::log(p / (1.0 - p)) as f32
}

/// OctoMap's `probability(l)`: `1 − 1 / (1 + exp(l))`.
pub fn probability(l: f32) -> f32 {
    (1.0 - 1.0 / (1.0 + libm::exp(f64::from(l)))) as f32
}

/// Entropy in nats of a Bernoulli variable with `P(occupied) = p` — the
/// paper's Eq (7), `H = −p log p − (1 − p) log(1 − p)`. 0 at p ∈ {0, 1},
/// ln 2 at p = 0.5 (an unknown voxel); values outside [0, 1] or NaN give 0.
pub fn bernoulli_entropy(p: f32) -> f32 {
    if !(p > 0.0 && p < 1.0) {
        return 0.0;
    }
    let q = 1.0 - p;
    -(p * libm::logf(p)) - q * libm::logf(q)
}

/// The log-odds form of [`OccupancyParams`], as the tree uses it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogOddsModel {
    /// Added on a hit, `logodds(prob_hit)` (≈ 0.847).
    pub hit: f32,
    /// Added on a miss, `logodds(prob_miss)` (≈ −0.405).
    pub miss: f32,
    /// Lower clamp, `logodds(clamp_min)` (≈ −2.0).
    pub min: f32,
    /// Upper clamp, `logodds(clamp_max)` (≈ 3.511).
    pub max: f32,
    /// Occupied when `l ≥ occupied`, `logodds(occupancy_threshold)` (0).
    pub occupied: f32,
}

impl LogOddsModel {
    /// Validates the probabilities and converts them.
    pub fn new(p: &OccupancyParams) -> Result<LogOddsModel, ParamError> {
        let ok = |x: f64| x > 0.0 && x < 1.0;
        if !(ok(p.prob_hit)
            && ok(p.prob_miss)
            && ok(p.clamp_min)
            && ok(p.clamp_max)
            && ok(p.occupancy_threshold))
        {
            return Err(ParamError::ProbabilityOutOfRange);
        }
        if !(p.clamp_min <= p.clamp_max) {
            return Err(ParamError::ClampingReversed);
        }
        let m = LogOddsModel {
            hit: logodds(p.prob_hit),
            miss: logodds(p.prob_miss),
            min: logodds(p.clamp_min),
            max: logodds(p.clamp_max),
            occupied: logodds(p.occupancy_threshold),
        };
        let all_finite = [m.hit, m.miss, m.min, m.max, m.occupied]
            .iter()
            .all(|v| v.is_finite());
        if !all_finite {
            return Err(ParamError::ProbabilityOutOfRange);
        }
        Ok(m)
    }

    /// OctoMap's `updateNode` on one voxel: `old` is `None` for a voxel not yet
    /// in the map (a new node starts at 0). A known voxel already at the bound
    /// in the update's direction is left as it is (OctoMap's early abort);
    /// otherwise `old + delta` is clamped.
    #[inline]
    pub fn update(&self, old: Option<f32>, delta: f32) -> f32 {
        let v = match old {
            None => 0.0,
            Some(v) => {
                if (delta >= 0.0 && v >= self.max) || (delta <= 0.0 && v <= self.min) {
                    return v;
                }
                v
            }
        };
        self.clamp(v + delta)
    }

    /// Clamps a log-odds value to `[min, max]` (NaN becomes `min`).
    #[inline]
    pub fn clamp(&self, v: f32) -> f32 {
        if !(v >= self.min) {
            self.min
        } else if v > self.max {
            self.max
        } else {
            v
        }
    }

    /// OctoMap's `isNodeOccupied`.
    #[inline]
    pub fn is_occupied(&self, l: f32) -> bool {
        l >= self.occupied
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_give_octomap_log_odds() {
        let m = LogOddsModel::new(&OccupancyParams::default()).unwrap();
        assert!((m.hit - 0.847_298).abs() < 1e-5);
        assert!((m.miss + 0.405_465).abs() < 1e-5);
        assert!((m.min + 2.000_028).abs() < 1e-5);
        assert!((m.max - 3.511_031).abs() < 1e-5);
        assert_eq!(m.occupied, 0.0);
    }

    #[test]
    fn updates_accumulate_and_clamp() {
        let m = LogOddsModel::new(&OccupancyParams::default()).unwrap();
        let mut l = m.update(None, m.hit);
        assert_eq!(l, m.hit);
        for _ in 0..10 {
            l = m.update(Some(l), m.hit);
        }
        assert_eq!(l, m.max);
        // One miss leaves the maximum, below it again.
        let after = m.update(Some(l), m.miss);
        assert_eq!(after, m.max + m.miss);
        let mut f = m.update(None, m.miss);
        assert_eq!(f, m.miss);
        for _ in 0..10 {
            f = m.update(Some(f), m.miss);
        }
        assert_eq!(f, m.min);
        assert!(!m.is_occupied(f));
        assert!(m.is_occupied(m.hit));
        // Hit then miss: 0.847 - 0.405 > 0, occupied.
        assert!(m.is_occupied(m.update(Some(m.hit), m.miss)));
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let p = OccupancyParams {
            prob_hit: 1.0,
            ..Default::default()
        };
        assert_eq!(
            LogOddsModel::new(&p),
            Err(ParamError::ProbabilityOutOfRange)
        );
        let p = OccupancyParams {
            clamp_min: 0.99,
            ..Default::default()
        };
        assert_eq!(LogOddsModel::new(&p), Err(ParamError::ClampingReversed));
        let p = OccupancyParams {
            prob_miss: f64::NAN,
            ..Default::default()
        };
        assert!(LogOddsModel::new(&p).is_err());
    }

    #[test]
    fn entropy_is_bernoulli() {
        assert_eq!(bernoulli_entropy(0.0), 0.0);
        assert_eq!(bernoulli_entropy(1.0), 0.0);
        assert_eq!(bernoulli_entropy(f32::NAN), 0.0);
        assert!((bernoulli_entropy(0.5) - core::f32::consts::LN_2).abs() < 1e-6);
        let p = 0.2f32;
        let want = -(0.2f64 * 0.2f64.ln()) - 0.8 * 0.8f64.ln();
        assert!((f64::from(bernoulli_entropy(p)) - want).abs() < 1e-6);
        assert!((bernoulli_entropy(0.3) - bernoulli_entropy(0.7)).abs() < 1e-6);
        assert!((probability(0.0) - 0.5).abs() < 1e-7);
        assert!((probability(logodds(0.7)) - 0.7).abs() < 1e-6);
    }
}
