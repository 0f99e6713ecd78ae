//! Empty: it exists so that the `syn` build dependency (a host crate) is resolved with the
//! features the workspace build gives it (see Cargo.toml).
fn main() {}
