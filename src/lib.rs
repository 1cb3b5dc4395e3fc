//! dgrasp: physically plausible dynamic grasp synthesis (D-Grasp, Christen et al., CVPR 2022)
//! on a rapier3d simulation of the MANO hand.
//!
//! Layout: [`sim`] physics only; [`data`] labels, objects and meshes; [`env`] the D-Grasp task;
//! [`rl`] PPO (task-agnostic); [`eval`] metrics and baselines; [`view`] headless pictures and
//! glTF of episodes and runs; [`run`] configs, run directories and policy loading; [`shard`]
//! the split of work items over processes (job arrays); [`cli`] the subcommands.

#![warn(missing_docs)]

pub mod cli;
pub mod data;
pub mod env;
pub mod eval;
pub mod io;
pub mod memory;
pub mod rl;
pub mod rng;
pub mod run;
pub mod shard;
pub mod sim;
pub mod testbed;
pub mod view;
