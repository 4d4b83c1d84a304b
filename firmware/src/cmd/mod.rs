//! One module per subcommand.
pub mod bench_perception;
pub mod cloud;
pub mod demo;
pub mod scenes;
