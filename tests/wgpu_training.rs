//! Training and evaluation on the wgpu backend (`[train] backend = "wgpu"`) follow the CPU run.
//! Built only with `--features wgpu`; needs a Vulkan driver (Mesa's lavapipe on a machine
//! without a GPU: `apt-get install mesa-vulkan-drivers libvulkan1`):
//!
//! ```text
//! cargo test --features wgpu --test wgpu_training --test dlf_pretrained --test dmcf_pretrained
//! ```
//!
//! Without the feature, the same config key is a clear error (`tests/cli.rs`).
#![cfg(feature = "wgpu")]

mod common;

use common::train_data::{config, dataset, log};
use dmcf_train::trainer::Trainer;

/// Relative difference of two numbers, against the larger magnitude.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-30)
}

/// A CPU run to step 40 is checkpointed; from there the CPU run and a wgpu run resumed from its
/// checkpoint train 20 more steps each (warm-ups, T = 3, a learning-rate halving at 60, a
/// validation at 50): same draws, so the same warm-up lengths and windows, and per-step losses
/// within float round-off of two backends over 20 Adam steps.
#[test]
fn training_on_wgpu_follows_the_cpu_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let mut cpu = Trainer::new(config(dir, "cpu", &["train.steps=60"]), false).unwrap();
    cpu.run(Some(40), false).unwrap();
    std::fs::create_dir_all(dir.join("gpu")).unwrap();
    std::fs::copy(dir.join("cpu/last.ckpt"), dir.join("gpu/last.ckpt")).unwrap();
    cpu.run(None, false).unwrap();

    let mut gpu = Trainer::new(config(dir, "gpu", &["train.steps=60", "train.backend=wgpu"]), true).unwrap();
    assert_eq!(gpu.step, 40);
    assert!(!dmcf_core::device::is_ndarray(&gpu.model.device()), "the resumed model lives on wgpu");
    gpu.run(None, false).unwrap();

    compare_logs(&log(&dir.join("cpu/train.jsonl"))[40..], &log(&dir.join("gpu/train.jsonl")), 20);

    // The trained models give the same rollout, each on its own backend.
    let sd = dmcf_train::dataset::SceneData::read(
        &dmcf_train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0],
        [0.0, -10.0, 0.0],
    )
    .unwrap();
    use burn::module::Module;
    let probe =
        |t: &Trainer| dmcf_train::eval::predict(&t.model.valid(), &sd, 10).unwrap().0.last().unwrap().pos.clone();
    let (pa, pb) = (probe(&cpu), probe(&gpu));
    let d = pa.iter().flatten().zip(pb.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    eprintln!("10-frame rollout of the two trained models: max |Δx| {d:.2e} m");
    assert!(d < 1e-4, "the two trained models' rollouts differ by {d} m");
}

/// A fresh run on wgpu starts from the CPU's weights for the same seed (they are drawn on the
/// CPU), so its first steps follow the CPU run's.
#[test]
fn a_fresh_wgpu_run_starts_from_the_cpu_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    Trainer::new(config(dir, "cpu", &["train.steps=5"]), false).unwrap().run(None, false).unwrap();
    Trainer::new(config(dir, "gpu", &["train.steps=5", "train.backend=wgpu"]), false)
        .unwrap()
        .run(None, false)
        .unwrap();
    compare_logs(&log(&dir.join("cpu/train.jsonl")), &log(&dir.join("gpu/train.jsonl")), 5);
}

/// The logs agree row by row: schedule exactly, losses and validations to 1e-5 relative
/// (measured on lavapipe: ≤ 2.3e-7).
fn compare_logs(a: &[serde_json::Value], b: &[serde_json::Value], rows: usize) {
    assert_eq!(a.len(), rows);
    assert_eq!(b.len(), rows);
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        for key in ["step", "window", "warmup", "lr"] {
            assert_eq!(x[key], y[key], "{key} at step {}", x["step"]);
        }
        let e = rel(x["loss"].as_f64().unwrap(), y["loss"].as_f64().unwrap());
        eprintln!("step {}: loss cpu {} wgpu {} ({e:.1e})", x["step"], x["loss"], y["loss"]);
        worst = worst.max(e);
        if let (Some(vx), Some(vy)) = (x["valid_mean_distance"].as_f64(), y["valid_mean_distance"].as_f64()) {
            assert!(rel(vx, vy) < 1e-5, "validation at step {}: {vx} vs {vy}", x["step"]);
        }
    }
    assert!(worst < 1e-5, "per-step losses differ by up to {worst:.1e} (relative)");
}
