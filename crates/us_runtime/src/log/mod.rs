//! MCAP logging of a run: the schemas, writer and reader live in the `us_log`
//! crate (so `us_py` can read logs without depending on the runtime); this
//! module re-exports them for the recorder and the CLI.
//!
//! Writer: [`LogWriter`] (`create`, `begin_episode`, `write_sample`,
//! `end_episode`, `finish`), with options from the run's `[logging]` section
//! by [`log_options`]. Reader: [`read_episodes`] (columnar, per
//! episode) and [`inspect()`] (what `us-runtime inspect` prints).

pub use us_log::*;
