//! The phases of Algorithm 5 ("Grasp Driven Active Sense") as one enum.
//!
//! ```text
//!            ┌──────────── Reject (T ← T − {τ*}) ◀─────────┐
//!            ▼                                             │ p ≥ α
//!   Explore ⇄ ContactNbv ──CHECKSTOP──▶ Safety ──u2 ≤ β──▶ decide ──p < α──▶ Execute ──▶ Done
//!   (Alg 1, view by Alg 2: head, u1 or u2)  (Alg 3/4)
//! ```
//! `Explore` is phase 1 while no grasp is known (Ω = ∅: information-gain views,
//! Eq 14), or the latest is predicted to slip (`Config::hold_verdict`);
//! `ContactNbv` is phase 1 once a grasp is known (contact views, Eq 6).
//! Any phase can end in `Failed(reason)`.

/// Why a trial ended without a grasp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum FailReason {
    /// No grasp was found before the view limit (|V| ≥ max views, T = ∅).
    NoGrasp,
    /// Every candidate view has been visited and no decision could be made.
    NoViewsLeft,
    /// Every trajectory in T was rejected as unsafe (p ≥ α), or the limit on
    /// reject cycles was reached.
    AllRejected,
    /// The camera failed or timed out more often than the retry limit.
    CameraFault,
    /// The arm failed to reach a view or timed out more often than the limit.
    ArmFault,
    /// A device reported an error while a trajectory was executing; the
    /// controller commanded a stop.
    ExecutionFault,
    /// Execution did not finish before its deadline; the controller commanded a
    /// stop.
    ExecutionTimeout,
    /// A fixed-capacity store (map, cloud, candidates) ran out of room in a way
    /// that left no safe way forward.
    Capacity,
    /// The computation backend failed (invalid frame, numerical failure).
    Backend,
    /// An operator stopped the trial from the console.
    Stopped,
}

impl FailReason {
    /// A short lower-case name, used in the console and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            FailReason::NoGrasp => "no_grasp",
            FailReason::NoViewsLeft => "no_views_left",
            FailReason::AllRejected => "all_rejected",
            FailReason::CameraFault => "camera_fault",
            FailReason::ArmFault => "arm_fault",
            FailReason::ExecutionFault => "execution_fault",
            FailReason::ExecutionTimeout => "execution_timeout",
            FailReason::Capacity => "capacity",
            FailReason::Backend => "backend",
            FailReason::Stopped => "stopped",
        }
    }
}

impl core::fmt::Display for FailReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The controller's phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    /// Phase 1 without a grasp: information-gain views over Λ_object (Eq 14).
    /// The trial starts here with the fixed first view head(Ξ).
    Explore,
    /// Phase 1 with a grasp: contact-based views (Eq 6).
    ContactNbv,
    /// Phase 2: safety views over the voxels Λc swept by τ* (Eq 17).
    Safety,
    /// τ* has p_collision < α and is being executed.
    Execute,
    /// τ* was judged unsafe; it is removed from T and planning cycles back to
    /// phase 1. Transient: the next step leaves it.
    Reject,
    /// The grasp was executed.
    Done,
    /// The trial ended without a grasp.
    Failed(FailReason),
}

impl Phase {
    /// The phase's name as the console prints it (`Explore`, `Failed`, …).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Explore => "Explore",
            Phase::ContactNbv => "ContactNbv",
            Phase::Safety => "Safety",
            Phase::Execute => "Execute",
            Phase::Reject => "Reject",
            Phase::Done => "Done",
            Phase::Failed(_) => "Failed",
        }
    }

    /// True for `Done` and `Failed`.
    pub fn is_terminal(self) -> bool {
        matches!(self, Phase::Done | Phase::Failed(_))
    }

    /// True for the phase-1 states (Algorithm 1).
    pub fn is_phase1(self) -> bool {
        matches!(self, Phase::Explore | Phase::ContactNbv)
    }
}

impl core::fmt::Display for Phase {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Phase::Failed(r) => write!(f, "Failed({r})"),
            p => f.write_str(p.name()),
        }
    }
}
