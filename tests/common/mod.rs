//! Helpers shared by the end-to-end tests of the `ember` binary.
#![allow(dead_code)]

use std::process::Command;

/// The built binary, run through the cargo target runner when one is configured (the
/// Embree 4 check runs binaries through a private dynamic loader).
pub fn ember() -> Command {
    let exe = env!("CARGO_BIN_EXE_ember");
    match std::env::var("CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER").ok() {
        Some(r) => {
            let mut parts = r.split_whitespace();
            let mut c = Command::new(parts.next().expect("runner is not empty"));
            c.args(parts).arg(exe);
            c
        }
        None => Command::new(exe),
    }
}
