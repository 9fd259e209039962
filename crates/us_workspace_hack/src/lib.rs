//! Feature unification for the workspace, managed by `cargo hakari` (`.config/hakari.toml`).
//!
//! Every member depends on this crate, which names each third-party dependency with the union
//! of the features any member's build (tests, binaries, the `us_py` extension) enables. So
//! `cargo test --workspace`, `cargo build --bins` and maturin's build of `us_py` resolve the
//! same features and compile each dependency once. After changing dependencies, run
//! `cargo hakari generate` (from the crates.io package `cargo-hakari`). No code.
