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
//! - [`rng`]: the seeded PRNG every random draw comes from.
//! - [`camera`]: pinhole intrinsics with Brown–Conrady distortion.
//! - [`depth`]: depth images in 100 µm units, as the Carmine delivers them.
//! - [`octree`]: the occupancy octree Λ (OctoMap-compatible), its integrators and `.bt` I/O.
//! - [`surface`]: surface points of the object cloud Γ (position, normal, k1, k2).
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod camera;
pub mod depth;
pub mod math;
pub mod octree;
pub mod rng;
pub mod surface;
