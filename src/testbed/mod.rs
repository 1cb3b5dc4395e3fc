//! Test and benchmark infrastructure that drives the library from outside: built-in physical
//! scenes ([`scenes`]: no reference data needed), the simulator's throughput measurement on them
//! ([`throughput`]) and the parser fuzzer ([`fuzz`]). Nothing in [`crate::sim`] depends on them.

pub mod fuzz;
pub mod scenes;
pub mod throughput;
