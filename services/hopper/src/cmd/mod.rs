//! One module per subcommand.
pub mod compare;
pub mod fit;
