//! # dmcf-train
//!
//! The trainer and the `dmcf` command-line tool. Subcommands so far: `demo`, `generate`, `inspect`, `compare`;
//! `train`, `eval` and `rollout` arrive with the trainer.

pub mod cli;
pub mod data_cmds;
pub mod demo;
