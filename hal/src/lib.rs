//! # gazegrasp-hal
//!
//! Device traits in the manner of embedded-hal — small, fallible, each error
//! exposing a `kind()` — for the wrist depth camera, the arm, the hand, a clock
//! and the console, and the drivers for the PrimeSense Carmine 1.09 and the
//! DLR/HIT II hand. `#![no_std]`; transports that need an operating system sit
//! behind cargo features.
//!
//! | trait | module | kind enum |
//! |---|---|---|
//! | [`camera::DepthCamera`] | [`camera`] | [`camera::ErrorKind`] |
//! | [`arm::Arm`] | [`arm`] | [`arm::ErrorKind`] |
//! | [`hand::Hand`] | [`hand`] | [`hand::ErrorKind`] |
//! | [`time::Clock`] | [`time`] | [`time::ErrorKind`] |
//! | [`console::Console`] (embedded-io) | [`console`] | `embedded_io::ErrorKind` |
//!
//! Each device module has an `ErrorType` trait (the driver's associated
//! `Error`) and an `Error` trait with `kind()`; the kind enum is itself an
//! error type, so a simple implementation can use it directly. Every trait is
//! implemented for `&mut T`.
//!
//! Drivers (each implements its trait; both are sans-IO in time, taking
//! `now` from the caller):
//! - [`carmine`]: PrimeSense Carmine 1.09 — PS1080 depth formats, the
//!   shift-to-depth table, packet parsing and frame assembly, calibration
//!   files, an encoder and recorder for captures, [`carmine::replay`] for
//!   playing them back, and the libusb transport ([`carmine`]`::usb`).
//! - [`dlr`]: DLR/HIT II hand — its UDP protocol, limits, the 1 kHz cycle
//!   (`DlrHand::cycle(now)`, called by the runner every loop) and the
//!   feedback watchdog.
//!
//! Features: `std` (host clock, the hand's UDP transport, the capture
//! recorder), `usb` (the Carmine's libusb transport; implies `std`; libusb is
//! built from source by rusb's `vendored` feature).
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(any(feature = "std", test))]
extern crate std;

#[macro_use]
mod error;

pub mod arm;
pub mod camera;
pub mod console;
pub mod hand;
pub mod time;

pub mod carmine;
pub mod dlr;
