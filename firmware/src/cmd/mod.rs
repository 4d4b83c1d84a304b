//! One module per subcommand.
pub mod bench;
pub mod map;
pub mod scan;
