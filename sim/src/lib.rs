//! # gazegrasp-sim
//!
//! The simulated world every test and evaluation runs on: scenes of a table and
//! objects, a simulated PrimeSense Carmine that ray-casts them, an arm that
//! carries the camera, a DLR/HIT II hand, and the judge that decides on the true
//! geometry whether a grasp lifts the object. Every random draw comes from the
//! trial's seed.
//!
//! Modules: [`mesh`] (closed mesh primitives), [`objects`] (the paper's 14
//! objects), [`scene`] (table + posed meshes, labels, ray casts, pose
//! randomisation), [`mesh_io`] and [`scene_file`] (OBJ/STL and TOML scene
//! files), [`camera`] (the Carmine model), [`camera_device`] and [`arm`] (hal
//! devices on a virtual clock), [`faults`] (fault-injecting device wrappers),
//! [`capture`] (one frame of a view of Ξ).
//!
//! The built-in objects (sizes of the resting pose; see [`objects`]):
//!
//! | name | what | size x × y × z (mm) | wall (mm) | mass (kg) |
//! |---|---|---|---|---|
//! | bowl_small | ceramic bowl, foot ring | 132 × 132 × 55 | 3.5 | 0.25 |
//! | bucket | plastic bucket, wire handle resting on the rim | 175 × 164 × 154 | 2.0 | 0.20 |
//! | chopsticks | a pair of square-section chopsticks, lying | 230 × 23 × 7 | solid | 0.02 |
//! | coke | 330 ml can (full), necked top | 66 × 66 × 115 | solid | 0.35 |
//! | cup1 | plastic drinking cup, no handle | 80 × 80 × 95 | 1.5 | 0.03 |
//! | dustpan | hand dustpan with handle | 220 × 329 × 80 | 2.5 | 0.15 |
//! | glass2 | thin-walled drinking glass, open top | 75 × 75 × 120 | 1.6 | 0.22 |
//! | guttering | half-round gutter section, opening up | 200 × 118 × 60 | 2.0 | 0.12 |
//! | jug | ceramic jug with handle and spout | 168 × 120 × 193 | 3.0 | 0.45 |
//! | mrmuscle | trigger spray bottle (500 ml, full) | 118 × 60 × 268 | solid | 0.55 |
//! | mug1 | ceramic mug with handle | 119 × 82 × 95 | 4.0 | 0.35 |
//! | rennie | small carton (Rennie tablets) | 96 × 55 × 20 | solid | 0.04 |
//! | stand2 | thin phone/display stand: base, back plate, lip | 100 × 90 × 122 | 3.0 | 0.10 |
//! | toothpaste | toothpaste carton | 190 × 45 × 38 | solid | 0.15 |
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod analytic;
pub mod arm;
pub mod camera;
pub mod camera_device;
pub mod capture;
pub mod demo;
pub mod faults;
pub mod grasp_features;
pub mod grasp_lp;
pub mod grasp_plan;
pub mod hand_device;
pub mod judge;
pub mod mesh;
pub mod mesh_io;
pub mod objects;
pub mod scene;
pub mod scene_file;
pub mod threads;
