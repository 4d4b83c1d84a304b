//! Trace events: one per transition of the state machine.
//!
//! A trace is the controller's whole observable behaviour — phase, chosen view,
//! utility, p_collision, reason — and is what golden tests compare. Events are
//! plain `Copy` data with serde derives; [`TraceEvent::encode`] writes one to a
//! fixed-size postcard buffer of [`TraceEvent::MAX_ENCODED`] bytes, so a
//! firmware can stream them over a serial line without a heap.

use super::backend::{GraspId, ViewId};
use super::phase::{FailReason, Phase};

/// Which rule picked a view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ViewRule {
    /// head(Ξ), the fixed first view (Alg 2, |V| = 0).
    Head,
    /// argmax u1 (Eq 6).
    Contact,
    /// argmax u2 over Λ_object (Eq 14).
    Gain,
    /// argmax u2 over the visible part of Λc (Eq 17).
    Safety,
    /// Uniform over Ξ − V (the random baseline; the phase-1 views of the
    /// safety-only ablation).
    Random,
    /// The fixed spread of the full-reconstruction baseline.
    Fixed,
}

impl ViewRule {
    /// Lower-case name for JSON and the console.
    pub fn as_str(self) -> &'static str {
        match self {
            ViewRule::Head => "head",
            ViewRule::Contact => "contact",
            ViewRule::Gain => "gain",
            ViewRule::Safety => "safety",
            ViewRule::Random => "random",
            ViewRule::Fixed => "fixed",
        }
    }
}

/// Which device a fault came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Device {
    /// The wrist depth camera.
    Camera,
    /// The arm carrying the camera and the hand.
    Arm,
    /// The hand.
    Hand,
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Event {
    /// A trial started (after construction or `reset`).
    Started {
        /// The controller's seed.
        seed: u64,
    },
    /// A view was chosen and the camera sent to it.
    ViewChosen {
        /// The view.
        view: ViewId,
        /// The rule that chose it.
        rule: ViewRule,
        /// Its utility under that rule (u1, u2, or 0 for head/random/fixed).
        utility: f32,
    },
    /// A frame from `view` was merged into Γ and Λ.
    Integrated {
        /// The view.
        view: ViewId,
        /// Object points segmented from the frame.
        object_points: u32,
        /// |Γ| after the merge.
        cloud_points: u32,
        /// Part of the frame was dropped because a store was full.
        degraded: bool,
    },
    /// findGrasp found a grasp; it joined T.
    GraspFound {
        /// Its handle.
        grasp: GraspId,
        /// The planner's score.
        score: f32,
        /// |Ω|.
        contacts: u16,
    },
    /// findGrasp found nothing (Ω = ∅).
    NoGrasp,
    /// Phase 1 stopped (CHECKSTOP) and τ* = argmin p(τ|Λ) over T was chosen.
    Chosen {
        /// τ*.
        grasp: GraspId,
        /// p(τ*|Λ) at that moment.
        p_collision: f32,
    },
    /// Safety exploration stopped: the last chosen view's u2 was ≤ β, the
    /// budget was spent, or no views were left.
    SafetyStopped {
        /// The last safety value.
        value: f32,
    },
    /// The final decision on τ*: execute when p < α.
    Decision {
        /// τ*.
        grasp: GraspId,
        /// p_collision of Eq 15.
        p_collision: f32,
        /// True when p < α.
        execute: bool,
    },
    /// τ* was removed from T; planning cycles back.
    Rejected {
        /// The removed trajectory.
        grasp: GraspId,
        /// Reject cycles so far.
        rejections: u8,
    },
    /// A device fault; the action is retried when `retry` is true.
    Fault {
        /// Which device.
        device: Device,
        /// Whether the controller retries.
        retry: bool,
    },
    /// A view could not be reached and is excluded from Ξ for this trial.
    ViewUnreachable {
        /// The view.
        view: ViewId,
    },
    /// The chosen trajectory was executed.
    Executed {
        /// τ*.
        grasp: GraspId,
    },
    /// The trial failed.
    Failed {
        /// Why.
        reason: FailReason,
    },
}

/// One trace record.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TraceEvent {
    /// Sequence number from 0 for each trial.
    pub seq: u32,
    /// The `now` of the call that produced it, µs.
    pub t_us: u64,
    /// The phase after the event.
    pub phase: Phase,
    /// |V| after the event.
    pub views: u8,
    /// |T| after the event.
    pub trajectories: u8,
    /// What happened.
    pub event: Event,
}

/// Errors encoding or decoding a trace event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceCodecError {
    /// The buffer is too small (encode) or the bytes are not an event (decode).
    Codec,
}

impl core::fmt::Display for TraceCodecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("trace event codec error")
    }
}

impl core::error::Error for TraceCodecError {}

impl TraceEvent {
    /// Upper bound on the postcard encoding of any event.
    pub const MAX_ENCODED: usize = 48;

    /// Encodes into `buf` with postcard; returns the bytes used.
    pub fn encode<'b>(
        &self,
        buf: &'b mut [u8; Self::MAX_ENCODED],
    ) -> Result<&'b mut [u8], TraceCodecError> {
        postcard::to_slice(self, buf).map_err(|_| TraceCodecError::Codec)
    }

    /// Decodes one event.
    pub fn decode(bytes: &[u8]) -> Result<TraceEvent, TraceCodecError> {
        postcard::from_bytes(bytes).map_err(|_| TraceCodecError::Codec)
    }
}
