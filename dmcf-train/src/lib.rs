//! # dmcf-train
//!
//! The trainer (unrolled-rollout loss, warm-up schedule, checkpoints; docs/method.md §6) and the
//! `dmcf` command-line tool: `demo`, `generate`, `inspect`, `compare`, `vtk`, `train`, `eval`,
//! `rollout`, `stress`, `linearise`, `bench`, `average`.
//!
//! By role: [`train`] (config, schedules, loss, data, checkpoints, the trainer), [`eval`]
//! (rollouts scored with every metric, the solver baseline, pictures), [`diagnostics`] (the
//! stress suite, linear stability, run time against error) and [`cli`] (one file per command).
//! Nothing outside `cli` imports it.

pub mod arg_values;
pub mod cli;
pub mod cluster;
pub mod diagnostics;
pub mod eval;
pub mod interrupt;
pub mod provenance;
pub mod train;
