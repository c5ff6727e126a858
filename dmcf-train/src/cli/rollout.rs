//! `dmcf rollout`: one scene file rolled out with a model; frames as `*.msgpack.zst`, VTK or PNG.

use std::path::PathBuf;

use anyhow::Result;

use crate::eval::{load_network, rollout_scene};
use crate::train::config::TrainConfig;

/// Options of `dmcf rollout`.
#[derive(clap::Args, Debug)]
pub struct RolloutArgs {
    /// Training config (`configs/*.toml`): the model, its data and where its run lives.
    pub config: PathBuf,
    #[command(flatten)]
    pub checkpoint: crate::arg_values::CheckpointArg,
    /// Scene in the original format (frame 0: fluid pos/vel, box/box_normals).
    #[arg(long)]
    pub scene: PathBuf,
    /// Steps to simulate.
    #[arg(long, default_value_t = 100, value_parser = crate::arg_values::at_least_one)]
    pub steps: usize,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write `.vtp` frames.
    #[arg(long)]
    pub vtk: bool,
    /// Also write PNG frames (x–y view).
    #[arg(long)]
    pub png: bool,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

/// Runs `dmcf rollout`.
pub fn run(args: &RolloutArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let net = load_network(&cfg, args.checkpoint.checkpoint.as_deref())?;
    rollout_scene(&cfg, &net, &args.scene, args.steps, &args.out, args.vtk, args.png)?;
    Ok(())
}
