//! One module per subcommand.
pub mod bench;
pub mod bench_perception;
pub mod demo;
pub mod map;
pub mod scan;
pub mod scenes;
