//! # dmcf-train
//!
//! The trainer and the `dmcf` command-line tool. Subcommands so far: `demo`, `inspect`, `compare`;
//! `generate`, `train`, `eval` and `rollout` arrive with the solver and the trainer.

pub mod cli;
pub mod data_cmds;
pub mod demo;
