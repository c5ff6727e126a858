//! `dmcf curves`: the learning curves of one or more training runs as one PNG (see
//! [`crate::eval::curves`]).

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::eval::curves::{plot_curves, read_curve};

/// Options of `dmcf curves`.
#[derive(clap::Args, Debug)]
pub struct CurvesArgs {
    /// Training runs: output directories of `dmcf train` (their `train.jsonl`) or the logs
    /// themselves.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Steps per point of the training loss's moving mean (1: every step).
    #[arg(long, default_value_t = 100)]
    pub loss_window: usize,
    /// Width and height of the plot in pixels.
    #[arg(long, num_args = 2, value_names = ["WIDTH", "HEIGHT"], default_values_t = [1200u32, 900])]
    pub size: Vec<u32>,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Runs `dmcf curves`.
pub fn run(args: &CurvesArgs) -> Result<()> {
    if args.out.exists() && !args.force {
        bail!("{} exists: pass --force to replace it", args.out.display());
    }
    if args.loss_window == 0 {
        bail!("--loss-window must be at least 1, got 0");
    }
    let curves = args.runs.iter().map(|r| read_curve(r)).collect::<Result<Vec<_>>>()?;
    plot_curves(&args.out, &curves, args.loss_window, (args.size[0], args.size[1]))?;
    for c in &curves {
        let best = c.validation.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1));
        let last = c.loss.last().map_or(0, |p| p.0);
        match best {
            Some((step, v)) => println!("{}: {last} steps logged, best validation {v:.4} m at step {step}", c.name),
            None => println!("{}: {last} steps logged, no validation", c.name),
        }
    }
    println!("curves: {}", args.out.display());
    Ok(())
}
