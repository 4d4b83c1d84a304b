//! One module per subcommand.
pub mod bench_grasp;
pub mod bench_perception;
pub mod demo;
pub mod grasp;
pub mod scenes;
