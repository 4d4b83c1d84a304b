//! One module per subcommand.
pub mod bench;
pub mod bench_grasp;
pub mod bench_nbv;
pub mod bench_perception;
pub mod cloud;
pub mod compare;
pub mod console;
pub mod demo;
pub mod eval;
pub mod grasp;
#[cfg(feature = "hw")]
pub mod hw;
pub mod map;
pub mod run;
pub mod scan;
pub mod scenes;
