//! `dmcf rollout`: one scene file rolled out with a model; frames as `*.msgpack.zst`, VTK or PNG.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::cluster::Collective;
use crate::eval::decomposed::rollout_scene_decomposed;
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
    /// On several MPI ranks (`mpirun -np R`, a build with `--features mpi`): keep each rank's
    /// frames in its own file (`<scene>_pred.rank<r>of<R>.msgpack.zst`, rows numbered by `id`)
    /// instead of merging them on rank 0 (for scenes too large for one process).
    #[arg(long)]
    pub parts: bool,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

/// Runs `dmcf rollout`; as one rank of `group` (MPI, more than one rank), on its slab of the
/// scene ([`crate::eval::decomposed`]).
pub fn run(args: &RolloutArgs, group: Option<&dyn Collective>) -> Result<()> {
    let ranks = group.and_then(|g| g.exchange()).filter(|e| e.size() > 1);
    if args.parts && ranks.is_none() {
        bail!(
            "--parts keeps the files of several MPI ranks: run under `mpirun -np R` with a build with `--features mpi`"
        );
    }
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let net = load_network(&cfg, args.checkpoint.checkpoint.as_deref())?;
    match ranks {
        Some(ex) => {
            rollout_scene_decomposed(
                &cfg,
                &net,
                &args.scene,
                args.steps,
                &args.out,
                args.vtk,
                args.png,
                args.parts,
                ex,
            )?;
        }
        None => {
            rollout_scene(&cfg, &net, &args.scene, args.steps, &args.out, args.vtk, args.png)?;
        }
    }
    Ok(())
}
