//! Physical evaluation: the grasp stability test and its metrics.

pub mod grasp_test;
pub mod recording;
pub mod runner;
