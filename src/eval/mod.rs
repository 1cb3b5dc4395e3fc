//! Physical evaluation: the grasp stability test and its metrics.

pub mod grasp_test;
pub mod interpenetration;
pub mod label_ik;
pub mod motion;
pub mod report;
pub mod runner;
