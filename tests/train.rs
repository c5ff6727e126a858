//! The trainer end to end on a tiny generated 1D column dataset: a resumed run continues
//! bit-for-bit (2 × 50 steps = 100 steps), its log too. Alone in its process (see `train_errors.rs`).

mod common;

use common::train_data::{config, dataset, log};
use dmcf_train::trainer::Trainer;

#[test]
fn resumed_training_equals_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);

    let mut a = Trainer::new(config(dir, "a", &[]), false).unwrap();
    a.run(None, false).unwrap();

    let cfg_b = config(dir, "b", &[]);
    let mut b = Trainer::new(cfg_b.clone(), false).unwrap();
    b.run(Some(50), false).unwrap();
    drop(b);
    // As if the process had gone on past its checkpoint at step 50 and been killed mid-line:
    // the resumed run logs those steps once, not twice.
    let log_b = dir.join("b/train.jsonl");
    let mut text = std::fs::read_to_string(&log_b).unwrap();
    text.push_str("{\"step\":51,\"loss\":1.0}\n{\"step\":52,\"lo");
    std::fs::write(&log_b, text).unwrap();
    let mut b = Trainer::new(cfg_b, true).unwrap();
    assert_eq!(b.step, 50);
    b.run(None, false).unwrap();

    let (la, lb) = (log(&dir.join("a/train.jsonl")), log(&dir.join("b/train.jsonl")));
    assert_eq!(la.len(), 100);
    assert_eq!(la, lb, "per-step losses, learning rates, T, W and validation of the two runs");
    // Warm-up and the window change were exercised.
    assert!(la.iter().any(|r| r["warmup"].as_u64().unwrap() > 0));
    assert!(la.iter().any(|r| r["window"] == 3));
    // And the final parameters agree bit for bit: same output on a probe scene.
    let probe = |t: &Trainer| {
        use burn::module::Module;
        let net = t.model.valid();
        let sd = dmcf_train::dataset::SceneData::read(
            &dmcf_train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0],
            [0.0, -10.0, 0.0],
        )
        .unwrap();
        dmcf_train::eval::predict(&net, &sd, 3).unwrap().0.last().unwrap().pos.clone()
    };
    let (pa, pb) = (probe(&a), probe(&b));
    assert!(pa.iter().flatten().zip(pb.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(dir.join("b/best.ckpt").exists() && dir.join("b/last.ckpt").exists());
}
