//! Data-parallel training on the tiny generated 1D column dataset (a process of its own, like
//! `train.rs`: Burn's random generator is per process).

mod common;

use common::train_data::{config, dataset, log};
use dmcf_train::trainer::Trainer;

/// Data-parallel training (`train.workers = 2`: the batch's two scenes on two model replicas
/// with their own autodiff graphs, gradients summed) takes the steps of one worker: the same
/// draws, losses equal to float round-off, and the same model after 30 steps.
#[test]
fn data_parallel_workers_give_the_single_worker_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let short = ["train.steps=30", "train.warmup_bounds=[10]", "train.window_bounds=[15]"];
    let mut one = Trainer::new(config(dir, "one", &short), false).unwrap();
    one.run(None, false).unwrap();
    let two_workers: Vec<&str> = short.iter().copied().chain(["train.workers=2"]).collect();
    let mut two = Trainer::new(config(dir, "two", &two_workers), false).unwrap();
    two.run(None, false).unwrap();
    let (la, lb) = (log(&dir.join("one/train.jsonl")), log(&dir.join("two/train.jsonl")));
    assert_eq!(la.len(), 30);
    assert!(la.iter().any(|r| r["warmup"].as_u64().unwrap() > 0), "warm-up not exercised");
    for (a, b) in la.iter().zip(&lb) {
        for key in ["step", "lr", "window", "warmup"] {
            assert_eq!(a[key], b[key], "{key} at step {}", a["step"]);
        }
        if let (Some(x), Some(y)) = (a["loss"].as_f64(), b["loss"].as_f64()) {
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1e-6), "step {}: loss {x} vs {y}", a["step"]);
        }
    }
    // The parameters agree: the same rollout on a probe scene to 1e-6 m.
    let probe = |t: &Trainer| {
        use burn::module::Module;
        let sd = dmcf_train::dataset::SceneData::read(
            &dmcf_train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0],
            [0.0, -10.0, 0.0],
        )
        .unwrap();
        dmcf_train::eval::predict(&t.model.valid(), &sd, 3).unwrap().0.last().unwrap().pos.clone()
    };
    let (pa, pb) = (probe(&one), probe(&two));
    let worst = pa.iter().flatten().zip(pb.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "models differ by {worst} m after 30 steps");
}
