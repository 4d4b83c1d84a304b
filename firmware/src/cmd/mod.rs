//! One module per subcommand.
pub mod bench;
pub mod bench_perception;
pub mod cloud;
pub mod demo;
pub mod map;
pub mod scan;
pub mod scenes;
