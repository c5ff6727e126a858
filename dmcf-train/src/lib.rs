//! # dmcf-train
//!
//! The trainer and the `dmcf` command-line tool. For now the CLI has the `demo` subcommand; the
//! data, training and evaluation subcommands arrive with dmcf-data and the trainer.

pub mod cli;
pub mod demo;
