//! `dmcf average`: one checkpoint whose parameters are the elementwise mean of several
//! checkpoints of one model (for instance the last checkpoints of a run, as in stochastic
//! weight averaging); see [`dmcf_core::network::average`].

use std::path::PathBuf;

use anyhow::{Context, Result};
use dmcf_core::network::average::average;
use dmcf_core::Network;

use crate::checkpoint::{self, CheckpointMeta};
use crate::config::TrainConfig;
use crate::eval::eval_device;
use crate::trainer::check_average;

/// Options of `dmcf average`.
#[derive(clap::Args, Debug)]
pub struct AverageArgs {
    /// Training config whose `[model]` the checkpoints were trained with.
    pub config: PathBuf,
    /// The checkpoints to average (at least two).
    #[arg(required = true, num_args = 2..)]
    pub checkpoints: Vec<PathBuf>,
    /// Where to write the averaged checkpoint (inference only: no optimiser state; written to a
    /// temp file and renamed).
    #[arg(long)]
    pub out: PathBuf,
    /// Override a key of the config: `--set model.weightless_frame="velocity"` (repeatable).
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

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

/// Runs `dmcf average`.
pub fn average_cmd(args: &AverageArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides)?;
    let dev = eval_device(&cfg)?;
    let mut nets = Vec::new();
    let mut inputs = Vec::new();
    for path in &args.checkpoints {
        let ck = checkpoint::load(path)?;
        check_average(&ck, &cfg, path)?;
        nets.push(ck.model(Network::init(&cfg.model, &dev)).with_context(|| path.display().to_string())?);
        inputs.push((path.clone(), ck.meta.step));
    }
    let avg = average(nets).with_context(|| format!("averaging {} checkpoints", args.checkpoints.len()))?;
    checkpoint::save(&args.out, &averaged_meta(&cfg, &inputs), &avg, None)?;
    println!(
        "averaged {} checkpoints (steps {:?}) → {}",
        inputs.len(),
        inputs.iter().map(|i| i.1).collect::<Vec<_>>(),
        args.out.display()
    );
    Ok(())
}
