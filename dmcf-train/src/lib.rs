//! # dmcf-train
//!
//! The trainer (unrolled-rollout loss, warm-up schedule, checkpoints; docs/method.md §6) and the
//! `dmcf` command-line tool: `demo`, `generate`, `inspect`, `compare`, `vtk`, `train`, `eval`,
//! `rollout`, `stress`, `linearise`, `bench`, `average`.

pub mod arg_values;
pub mod average;
pub mod baseline;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod data_cmds;
pub mod dataset;
pub mod demo;
pub mod eval;
pub mod interrupt;
pub mod linear;
pub mod loss;
pub mod picture;
pub mod plot;
pub mod provenance;
pub mod rollout_checks;
pub mod schedule;
pub mod stress;
pub mod train_cmds;
pub mod trainer;
pub mod unroll;
