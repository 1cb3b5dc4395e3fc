//! The run layer between the command line and the library: run configs and their `--set`
//! overrides ([`config`]), label selection ([`labels`]), loading and importing policies
//! ([`policy`]), run directories ([`run_dir`]), the choice of their checkpoints
//! ([`best_checkpoint`]) and the README of a picked one ([`entry_readme`]), evaluations
//! ([`evaluate`], [`evaluate_motion`]) and the paper's Tables 1 and 2 ([`table1`], [`table2`]),
//! the training loop ([`train`]) and what it logs ([`metrics`], [`tensorboard`]), the ceiling
//! search ([`search`]), zoos of per-object runs ([`zoo`]), generated motion datasets
//! ([`generate`], [`sequences`]), the PPO bench ([`bench_ppo`]) and the parser fuzzer
//! ([`fuzz`]). The `cli` commands parse arguments into these and print what they return.

pub mod bench_ppo;
pub mod best_checkpoint;
pub mod config;
pub mod entry_readme;
pub mod evaluate;
pub mod evaluate_motion;
pub mod fuzz;
pub mod generate;
pub mod labels;
pub mod metrics;
pub mod policy;
pub mod run_dir;
pub mod search;
pub mod sequences;
pub mod table1;
pub mod table2;
pub mod tensorboard;
pub mod train;
pub mod zoo;
