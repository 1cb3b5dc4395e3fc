//! dgrasp: physically plausible dynamic grasp synthesis (D-Grasp, Christen et al., CVPR 2022)
//! on a rapier3d simulation of the MANO hand.
//!
//! Layout: [`sim`] physics only; [`data`] labels, objects and meshes; [`cli`] the subcommands.

pub mod cli;
pub mod data;
pub mod sim;
