//! The D-Grasp task on top of the simulator: goals from labels, the feature layer φ, the reward,
//! wrist guidance, the grasp environment and its vectorised form. Knows nothing about PPO.

pub mod config;
pub mod features;
pub mod goal;
pub mod grasp_env;
pub mod motion_synthesis;
pub mod reward;
pub mod vec_env;
pub mod wrist_guidance;
