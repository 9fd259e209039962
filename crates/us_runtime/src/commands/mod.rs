//! One module per `us-runtime` subcommand.

pub mod inspect;
pub mod node;
pub mod record;
pub mod render;
pub mod robot;
pub mod session;
