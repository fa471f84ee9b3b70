//! What the CLI's test files share.

use std::path::Path;
use std::process::{Command, Output};

/// `driftfleet ARGS…` run in `dir`, to its end.
pub fn driftfleet(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_driftfleet"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run driftfleet")
}
