//! One module per subcommand.
pub mod scenes;
