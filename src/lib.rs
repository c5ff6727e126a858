//! Umbrella crate of the dmcf-rs workspace: re-exports the member crates so that the
//! workspace-level `tests/` and `cargo run` work from the root.
pub use dmcf_core as core;
pub use dmcf_data as data;
pub use dmcf_train as train;
