//! Training and evaluation on the other backends (`[train] backend = "wgpu"` or `"flex"`)
//! follow the NdArray run. Built only with `--features wgpu` / `--features flex`; wgpu needs a
//! Vulkan driver (Mesa's lavapipe on a machine without a GPU: `apt-get install
//! mesa-vulkan-drivers libvulkan1`):
//!
//! ```text
//! cargo test --features wgpu --test backend_training --test dlf_pretrained --test dmcf_pretrained
//! cargo test --features flex --test backend_training
//! ```
//!
//! Without the feature, the same config key is a clear error (`tests/cli.rs`).
#![cfg(any(feature = "wgpu", feature = "flex"))]

mod common;

use common::max_abs_diff;
use common::train_data::{assert_same_steps, config, dataset, log, probe};
use dmcf_train::train::trainer::Trainer;

/// A CPU run to step 40 is checkpointed; from there the CPU run and a run on `backend` resumed
/// from its checkpoint train 20 more steps each (warm-ups, T = 3, a learning-rate halving at 60,
/// a validation at 50): same draws, so the same warm-up lengths and windows, and per-step losses
/// within float round-off of two backends over 20 Adam steps.
fn training_follows_the_cpu_run(backend: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let mut cpu = Trainer::new(config(dir, "cpu", &["train.steps=60"]), false).unwrap();
    cpu.run(Some(40), false).unwrap();
    std::fs::create_dir_all(dir.join(backend)).unwrap();
    std::fs::copy(dir.join("cpu/last.ckpt"), dir.join(backend).join("last.ckpt")).unwrap();
    cpu.run(None, false).unwrap();

    let set = format!("train.backend={backend}");
    let mut other = Trainer::new(config(dir, backend, &["train.steps=60", &set]), true).unwrap();
    assert_eq!(other.step, 40);
    assert!(!dmcf_core::device::is_ndarray(&other.model.device()), "the resumed model lives on {backend}");
    other.run(None, false).unwrap();

    assert_same_steps(&log(&dir.join("cpu/train.jsonl"))[40..], &log(&dir.join(backend).join("train.jsonl")), 20, 1e-5);

    // The trained models give the same rollout, each on its own backend.
    use burn::module::Module;
    let d = max_abs_diff(&probe(&cpu.model.valid(), dir, 10), &probe(&other.model.valid(), dir, 10));
    eprintln!("10-frame rollout of the two trained models: max |Δx| {d:.2e} m");
    assert!(d < 1e-4, "the two trained models' rollouts differ by {d} m");
}

/// A fresh run on `backend` starts from the CPU's weights for the same seed (they are drawn on
/// the CPU), so its first steps follow the CPU run's.
fn a_fresh_run_starts_from_the_cpu_weights(backend: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    Trainer::new(config(dir, "cpu", &["train.steps=5"]), false).unwrap().run(None, false).unwrap();
    let set = format!("train.backend={backend}");
    Trainer::new(config(dir, backend, &["train.steps=5", &set]), false).unwrap().run(None, false).unwrap();
    assert_same_steps(&log(&dir.join("cpu/train.jsonl")), &log(&dir.join(backend).join("train.jsonl")), 5, 1e-5);
}

/// Data-parallel workers on two devices, the CPU and `backend` (`train.devices`): worker 1's
/// gradients come back from `backend` before the sum, and the run takes the steps of one worker
/// on the CPU. (Several GPUs are the same code with `wgpu:0`, `wgpu:1`, …; none was at hand.)
fn workers_on_the_cpu_and_another_device_give_the_single_worker_steps(backend: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let short = ["train.steps=20", "train.warmup_bounds=[8]", "train.window_bounds=[10]"];
    let mut one = Trainer::new(config(dir, "one", &short), false).unwrap();
    one.run(None, false).unwrap();
    let devices = format!(r#"train.devices=["ndarray", "{backend}"]"#);
    let placed: Vec<&str> = short.iter().copied().chain(["train.workers=2", devices.as_str()]).collect();
    let mut two = Trainer::new(config(dir, "two", &placed), false).unwrap();
    two.run(None, false).unwrap();
    assert_same_steps(&log(&dir.join("one/train.jsonl")), &log(&dir.join("two/train.jsonl")), 20, 1e-5);
    use burn::module::Module;
    let d = max_abs_diff(&probe(&one.model.valid(), dir, 10), &probe(&two.model.valid(), dir, 10));
    eprintln!("10-frame rollouts of the two models: max |Δx| {d:.2e} m");
    assert!(d < 1e-4, "the models differ by {d} m");
}

#[cfg(feature = "wgpu")]
#[test]
fn training_on_wgpu_follows_the_cpu_run() {
    training_follows_the_cpu_run("wgpu");
}

#[cfg(feature = "wgpu")]
#[test]
fn a_fresh_wgpu_run_starts_from_the_cpu_weights() {
    a_fresh_run_starts_from_the_cpu_weights("wgpu");
}

#[cfg(feature = "wgpu")]
#[test]
fn workers_on_the_cpu_and_wgpu_give_the_single_worker_steps() {
    workers_on_the_cpu_and_another_device_give_the_single_worker_steps("wgpu");
}

#[cfg(feature = "flex")]
#[test]
fn training_on_flex_follows_the_cpu_run() {
    training_follows_the_cpu_run("flex");
}

#[cfg(feature = "flex")]
#[test]
fn a_fresh_flex_run_starts_from_the_cpu_weights() {
    a_fresh_run_starts_from_the_cpu_weights("flex");
}

#[cfg(feature = "flex")]
#[test]
fn workers_on_the_cpu_and_flex_give_the_single_worker_steps() {
    workers_on_the_cpu_and_another_device_give_the_single_worker_steps("flex");
}
