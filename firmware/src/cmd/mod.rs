//! One module per subcommand.
pub mod bench_perception;
pub mod demo;
pub mod scenes;
