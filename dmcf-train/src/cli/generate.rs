//! `dmcf generate`: a dataset made by our SPH solver from a generation config.

use std::path::PathBuf;

use anyhow::Result;

/// Options of `dmcf generate`.
#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// A generation config (`configs/data/*.toml`).
    pub config: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `dmcf generate`.
pub fn run(args: &GenerateArgs) -> Result<()> {
    let cfg = dmcf_data::generate::GenerateConfig::from_file(&args.config)?;
    let t = std::time::Instant::now();
    let written = dmcf_data::generate::generate(&cfg, !args.quiet)?;
    let s = &cfg.dataset.splits;
    println!(
        "{}: {} scenes written, {} already present, in {:.1} s",
        cfg.dataset.out.display(),
        written,
        s.train + s.valid + s.test - written,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
