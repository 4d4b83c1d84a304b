//! The phase state machine of Algorithm 5 and its supporting types.
//!
//! - [`phase`]: the phases (Explore, ContactNbv, Safety, Execute, Reject, Done,
//!   Failed) and failure reasons;
//! - [`config`]: α, β, view limits, strategy;
//! - [`backend`]: the [`Backend`] trait the controller drives (Γ, Λ, findGrasp,
//!   u1, u2, p_collision) and the view set type;
//! - [`command`]: device commands out, device faults in;
//! - [`trace`]: the fixed-size trace events golden tests compare;
//! - [`machine`]: the sans-IO [`Controller`].

pub mod backend;
pub mod command;
pub mod config;
pub mod machine;
pub mod phase;
pub mod trace;

#[cfg(test)]
mod tests;

pub use backend::{
    Backend, BackendError, FrameReport, GraspId, GraspReport, MAX_VIEWS, MapStats, PlannedFrame,
    Utility, ViewId, ViewMask,
};
pub use command::{Command, DeviceFault};
pub use config::{Config, ConfigError, Strategy, ViewBudget};
pub use machine::{Controller, InputError, State, Summary, Wait};
pub use phase::{FailReason, Phase};
pub use trace::{Device, Event, TraceEvent, ViewRule};
