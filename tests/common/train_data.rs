//! A tiny generated 1D column dataset and a short training config on it, for the trainer tests.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_train::train::config::TrainConfig;

/// Writes `dir/ds`: 3 train, 1 valid, 1 test column of 2–8 particles × 24 frames.
pub fn dataset(dir: &Path) {
    column_dataset(dir, "ds", 0, "{ train = 3, valid = 1, test = 1 }");
}

/// Writes `dir/<out>` from the generator `dir/gen-<out>.toml` (also written): columns of 2–8
/// particles × 24 frames drawn from `seed`, `splits` as in a data config.
pub fn column_dataset(dir: &Path, out: &str, seed: u64, splits: &str) {
    let gen = dir.join(format!("gen-{out}.toml"));
    std::fs::write(
        &gen,
        format!(
            "[dataset]\nout = '{out}'\nseed = {seed}\nframes = 24\nsplits = {splits}\n\
             [column1d]\nmin_particles = 2\nmax_particles = 8\n"
        ),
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

/// The two logs agree row by row: the schedule (step, lr, window, warm-up) exactly, the losses and
/// validations to `rel_tol` relative.
pub fn assert_same_steps(a: &[serde_json::Value], b: &[serde_json::Value], rows: usize, rel_tol: f64) {
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(y.abs()).max(1e-30);
    assert_eq!(a.len(), rows);
    assert_eq!(b.len(), rows);
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        for key in ["step", "window", "warmup", "lr"] {
            assert_eq!(x[key], y[key], "{key} at step {}", x["step"]);
        }
        worst = worst.max(rel(x["loss"].as_f64().unwrap(), y["loss"].as_f64().unwrap()));
        if let (Some(vx), Some(vy)) = (x["valid_mean_distance"].as_f64(), y["valid_mean_distance"].as_f64()) {
            assert!(rel(vx, vy) <= rel_tol, "validation at step {}: {vx} vs {vy}", x["step"]);
        }
    }
    eprintln!("{rows} steps: losses within {worst:.1e} (relative)");
    assert!(worst <= rel_tol, "per-step losses differ by up to {worst:.1e} (relative)");
}

/// The last positions of a `frames`-frame rollout of the first test scene of `dir/ds`.
pub fn probe(net: &dmcf_core::Network, dir: &Path, frames: usize) -> Vec<[f32; 3]> {
    let sd = dmcf_train::train::dataset::SceneData::read(
        &dmcf_train::train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0],
        [0.0, -10.0, 0.0],
    )
    .unwrap();
    dmcf_train::eval::predict(net, &sd, frames).unwrap().0.last().unwrap().pos.clone()
}
