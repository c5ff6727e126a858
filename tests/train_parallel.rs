//! Data-parallel training on the tiny generated 1D column dataset (a process of its own, like
//! `train.rs`: Burn's random generator is per process).

mod common;

use burn::module::Module;
use common::max_abs_diff;
use common::train_data::{assert_same_steps, config, dataset, log, probe};
use dmcf_train::train::trainer::Trainer;

/// Data-parallel training (`train.workers = 2`: the batch's two scenes on two model replicas
/// with their own autodiff graphs, gradients summed) takes the steps of one worker: the same
/// draws, losses equal to float round-off, and the same model after 30 steps. The same with
/// the workers placed explicitly (`train.devices`, here both on the CPU), which moves each
/// worker's gradients to the model's device before the sum.
#[test]
fn data_parallel_workers_give_the_single_worker_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let short = ["train.steps=30", "train.warmup_bounds=[10]", "train.window_bounds=[15]"];
    let mut one = Trainer::new(config(dir, "one", &short), false).unwrap();
    one.run(None, false).unwrap();
    let la = log(&dir.join("one/train.jsonl"));
    assert!(la.iter().any(|r| r["warmup"].as_u64().unwrap() > 0), "warm-up not exercised");
    let p1 = probe(&one.model.valid(), dir, 3);
    for (name, extra) in
        [("two", vec!["train.workers=2"]), ("placed", vec!["train.workers=2", r#"train.devices=["ndarray", "cpu"]"#])]
    {
        let overrides: Vec<&str> = short.iter().copied().chain(extra).collect();
        let mut two = Trainer::new(config(dir, name, &overrides), false).unwrap();
        two.run(None, false).unwrap();
        assert_same_steps(&la, &log(&dir.join(format!("{name}/train.jsonl"))), 30, 1e-4);
        // The parameters agree: the same rollout on a probe scene to 1e-6 m.
        let worst = max_abs_diff(&p1, &probe(&two.model.valid(), dir, 3));
        assert!(worst < 1e-6, "{name}: models differ by {worst} m after 30 steps");
    }
}

/// A device that is not a device is an error naming the config and the key.
#[test]
fn a_bad_worker_device_names_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let err = Trainer::new(config(dir, "bad", &["train.workers=2", r#"train.devices=["ndarray", "tpu:0"]"#]), false)
        .err()
        .expect("an unknown device is an error")
        .to_string();
    assert!(err.contains("train.devices") && err.contains("tpu:0") && err.contains("bad.toml"), "{err}");
}
