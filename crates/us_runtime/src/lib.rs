//! `us_runtime`: the nodes of a run (sim, controller, policy, logger), their
//! iceoryx2 topics, MCAP logging and the `us-runtime` command line.

pub mod cli;
pub mod commands;
pub mod ipc;
pub mod log;
pub mod nodes;
pub mod testkit;
