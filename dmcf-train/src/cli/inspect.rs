//! `dmcf inspect`: a dataset file or directory summarised (frames, particles, fields, dt, bounding box).

use std::path::PathBuf;

use anyhow::{bail, Result};
use dmcf_data::summary::{dataset_files, summarize_file, FileSummary};

/// Options of `dmcf inspect`.
#[derive(clap::Args, Debug)]
pub struct InspectArgs {
    /// A `*.msgpack.zst` file or a directory of them (searched recursively).
    pub path: PathBuf,
    /// Write the summaries as JSON here instead of printing text (`-`: standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn print_summary(s: &FileSummary) {
    println!("{}", s.file.display());
    println!("  frames {}, scenes {:?}", s.frames, s.scenes);
    println!(
        "  fluid particles {}..{}, boundary particles {}",
        s.fluid_particles[0], s.fluid_particles[1], s.boundary_particles
    );
    println!("  fields {}", s.fields.join(", "));
    match (s.dt_manifest, s.dt_estimate) {
        (Some(dt), _) => println!("  dt (dataset manifest) {dt} s"),
        (None, Some(dt)) => println!("  dt (estimated from the frames) {dt:.6} s"),
        (None, None) => println!("  dt unknown (no manifest; the frames do not determine it)"),
    }
    if let Some(g) = s.gravity {
        println!("  gravity {g:?} m/s²");
    }
    if let Some([lo, hi]) = s.bbox {
        println!("  bounding box {lo:?} .. {hi:?} m");
    }
}

/// Runs `dmcf inspect`.
pub fn run(args: &InspectArgs) -> Result<()> {
    let files = if args.path.is_dir() {
        let f = dataset_files(&args.path)?;
        if f.is_empty() {
            bail!("{}: no *.msgpack.zst files below this directory", args.path.display());
        }
        f
    } else if crate::train::checkpoint::is_checkpoint(&args.path) {
        bail!(
            "{}: a dmcf checkpoint, not a dataset file (evaluate it with `dmcf eval CONFIG --checkpoint {0}`)",
            args.path.display()
        );
    } else {
        vec![args.path.clone()]
    };
    let summaries = files.iter().map(|f| summarize_file(f)).collect::<Result<Vec<_>, _>>()?;
    if let Some(json) = &args.json {
        dmcf_data::io::write_atomic(json, format!("{}\n", serde_json::to_string_pretty(&summaries)?).as_bytes())?;
    } else {
        for s in &summaries {
            print_summary(s);
        }
        if summaries.len() > 1 {
            let frames: usize = summaries.iter().map(|s| s.frames).sum();
            println!("{} files, {frames} frames in total", summaries.len());
        }
    }
    Ok(())
}
