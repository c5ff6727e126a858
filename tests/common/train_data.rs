//! A tiny generated 1D column dataset and a short training config on it, for the trainer tests.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_train::config::TrainConfig;

/// Writes `dir/ds`: 3 train, 1 valid, 1 test column of 2–8 particles × 24 frames.
pub fn dataset(dir: &Path) {
    let gen = dir.join("gen.toml");
    std::fs::write(
        &gen,
        "[dataset]\nout = 'ds'\nframes = 24\nsplits = { train = 3, valid = 1, test = 1 }\n\
         [column1d]\nmin_particles = 2\nmax_particles = 8\n",
    )
    .unwrap();
    generate(&GenerateConfig::from_file(&gen).unwrap(), false).unwrap();
}

/// `dir/<out>.toml`: 100 steps with warm-up and a window change, plus `overrides`.
pub fn config(dir: &Path, out: &str, overrides: &[&str]) -> TrainConfig {
    let path = dir.join(format!("{out}.toml"));
    std::fs::write(
        &path,
        format!(
            "[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\n[train]\nsteps = 100\nbatch = 2\n\
             lr_halve_at = [60]\nwindows = [2, 3]\nwindow_bounds = [30]\nwindow_blend = 10\n\
             warmup_max = [0, 3]\nwarmup_bounds = [40]\ncheckpoint_every = 25\nvalidate_every = 25\n\
             validate_frames = 5\nout = '{out}'\n[eval]\nframes = 10\n"
        ),
    )
    .unwrap();
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    TrainConfig::from_file(&path, &overrides).unwrap()
}

/// The log without wall-clock times.
pub fn log(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("seconds");
            v
        })
        .collect()
}
