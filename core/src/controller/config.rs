//! Controller configuration: the thresholds α and β, the view limits and the
//! view-selection strategy. None of these are constants of the method.

use core::time::Duration;

/// How views are chosen.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Strategy {
    /// The paper's method: contact-based views when a grasp is known (Eq 6),
    /// information gain otherwise (Eq 14), then safety views (Eq 17).
    Nbv,
    /// The paper's baseline: every selection (Alg 2 and Alg 4) replaced by a
    /// uniform draw from Ξ − V. With a budget, phase 1 takes at least
    /// `phase1` views (more only while no grasp is known) and phase 2 exactly
    /// `phase2` (the numbers the nbv strategy used on the same trial), and
    /// then τ* is executed whatever its p_collision: the budget leaves no
    /// views to cycle back with. Without a budget, the nbv stop rules and α
    /// apply.
    Random {
        /// Optional per-phase view budget.
        budget: Option<ViewBudget>,
    },
    /// Full reconstruction, Kopicki et al.'s planner alone (the paper's
    /// [12], 7 views): a fixed spread of `views` views, then one plan on Γ
    /// of them all, executed whatever its p(τ|Λ) (reported; that planner
    /// has no collision test). No safety phase. An evaluation baseline: it
    /// does not keep the α guarantee.
    Full {
        /// Number of views before planning.
        views: u8,
    },
    /// One view (head(Ξ)), then one plan, executed whatever its p(τ|Λ), as
    /// [`Strategy::Full`]: the planner alone on a single view. An
    /// evaluation baseline: it does not keep the α guarantee.
    Single,
    /// An ablation of the contact phase: phase-1 views drawn uniformly from
    /// Ξ − V after head(Ξ), in place of Alg 2's argmax of u1 or Eq 14, under
    /// nbv's CHECKSTOP and without a budget; then nbv's own safety phase
    /// (Alg 4 and β), α test and reject cycles. Against nbv it measures what
    /// the contact-based views are worth once the path is made safe; against
    /// the random baseline, what the safety phase is worth.
    SafetyOnly,
}

impl Strategy {
    /// Name used on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Strategy::Nbv => "nbv",
            Strategy::Random { .. } => "random",
            Strategy::Full { .. } => "full",
            Strategy::Single => "single",
            Strategy::SafetyOnly => "safety_only",
        }
    }
}

/// Views per phase, for the random baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ViewBudget {
    /// Phase-1 views (Algorithm 1), over the whole trial.
    pub phase1: u8,
    /// Phase-2 (safety) views, over the whole trial.
    pub phase2: u8,
}

/// Controller configuration.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Config {
    /// α: a trajectory executes only when p_collision < α. 0.1 by default.
    /// p counts an unseen voxel of the path as 0.5, so α ≤ 0.5 executes
    /// only paths every voxel of which some view has seen, and 0.9 also
    /// those with up to three unseen voxels: over twenty evaluation seeds
    /// 0.9 took 4.13 grasp views against 4.73, for nbv 555 lifts of 1 120
    /// against 559 and 8 collisions against 4 (README, "Calibration").
    pub alpha: f32,
    /// β: safety exploration stops when the chosen view's u2 ≤ β. 0.01 by
    /// default since 2026-12-22: the most lifts of the α/β sweep within the
    /// 5-grasp-view budget (nbv 34 of 56 against 31 at 0.05, seed 1; 0.002
    /// lifts 37 but takes 5.10 grasp views) and no worse over three seeds
    /// with both strategies (README, "Calibration").
    pub beta: f32,
    /// CHECKSTOP's minimum number of views before a grasp may be fixed (2).
    pub min_views: u8,
    /// CHECKSTOP's view limit: phase 1 stops at |V| ≥ this (7).
    pub max_views: u8,
    /// Upper bound on safety views per safety phase (a guard; the paper's stop
    /// rule is β).
    pub max_safety_views: u8,
    /// Upper bound on reject cycles before the trial fails (7 since
    /// 2026-12-23; 4 before: over five evaluation seeds, 4 of the 9 nbv
    /// trials that ran out of cycles lift with the three more, 4 slip and 1
    /// still runs out; firmware/EVALUATION.md).
    pub max_rejections: u8,
    /// Use the grasp planner's hold verdict ([`Backend::predicted_to_hold`]),
    /// where it gives one: a grasp predicted to slip is no Ω for the next
    /// view, which is then chosen by information gain as when no grasp is
    /// found (rather than aimed by Alg 2 at contacts not expected to hold),
    /// and τ* is the argmax of κ among the grasps of T predicted to hold,
    /// over all of T only when none is — the middle ground between the
    /// safest path and a good grip that the paper's results (Sec. IV-B)
    /// leave to future work. Off by default, the controller is the paper's
    /// Alg 1 and 5 as written: on, over seven evaluation seeds nbv lifted
    /// 195 of 392 trials against 199 and random 153 against 151, a gap of
    /// 10.7 points against 12.2 (firmware/EVALUATION.md, 2026-12-24).
    ///
    /// [`Backend::predicted_to_hold`]: super::Backend::predicted_to_hold
    pub hold_verdict: bool,
    /// The view-selection strategy.
    pub strategy: Strategy,
    /// Retries of a failed or timed-out camera capture or arm move.
    pub device_retries: u8,
    /// Deadline for the arm to reach a view.
    pub move_timeout: Duration,
    /// Deadline for a frame after a capture command.
    pub capture_timeout: Duration,
    /// Deadline for a trajectory to finish.
    pub execute_timeout: Duration,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            alpha: 0.1,
            beta: 0.01,
            min_views: 2,
            max_views: 7,
            max_safety_views: 8,
            max_rejections: 7,
            hold_verdict: false,
            strategy: Strategy::Nbv,
            device_retries: 2,
            move_timeout: Duration::from_secs(20),
            capture_timeout: Duration::from_secs(2),
            execute_timeout: Duration::from_secs(60),
        }
    }
}

/// Rejected configuration values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// α must lie in (0, 1].
    Alpha,
    /// β must be finite and non-negative.
    Beta,
    /// The view limits are inconsistent (need 1 ≤ min_views ≤ max_views).
    ViewLimits,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Alpha => f.write_str("alpha must be in (0, 1]"),
            ConfigError::Beta => f.write_str("beta must be finite and >= 0"),
            ConfigError::ViewLimits => f.write_str("need 1 <= min-views <= max-views"),
        }
    }
}

impl core::error::Error for ConfigError {}

impl Config {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(ConfigError::Alpha);
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return Err(ConfigError::Beta);
        }
        if self.min_views == 0 || self.min_views > self.max_views {
            return Err(ConfigError::ViewLimits);
        }
        Ok(())
    }
}
