//! Helpers shared by the tests that launch the stack as processes.

use std::path::{Path, PathBuf};

/// The `aifnav` executable next to the test binary (its `node` subcommand runs each node).
pub fn aifnav_exe() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().and_then(Path::parent).unwrap().join("aifnav");
    assert!(
        bin.exists(),
        "{} not found: build it with `cargo build --release -p aifnav`",
        bin.display()
    );
    bin
}
