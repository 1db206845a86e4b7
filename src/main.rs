//! The `lwrd` command line.
fn main() {}
