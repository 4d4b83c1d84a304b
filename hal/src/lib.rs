//! # gazegrasp-hal
//!
//! Device traits in the manner of embedded-hal — small, fallible, each error
//! exposing a `kind()` — for the wrist depth camera, the arm, the hand, a clock
//! and the console, and the drivers for the PrimeSense Carmine 1.09 and the
//! DLR/HIT II hand. `#![no_std]`; transports that need an operating system sit
//! behind cargo features.
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "std")]
extern crate std;
