//! `dmcf bench`: run time against error on one scene, as a table, CSV, JSON and a Pareto plot.

use anyhow::{Context, Result};

use crate::diagnostics::bench::{bench, csv, split_model, BenchArgs};
use crate::train::config::TrainConfig;

/// `dmcf bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let report = bench(args)?;
    let out = match &args.out {
        Some(o) => o.clone(),
        None => TrainConfig::from_command_line(&split_model(&args.configs[0]).0, &args.overrides.set)?
            .train
            .out
            .join("bench"),
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let provenance = args
        .configs
        .iter()
        .map(|c| {
            let (config, checkpoint) = split_model(c);
            let cfg = TrainConfig::from_command_line(&config, &args.overrides.set)?;
            crate::provenance::Provenance::new(&cfg, checkpoint.as_deref(), None)
        })
        .collect::<Result<Vec<_>>>()?;
    crate::provenance::write_report(&out.join("bench.json"), &report, &provenance)?;
    dmcf_data::io::write_atomic(&out.join("bench.csv"), csv(&report).as_bytes())?;
    let points: Vec<crate::eval::plot::ParetoPoint> = report
        .rows
        .iter()
        .map(|r| crate::eval::plot::ParetoPoint {
            name: &r.name,
            kind: &r.kind,
            seconds_per_sim_second: r.seconds_per_sim_second,
            mean_distance: r.mean_distance,
        })
        .collect();
    crate::eval::plot::pareto(&out.join("pareto.png"), &points)?;
    println!("raw numbers: {}/bench.{{csv,json}}  plot: {}", out.display(), out.join("pareto.png").display());
    Ok(())
}
