//! Training: the TOML config, the schedules, the loss of one unrolled sample, the datasets, the
//! checkpoints, the trainer itself and parameter averaging.

pub mod allreduce;
pub mod augment;
pub mod average;
pub mod checkpoint;
pub mod config;
pub mod dataset;
pub mod loss;
pub mod run_files;
pub mod schedule;
pub mod trainer;
pub mod unroll;
