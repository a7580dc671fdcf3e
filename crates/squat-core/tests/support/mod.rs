//! Set-up shared by `squat-core`'s integration tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A path inside the workspace root (where `scenarios/` lives), whatever the working
/// directory the test runs in.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// A path inside this crate (`tests/fuzz_corpus`).
pub fn krate(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}
