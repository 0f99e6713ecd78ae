//! No code: this crate's dependencies make the robot build (default members) ask for the
//! same dependency features as the whole workspace, so that one build serves both (see its
//! Cargo.toml).
