//! One module per subcommand.

pub mod bench;
pub mod devices;
pub mod diff;
pub mod info;
pub mod matrix;
pub mod merge;
#[cfg(feature = "viewer")]
pub mod preview;
pub mod render;
pub mod stress;
pub mod view;
