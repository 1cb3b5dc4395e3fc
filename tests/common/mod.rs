//! Shared helpers for integration tests.

use std::path::PathBuf;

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
