//! `dmcf generate`: a dataset made by our SPH solver from a generation config, whole or one
//! shard of it (`--shard K/R`, for a scheduler's array jobs: shards write disjoint scenes and
//! together the same bytes as one run).

use std::path::PathBuf;

use anyhow::Result;
use dmcf_data::shard::Shard;

use crate::cluster::Collective;

/// Options of `dmcf generate`.
#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// A generation config (`configs/data/*.toml`).
    pub config: PathBuf,
    /// Generate only shard K of R (K from 0): the scenes whose index is K mod R. The manifest is
    /// written by whichever shard finishes the last scene.
    #[arg(long, value_name = "K/R")]
    pub shard: Option<Shard>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `dmcf generate`; as one rank of `group` (MPI) without `--shard`, its shard is its rank,
/// and after every rank's scenes rank 0 writes the manifest.
pub fn run(args: &GenerateArgs, group: Option<&dyn Collective>) -> Result<()> {
    let cfg = dmcf_data::generate::GenerateConfig::from_file(&args.config)?;
    let t = std::time::Instant::now();
    let ranked = group.filter(|g| g.size() > 1 && args.shard.is_none());
    let shard = match ranked {
        Some(g) => Shard { index: g.rank(), count: g.size() },
        None => args.shard.unwrap_or(Shard::WHOLE),
    };
    let mut r = dmcf_data::generate::generate_shard(&cfg, shard, !args.quiet && shard.index == 0)?;
    if let Some(g) = ranked {
        g.barrier();
        if g.rank() == 0 {
            r.missing = dmcf_data::generate::finish_manifest(&cfg)?;
        }
    }
    let which = if shard == Shard::WHOLE { String::new() } else { format!(" (shard {shard})") };
    let rest = match r.missing {
        0 => String::new(),
        m => format!("; other shards' scenes still missing: {m} (the manifest is written when they exist)"),
    };
    println!(
        "{}{which}: {} scenes written, {} already present, in {:.1} s{rest}",
        cfg.dataset.out.display(),
        r.written,
        r.present,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
