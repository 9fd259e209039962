//! `us_sim`: the simulated patient and sonographer.
//!
//! A procedural kidney phantom, the probe-tissue contact that yields the
//! wrench at the force/torque sensor, the B-mode image of the probe's
//! imaging plane, the task's ground truth, the simulated sonographer and the
//! stepping environment that ties them together. Pure logic: no files, no IPC.
pub mod contact;
pub mod env;
pub mod ground_truth;
pub mod metrics;
pub mod phantom;
pub mod scene;
pub mod soak;
pub mod sonographer;
pub mod ultrasound;
