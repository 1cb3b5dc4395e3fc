//! The D-Grasp task on top of the simulator: goals from labels, the feature layer φ, the reward,
//! wrist guidance, the grasp environment and its vectorised form. Knows nothing about PPO.

/// Width of the grasp policy's action: one PD target per hand coordinate (see
/// [`MANO_COORDS`](crate::sim::hand_model::MANO_COORDS)).
pub const ACTION_DIM: usize = crate::sim::hand_model::MANO_COORDS;

pub mod base_controller;
pub mod config;
pub mod driver;
pub mod features;
pub mod goal;
pub mod grasp_env;
pub mod motion_synthesis;
pub mod reward;
pub mod vec_env;
pub mod wrist_guidance;
