//! # gazegrasp-core
//!
//! The method of Arruda, Wyatt and Kopicki, "Active vision for dexterous grasping
//! of novel objects" (IROS 2016), as a `#![no_std]` library without a heap.
//!
//! Everything here works on caller-owned, fixed-capacity storage: running out of
//! room is a typed error, never a panic. No module performs I/O or reads a clock;
//! time and randomness (a seeded [`rng::Prng`]) come in as arguments, so the same
//! inputs give the same outputs bit for bit.
//!
//! Module map (the paper's symbols in brackets):
//! - [`math`]: the scalar and geometry types shared by every module.
//! - [`nbv`]: view selection — u1 (Eqs 2–6), u2 (Eqs 7–14), κ and p_collision (Eqs 15–17).
//! - [`rng`]: the seeded PRNG every random draw comes from.
//! - [`snapshot`]: checkpoints — the framed, checksummed image of the whole state.
//! - [`camera`]: pinhole intrinsics with Brown–Conrady distortion.
//! - [`clock`]: the caller-supplied notion of time.
//! - [`controller`]: the phase state machine of Algorithm 5 (sans-IO).
//! - [`console`]: the operator's line protocol, parsed and answered without a heap.
//! - [`depth`]: depth images in 100 µm units, as the Carmine delivers them.
//! - [`octree`]: the occupancy octree Λ (OctoMap-compatible), its integrators and `.bt` I/O.
//! - [`surface`]: surface points of the object cloud Γ (position, normal, k1, k2).
//! - [`grasp`]: the one-shot dexterous grasp planner (findGrasp(Γ, G)): learning
//!   from one demonstration, query densities, annealing, contacts C.
//! - [`views`]: the candidate view set Ξ (34 poses on two hemispheres), `head(Ξ)`.
//! - [`hand`]: the DLR/HIT II hand model, its collision boxes, pads (F_τ) and
//!   the reach-to-grasp trajectory τ.
//! - [`perception`]: depth frame → segmented(γ) → Γ ⊎ segmented(γ) → features.
//! - [`wide`]: the run-time choice of the AVX2 path for the hot lane loops (same results).
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
// No panics outside tests: no unwrap/expect/panic!, and no
// unreachable!/todo!/unimplemented! either (issue 8).
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::unreachable,
        clippy::todo,
        clippy::unimplemented
    )
)]

pub mod active;
pub mod camera;
pub mod clock;
pub mod console;
pub mod controller;
pub mod depth;
pub mod grasp;
pub mod hand;
pub mod math;
pub mod nbv;
pub mod octree;
pub mod perception;
pub mod rng;
pub mod snapshot;
pub mod surface;
pub mod views;
pub mod wide;
