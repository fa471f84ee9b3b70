//! What the CLI's test files share.
// Each test binary uses some of these, not all.
#![allow(dead_code)]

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

/// Width, height and the number of distinct colours of a PNG figure.
pub fn figure(path: &Path) -> (u32, u32, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let colours: std::collections::HashSet<&[u8]> = buf[..info.buffer_size()].chunks(3).collect();
    (info.width, info.height, colours.len())
}
