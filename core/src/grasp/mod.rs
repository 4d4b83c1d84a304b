//! The one-shot dexterous grasp planner: the paper's `findGrasp(Γ, G)` after
//! Kopicki, Detry, Adjigble, Stolkin, Leonardis and Wyatt, "One-shot learning
//! and generation of dexterous grasps for novel objects" (IJRR 2015).
//!
//! - [`demo`]: the demonstration file format (`.ggd`, postcard, versioned,
//!   checksummed).
//! - [`model`]: learning a grasp type from one demonstration — contact model per
//!   link, configuration model ([`GraspModel`]).
//! - [`query`]: query densities Q_L on a new cloud.
//! - [`planner`]: generation by simulated annealing on the product of experts,
//!   two-stage, ranked candidates ([`Planner::plan`]).
//! - [`contacts`]: the chosen grasp's contacts C, τ and F_τ
//!   ([`Planner::describe`]).
//! - [`fork`]: the plan's stages in chunks, for a host's threads ([`Fork`]).
//! - [`hold`]: whether a candidate's contacts on Γ could hold the object up.
//! - [`grid`]: the fixed-capacity spatial grid the planner queries.
//! - [`fastexp`]: the fast `exp` of the kernel sums.
//! - [`occupancy`]: a bitmap of Γ, for where the back of a surface was seen.
//! - [`synthetic`]: analytic surface clouds (box, cylinder, sphere) for
//!   demonstrations and tests.
//!
//! # Use
//!
//! ```ignore
//! let demo = Demonstration::parse(bytes)?;
//! let model: GraspModel = GraspModel::learn(&demo, &LearnConfig::default())?;
//! let mut ws = PlannerWorkspace::new(&mut cloud_entries, &mut query_kernels, &mut query_entries, &mut stage1, &mut occupancy_words);
//! let stats = Planner::default().plan(&model, &cloud, &mut ws, &mut out, &mut rng)?;
//! let best: GraspPlan = planner.describe(&model, &cloud, &out[0], &ContactConfig::default())?;
//! ```

pub mod contacts;
pub mod demo;
pub mod fastexp;
pub mod fork;
pub mod grid;
pub mod hold;
pub mod model;
pub mod occupancy;
pub mod planner;
pub mod query;
pub mod synthetic;

pub use contacts::{CONTACT_CAPACITY, Contact, ContactConfig, GraspPlan};
pub use demo::{DemoError, DemoHeader, Demonstration, GraspType};
pub use fork::{Chunk, FORK_CHUNKS, Fork, Sequential};
pub use model::{
    ConfigModel, ContactKernel, ContactModel, GraspModel, LearnConfig, LearnError, point_frame,
};
pub use planner::{
    Candidate, GraspError, HOLD_FLOOR_KG, HOLD_PENALTY, OCCUPANCY_WORDS, PlanStats, Plane, Planner,
    PlannerConfig, PlannerWorkspace,
};
pub use query::{QueryConfig, QueryDensity, QueryKernel};

#[cfg(test)]
mod tests;
