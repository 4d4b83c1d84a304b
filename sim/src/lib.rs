//! # gazegrasp-sim
//!
//! The simulated world every test and evaluation runs on: scenes of a table and
//! objects, a simulated PrimeSense Carmine that ray-casts them, an arm that
//! carries the camera, a DLR/HIT II hand, and the judge that decides on the true
//! geometry whether a grasp lifts the object. Every random draw comes from the
//! trial's seed.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod analytic;
pub mod camera;
pub mod mesh;
pub mod objects;
pub mod scene;
