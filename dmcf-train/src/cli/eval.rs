//! `dmcf eval`: a model (or the SPH baseline) rolled out on a split and scored with every metric.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::eval::{evaluate, evaluate_with, load_network, print_report};
use crate::train::config::TrainConfig;

/// Options of `dmcf eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Training config (`configs/*.toml`): the model, its data and where its run lives.
    pub config: PathBuf,
    #[command(flatten)]
    pub checkpoint: crate::arg_values::CheckpointArg,
    /// Write the report as JSON here (`-`: standard output; default
    /// `<train.out>/eval-[<baseline>-]<dataset>-<split>.json`; the pictures go to the directory
    /// of that name).
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
    /// Evaluate a baseline instead of a network: `sph` = our reference solver with sub-steps
    /// of at most `--sph-dt` seconds (needs the dataset's manifest.json).
    #[arg(long)]
    pub baseline: Option<String>,
    /// Largest sub-step of the SPH baseline, seconds (default: one frame).
    #[arg(long, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub sph_dt: Option<f64>,
}

/// The name `dmcf eval` gives its outputs under `<train.out>`: `eval-[<baseline>-]<dataset>-<split>`
/// (`.json` for the report, a directory for the pictures), `<dataset>` being the evaluated
/// dataset directory's name. Named by what was evaluated, so that evaluating another dataset (the
/// droplets) or the SPH baseline never overwrites the test report `dmcf train` writes
/// (`eval.json`, `eval/`), nor one evaluation another.
pub fn eval_output_name(dataset: &Path, split: &str, baseline: Option<&str>) -> String {
    let data = dataset
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| "dataset".to_string());
    match baseline {
        Some(b) => format!("eval-{b}-{data}-{split}"),
        None => format!("eval-{data}-{split}"),
    }
}

/// Runs `dmcf eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    crate::train::dataset::ensure_eval_dataset(&cfg)?;
    let (dataset, _) = cfg.eval_dataset().context("the config has no [data] or [eval] dataset")?;
    let name = eval_output_name(&dataset, &cfg.eval.split, args.baseline.as_deref());
    let pictures = cfg.train.out.join(&name);
    let report = match args.baseline.as_deref() {
        None => {
            let net = load_network(&cfg, args.checkpoint.checkpoint.as_deref())?;
            evaluate(&cfg, &net, &pictures)?
        }
        Some("sph") => {
            let m = crate::eval::baseline::manifest(&dataset)?;
            let dt = args.sph_dt.unwrap_or(m.dt);
            println!("baseline: our SPH solver with sub-steps ≤ {dt} s");
            evaluate_with(&cfg, &pictures, |sd, steps| crate::eval::baseline::sph_rollout(&m, sd, steps, dt), None)?
        }
        Some(other) => anyhow::bail!("unknown baseline `{other}` (expected sph)"),
    };
    print_report(&report);
    let json = args.json.clone().unwrap_or_else(|| cfg.train.out.join(format!("{name}.json")));
    let p = crate::provenance::Provenance::new(&cfg, args.checkpoint.checkpoint.as_deref(), args.baseline.as_deref())?;
    crate::provenance::write_report(&json, &report, &p)?;
    println!("metrics: {}  pictures: {}", json.display(), pictures.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_outputs_are_named_by_what_was_evaluated() {
        let n = |d: &str, split: &str, b: Option<&str>| eval_output_name(Path::new(d), split, b);
        assert_eq!(n("../data/droplets2d-nograv", "test", None), "eval-droplets2d-nograv-test");
        assert_eq!(n("../data/droplets2d-nograv/", "valid", None), "eval-droplets2d-nograv-valid");
        assert_eq!(n("data/column1d-eval", "test", Some("sph")), "eval-sph-column1d-eval-test");
        assert_eq!(n("..", "test", None), "eval-dataset-test");
        // Never the name `dmcf train` gives its own test report.
        for name in [n("eval", "test", None), n("x", "", None)] {
            assert_ne!(name, "eval");
        }
        assert_ne!(n("a", "test", None), n("b", "test", None));
        assert_ne!(n("a", "test", None), n("a", "test", Some("sph")));
    }
}
