//! Shared helpers for integration tests.

// Every test crate compiles this module and uses only some of its helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The reference data directory, or `None` with a printed reason (tests then skip).
pub fn data_dir(test: &str) -> Option<PathBuf> {
    match dgrasp::data::default_data_dir() {
        Some(d) if d.is_dir() => Some(d),
        _ => {
            eprintln!("SKIP {test}: reference data not found (set DGRASP_DATA or put it at ../shared/data)");
            None
        }
    }
}

/// Copies the files (not subdirectories) of `from` into `to`, creating it.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}
