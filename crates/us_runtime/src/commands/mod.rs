//! One module per `us-runtime` subcommand.

pub mod robot;
pub mod session;
