//! Library side of the `gazegrasp` firmware: the runner loop that wires hal
//! devices to the core controller, shared by the binary and the end-to-end
//! tests.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod compare;
pub mod console;
pub mod eval;
#[cfg(feature = "hw")]
pub mod hw;
pub mod runner;
pub mod trial;
