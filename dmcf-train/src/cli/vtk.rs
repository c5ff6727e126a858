//! `dmcf vtk`: a dataset file's frames as VTK XML for ParaView.

use std::path::PathBuf;

use anyhow::{Context, Result};
use dmcf_data::summary::file_dt;

use crate::arg_values::positive_f32;

/// Options of `dmcf vtk`.
#[derive(clap::Args, Debug)]
pub struct VtkArgs {
    /// A `*.msgpack.zst` file.
    pub file: PathBuf,
    /// Output directory for `<name>_<frame>.vtp` (binary above 10,000 points) and the series
    /// `<name>.pvd` with each frame's time, for ParaView.
    #[arg(long)]
    pub out: PathBuf,
    /// Support radius of the density field, metres (default: twice the median particle spacing).
    #[arg(long, value_parser = positive_f32, allow_hyphen_values = true)]
    pub radius: Option<f32>,
}

/// Runs `dmcf vtk`.
pub fn run(args: &VtkArgs) -> Result<()> {
    let frames = dmcf_data::read_frames(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let stem = args
        .file
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".msgpack.zst").to_string())
        .unwrap_or_else(|| "frame".into());
    let dt = file_dt(&args.file, &frames);
    let files = dmcf_data::vtk::write_vtp_series(&frames, &args.out, &stem, args.radius, dt)?;
    let times = dt.map_or("frame numbers as times (no time step known)".to_string(), |dt| format!("{dt} s per frame"));
    println!(
        "{} frames written to {}; the series: {} ({times})",
        files.len(),
        args.out.display(),
        args.out.join(format!("{stem}.pvd")).display()
    );
    Ok(())
}
