//! `dmcf train`: generates the data a config names when missing, trains, and evaluates the
//! best checkpoint on the test split.

use std::path::PathBuf;

use std::sync::Arc;

use anyhow::Result;

use crate::cluster::Collective;
use crate::eval::{evaluate, load_network, print_report};
use crate::train::config::TrainConfig;
use crate::train::trainer::Trainer;

/// Options of `dmcf train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Training config (`configs/*.toml`).
    pub config: PathBuf,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
    /// Continue from `<train.out>/last.ckpt`.
    #[arg(long)]
    pub resume: bool,
    /// Skip the evaluation after training.
    #[arg(long)]
    pub no_eval: bool,
}

/// Runs `dmcf train`, as one process of `group` when given (MPI ranks: each computes its share
/// of every batch; rank 0 generates missing data, logs, validates, saves and evaluates).
pub fn run(args: &TrainArgs, group: Option<Arc<dyn Collective>>) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let lead = group.as_ref().is_none_or(|g| g.rank() == 0);
    if lead {
        crate::train::dataset::ensure_dataset(&cfg)?;
    }
    if let Some(g) = &group {
        g.barrier();
    }
    let mut trainer = Trainer::new_in(cfg.clone(), args.resume, group.clone())?;
    if !lead {
        trainer.run(None, false)?;
        return Ok(());
    }
    let ranks = group.as_ref().map_or(String::new(), |g| format!(" on {} ranks", g.size()));
    println!(
        "training {:?} ({} parameters) for {} steps{ranks} on {} ({} training scenes) → {}",
        cfg.model.variant,
        burn::module::Module::num_params(&trainer.model),
        cfg.train.steps,
        cfg.data.as_ref().map(|d| d.dataset.display().to_string()).unwrap_or_default(),
        trainer.train_scenes(),
        cfg.train.out.display()
    );
    let t0 = std::time::Instant::now();
    let out = trainer.run(None, true)?;
    println!("trained {} steps in {:.1} s; checkpoints in {}", trainer.step, t0.elapsed().as_secs_f64(), out.display());
    if !args.no_eval {
        let net = load_network(&cfg, Some(&out.join("best.ckpt")))?;
        let report = evaluate(&cfg, &net, &out.join("eval"))?;
        print_report(&report);
        let json = out.join("eval.json");
        let p = crate::provenance::Provenance::new(&cfg, Some(&out.join("best.ckpt")), None)?;
        crate::provenance::write_report(&json, &report, &p)?;
        println!("metrics: {}  pictures: {}", json.display(), out.join("eval").display());
    }
    Ok(())
}
