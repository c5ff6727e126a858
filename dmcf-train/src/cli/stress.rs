//! `dmcf stress`: the stress suite of one model on one scene, its report and exit status.

use anyhow::{bail, Result};

use crate::diagnostics::stress::{base_scene_file, load_model, stress, StressArgs};
use crate::train::config::TrainConfig;
use crate::train::dataset::SceneData;

/// `dmcf stress`.
pub fn run(args: &StressArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let file = base_scene_file(&cfg, args.scene.as_deref())?;
    let scene = SceneData::read(&file, cfg.model.gravity)?;
    let (loaded, what) =
        load_model(&cfg, &file, args.checkpoint.checkpoint.as_deref(), args.baseline.as_deref(), args.sph_dt)?;
    let default_out = if args.baseline.is_some() { "stress-sph" } else { "stress" };
    let model = loaded.model();
    let out = args.out.clone().unwrap_or_else(|| cfg.train.out.join(default_out));
    println!("stress suite of {what} on {} (pictures in {})", file.display(), out.display());
    let report = stress(&model, &cfg, &scene, args, &out)?;
    let b = &report.bounds;
    println!(
        "bounds: escaped + tunnelled ≤ {}, max-density error (last 10 %) ≤ {}, KE ≤ {}× budget, momentum drift ≤ {:.0e} (no walls)",
        b.escaped_or_tunnelled, b.density_tail, b.energy_ratio, b.momentum_drift
    );
    let json = args.json.clone().unwrap_or_else(|| cfg.train.out.join("stress.json"));
    if let Some(dir) = json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let p = crate::provenance::Provenance::new(&cfg, args.checkpoint.checkpoint.as_deref(), args.baseline.as_deref())?;
    crate::provenance::write_report(&json, &report, &p)?;
    println!("report: {}", json.display());
    let failed: Vec<&str> = report.cases.iter().filter(|c| !c.passed()).map(|c| c.case.as_str()).collect();
    if !failed.is_empty() {
        bail!("{} of {} cases broke a bound: {}", failed.len(), report.cases.len(), failed.join(", "));
    }
    Ok(())
}
