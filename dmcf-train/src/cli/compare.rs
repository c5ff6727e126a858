//! `dmcf compare`: every metric between a predicted and a ground-truth rollout file.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_data::compare::{compare, CompareOptions};
use dmcf_data::summary::file_dt;

use crate::arg_values::{at_least_one, positive_f32, positive_f64, vector3};

/// Options of `dmcf compare`.
#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// Predicted rollout (`*.msgpack.zst`).
    pub pred: PathBuf,
    /// Ground-truth rollout (`*.msgpack.zst`), frame i against frame i.
    pub truth: PathBuf,
    /// Write the report (every frame and the means) as JSON here instead of printing the table
    /// (`-`: standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Time step between frames, seconds, for the momentum change (default: the ground truth's
    /// dataset manifest, else estimated from its frames; without one, the momentum change is
    /// left out and every other metric is computed).
    #[arg(long, value_parser = positive_f64, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Gravity `x,y,z`, m/s², for the momentum change (default: the ground truth's `grav`, else
    /// 0,-9.81,0); e.g. `--gravity=0,-9.81,0` or `--gravity 0,-9.81,0`.
    #[arg(long, value_parser = vector3, allow_hyphen_values = true)]
    pub gravity: Option<[f32; 3]>,
    /// Radius of the max-density metric, metres.
    #[arg(long, default_value_t = 0.1, value_parser = positive_f32, allow_hyphen_values = true)]
    pub density_radius: f32,
    /// Bins of the velocity histograms (at least 1).
    #[arg(long, default_value_t = 64, value_parser = at_least_one, allow_hyphen_values = true)]
    pub bins: usize,
    /// Skip the exact EMD for frames with more particles than this (at least 1; `--metrics`
    /// leaves the EMD out altogether).
    #[arg(long, default_value_t = 20_000, value_parser = at_least_one)]
    pub emd_max_particles: usize,
    /// Compute only these metrics (comma-separated: distance, emd, velocity, density, com,
    /// momentum; default all).
    #[arg(long, value_delimiter = ',')]
    pub metrics: Vec<String>,
}

fn read(path: &Path) -> Result<Vec<dmcf_data::Frame>> {
    dmcf_data::read_frames(path).with_context(|| format!("reading {}", path.display()))
}

/// Runs `dmcf compare`.
pub fn run(args: &CompareArgs) -> Result<()> {
    let pred = read(&args.pred)?;
    let truth = read(&args.truth)?;
    if pred.is_empty() || truth.is_empty() {
        bail!(
            "nothing to compare: {} has {} frames, {} has {}",
            args.pred.display(),
            pred.len(),
            args.truth.display(),
            truth.len()
        );
    }
    let dt = args.dt.or_else(|| file_dt(&args.truth, &truth));
    // Frame i is compared with frame i: both must be the same instants.
    if let (Some(a), Some(b)) = (file_dt(&args.pred, &pred), dt) {
        if (a - b).abs() > 0.05 * b {
            bail!(
                "{} is {a} s per frame, {} {b} s: frame i would not be compared with the same instant",
                args.pred.display(),
                args.truth.display()
            );
        }
    }
    if pred.len() != truth.len() {
        eprintln!(
            "warning: {} has {} frames, {} {}: comparing the first {}",
            args.pred.display(),
            pred.len(),
            args.truth.display(),
            truth.len(),
            pred.len().min(truth.len())
        );
    }
    if dt.is_none() {
        eprintln!(
            "warning: {}: no time step (no manifest, and the frames do not determine it): the momentum \
             change is left out; pass --dt",
            args.truth.display()
        );
    }
    let gravity = match args.gravity {
        Some(g) => g,
        None => truth.first().and_then(|f| f.grav).unwrap_or([0.0, -9.81, 0.0]),
    };
    let opt = CompareOptions {
        density_radius: args.density_radius,
        bins: args.bins,
        dt,
        gravity,
        emd_max_particles: args.emd_max_particles,
        metrics: dmcf_data::compare::MetricSet::parse(&args.metrics)?,
    };
    let c = compare(&pred, &truth, &opt)
        .map_err(|e| anyhow::anyhow!("{} vs {}: {e}", args.pred.display(), args.truth.display()))?;
    if let Some(json) = &args.json {
        dmcf_data::io::write_atomic(json, format!("{}\n", serde_json::to_string_pretty(&c)?).as_bytes())?;
        return Ok(());
    }
    let dt = dt.map_or("unknown".to_string(), |dt| format!("{dt} s"));
    println!("{} frames compared (dt {dt}, gravity {gravity:?})", c.frames.len());
    use dmcf_data::compare::labels as l;
    println!(
        "{:>6} {:>13} {:>12} {:>12} {:>10} {:>10} {:>12} {:>14}",
        "frame",
        l::MEAN_DISTANCE,
        l::RMSE,
        l::EMD,
        l::VELOCITY_JSD,
        l::MAX_DENSITY,
        l::CENTRE_OF_MASS,
        l::MOMENTUM
    );
    let opt_fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4e}"));
    for f in c.frames.iter().chain(std::iter::once(&c.mean)) {
        let label = if f.frame == c.frames.len() { "mean".to_string() } else { f.frame.to_string() };
        println!(
            "{label:>6} {:>13.4e} {:>12.4e} {:>12} {:>10.4} {:>10.4} {:>12.4e} {:>14}",
            f.mean_distance,
            f.rmse,
            opt_fmt(f.emd),
            f.velocity_jsd,
            f.max_density_deviation,
            f.centre_of_mass_error,
            opt_fmt(f.momentum_change)
        );
    }
    Ok(())
}
