//! `dmcf average`: the elementwise mean of several checkpoints of one model, written as one
//! checkpoint (see [`dmcf_core::network::average`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use dmcf_core::network::average::average;
use dmcf_core::Network;

use crate::eval::eval_device;
use crate::train::average::averaged_meta;
use crate::train::checkpoint;
use crate::train::config::TrainConfig;
use crate::train::trainer::check_average;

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
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

/// Runs `dmcf average`.
pub fn run(args: &AverageArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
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
