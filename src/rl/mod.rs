//! Reinforcement learning, independent of the task: the actor-critic, PPO (the update in
//! `ppo`, its hyper-parameters in `ppo_config`, Adam in `optimizer`, the autodiff networks in
//! `network`), behaviour cloning, the cross-entropy method, observation normalisation. Knows
//! nothing about hands.

pub mod cem;
pub mod checkpoint;
pub mod imitation;
pub mod network;
pub mod normalizer;
pub mod optimizer;
pub mod policy;
pub mod ppo;
pub mod ppo_config;
pub mod torch_import;
