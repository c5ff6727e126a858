//! `dmcf curves`: the learning curves of one or more training runs as one PNG (see
//! [`crate::eval::curves`]).

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::arg_values::at_least_one;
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
    /// Steps per point of the training loss's moving mean (at least 1: 1 draws every step).
    #[arg(long, default_value_t = 100, value_parser = at_least_one, allow_hyphen_values = true)]
    pub loss_window: usize,
    /// Width and height of the plot in pixels (each at least 200).
    #[arg(long, num_args = 2, value_names = ["WIDTH", "HEIGHT"], default_values_t = [1200usize, 900],
          value_parser = at_least_one, allow_hyphen_values = true)]
    pub size: Vec<usize>,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Runs `dmcf curves`.
pub fn run(args: &CurvesArgs) -> Result<()> {
    if args.out.exists() && !args.force {
        bail!("{} exists: pass --force to replace it", args.out.display());
    }
    let size = |v: usize, what: &str| -> Result<u32> {
        if !(200..=16384).contains(&v) {
            bail!("--size: the {what} must be 200 to 16384 pixels, got {v}");
        }
        Ok(v as u32)
    };
    let (w, h) = (size(args.size[0], "width")?, size(args.size[1], "height")?);
    let curves = args.runs.iter().map(|r| read_curve(r)).collect::<Result<Vec<_>>>()?;
    plot_curves(&args.out, &curves, args.loss_window, (w, h))?;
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
