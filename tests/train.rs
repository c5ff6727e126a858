//! The trainer end to end on a tiny generated 1D column dataset: a resumed run continues
//! bit-for-bit (2 × 50 steps = 100 steps), its log too. Alone in its process (see `train_errors.rs`).

mod common;

use common::train_data::{config, dataset, log};
use dmcf_train::train::trainer::Trainer;

#[test]
fn resumed_training_equals_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);

    let mut a = Trainer::new(config(dir, "a", &[]), false).unwrap();
    a.run(None, false).unwrap();

    // Run b also keeps every checkpoint (`train.keep_checkpoints`), across the resume.
    let cfg_b = config(dir, "b", &["train.keep_checkpoints=true"]);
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
        let sd = dmcf_train::train::dataset::SceneData::read(
            &dmcf_train::train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0],
            [0.0, -10.0, 0.0],
        )
        .unwrap();
        dmcf_train::eval::predict(&net, &sd, 3).unwrap().0.last().unwrap().pos.clone()
    };
    let (pa, pb) = (probe(&a), probe(&b));
    assert!(pa.iter().flatten().zip(pb.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(dir.join("b/best.ckpt").exists() && dir.join("b/last.ckpt").exists());
    assert!(!dir.join("a/step25.ckpt").exists(), "off by default");

    // The kept checkpoints: one per checkpoint step, parameters only, the last one the final
    // model (bit for bit), an earlier one not.
    use dmcf_core::network::average::float_params;
    #[allow(deprecated)]
    let dev = burn::tensor::Device::ndarray();
    let params = |f: &str| {
        let ck = dmcf_train::train::checkpoint::load(&dir.join("b").join(f)).unwrap();
        (ck.meta.step, float_params(&ck.model(dmcf_core::Network::init(&b.cfg.model, &dev)).unwrap()))
    };
    let last = params("last.ckpt").1;
    for step in [25, 50, 75, 100] {
        let (s, p) = params(&dmcf_train::train::run_files::step_checkpoint_name(step));
        assert_eq!(s, step);
        let same = p.iter().zip(&last).all(|(x, y)| x.0.iter().zip(&y.0).all(|(u, v)| u.to_bits() == v.to_bits()));
        assert_eq!(same, step == 100, "step{step}.ckpt against the final parameters");
    }
    let size = |f: &str| std::fs::metadata(dir.join("b").join(f)).unwrap().len();
    assert!(size("step100.ckpt") < size("last.ckpt"), "no optimiser state in a kept checkpoint");
}
