//! Running the `dgrasp` binary from integration tests.

use std::ffi::OsStr;
use std::process::{Command, Output};

/// Runs `dgrasp` with `args` and returns its output, whatever its exit status.
pub fn dgrasp<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_dgrasp"))
        .args(args)
        .output()
        .expect("run dgrasp")
}

/// Runs `dgrasp` with `args`, asserts that it succeeded (showing its stderr if not) and returns
/// its stderr.
pub fn dgrasp_ok<I, S>(args: I) -> String
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let out = dgrasp(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "dgrasp failed:\n{err}");
    err
}
