//! Reinforcement learning, independent of the task: the actor-critic, PPO, observation
//! normalisation and the random generator. Knows nothing about hands.

pub mod cem;
pub mod checkpoint;
pub mod imitation;
pub mod normalizer;
pub mod policy;
pub mod ppo;
pub mod torch_import;
