//! Built-in physical scenes for tests and benchmarks ([`scenes`]: no reference data needed) and
//! the simulator's throughput measurement on them ([`throughput`]). They drive the physics
//! library from outside; nothing in [`crate::sim`] depends on them.

pub mod scenes;
pub mod throughput;
