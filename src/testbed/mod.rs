//! Test and benchmark infrastructure that drives the library from outside: built-in physical
//! scenes ([`scenes`]: no reference data needed) and the simulator's throughput measurement on
//! them ([`throughput`]). Nothing in [`crate::sim`] depends on them. (The parser fuzzer, which
//! reaches every layer's parsers, is [`crate::run::fuzz`].)

pub mod scenes;
pub mod throughput;
