//! Parameter averaging: one checkpoint whose parameters are the elementwise mean of several
//! checkpoints of one model (for instance the last checkpoints of a run, as in stochastic
//! weight averaging); see [`dmcf_core::network::average`].

use std::path::PathBuf;

use crate::train::checkpoint::CheckpointMeta;
use crate::train::config::TrainConfig;

/// The averaged checkpoint's metadata: the latest input step, no validation error (the average
/// was never validated), the config's `[model]`, and the inputs.
pub fn averaged_meta(cfg: &TrainConfig, inputs: &[(PathBuf, usize)]) -> CheckpointMeta {
    CheckpointMeta {
        step: inputs.iter().map(|(_, s)| *s).max().unwrap_or(0),
        best_valid: None,
        model: cfg.model_table.clone(),
        averaged_from: inputs.iter().map(|(p, s)| format!("{} (step {s})", p.display())).collect(),
    }
}
