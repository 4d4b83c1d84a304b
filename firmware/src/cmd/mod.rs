//! One module per subcommand.
pub mod bench_perception;
pub mod scenes;
