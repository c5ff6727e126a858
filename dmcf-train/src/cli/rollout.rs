//! `dmcf rollout`: one scene file rolled out with a model; frames as `*.msgpack.zst`, VTK or PNG.

use std::path::PathBuf;

use anyhow::{anyhow, bail, Result};
use dmcf_core::domain::{Exchange, LocalGroup};
use dmcf_core::Network;

use crate::cluster::Collective;
use crate::eval::decomposed::rollout_scene_decomposed;
use crate::eval::{load_network, rollout_scene, RolloutJob};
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
    /// Cut the scene into this many slabs, stepped by as many threads of this process, each on
    /// one core (the decomposed rollout of `mpirun`, without MPI; for large scenes, where it
    /// beats the layers' own threads). Not under `mpirun`, where the ranks are the slabs.
    #[arg(long, value_parser = crate::arg_values::at_least_one)]
    pub slabs: Option<usize>,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

/// Runs `dmcf rollout`; as one rank of `group` (MPI, more than one rank), on its slab of the
/// scene ([`crate::eval::decomposed`]).
pub fn run(args: &RolloutArgs, group: Option<&dyn Collective>) -> Result<()> {
    let ranks = group.and_then(|g| g.exchange()).filter(|e| e.size() > 1);
    let slabs = args.slabs.filter(|&r| r > 1);
    if slabs.is_some() && ranks.is_some() {
        bail!("--slabs cuts the scene among the threads of one process; under mpirun the ranks are the slabs");
    }
    if args.parts && ranks.is_none() && slabs.is_none() {
        bail!("--parts keeps the files of a decomposed rollout: run under `mpirun -np R` (a build with `--features mpi`) or with --slabs R");
    }
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let net = load_network(&cfg, args.checkpoint.checkpoint.as_deref())?;
    let job = RolloutJob { scene: &args.scene, steps: args.steps, out: &args.out, vtk: args.vtk, png: args.png };
    let decomposed = |ex: &dyn Exchange, net: &Network| rollout_scene_decomposed(&cfg, net, &job, args.parts, ex);
    match (ranks, slabs) {
        (Some(ex), _) => {
            decomposed(ex, &net)?;
        }
        (None, Some(r)) => {
            let results: Vec<Result<()>> = std::thread::scope(|s| {
                let threads: Vec<_> = LocalGroup::new(r)
                    .into_iter()
                    .map(|member| {
                        let (net, decomposed) = (net.clone(), &decomposed);
                        s.spawn(move || -> Result<()> {
                            let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
                            one_core.install(|| decomposed(&member, &net))?;
                            Ok(())
                        })
                    })
                    .collect();
                threads
                    .into_iter()
                    .map(|t| t.join().unwrap_or_else(|_| Err(anyhow!("a slab's thread panicked"))))
                    .collect()
            });
            // Every slab fails at the same step; the first one's error says why.
            results.into_iter().collect::<Result<Vec<()>>>()?;
        }
        (None, None) => {
            rollout_scene(&cfg, &net, &job)?;
        }
    }
    Ok(())
}
