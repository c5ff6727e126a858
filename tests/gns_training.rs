//! GNS through the trainer on a tiny generated 1D column dataset: the normalisation statistics
//! are the training data's and are never trained, velocity noise and the history run, and a
//! resumed run continues bit for bit (2 × 10 steps = 20 steps). Alone in its process (Burn's
//! random generator is per process; see `train_errors.rs`).

mod common;

use common::train_data::{config, dataset, log};
use dmcf_train::train::trainer::{gns_statistics, Trainer};

#[test]
fn gns_trains_resumes_and_keeps_its_statistics() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let sets = [
        "model.preset='gns2d'",
        "model.dims=1",
        "model.use_acc=false",
        "model.gns={ latent = 16, message_passing = 2, velocities = 3, type_embedding = 4 }",
        "train.steps=20",
        "train.validate_every=5",
        "train.checkpoint_every=5",
        "train.velocity_noise=0.05",
        "train.warmup_bounds=[10]",
        "train.window_bounds=[5]",
    ];
    let mut a = Trainer::new(config(dir, "a", &sets), false).unwrap();
    let before = a.model.gns.as_ref().unwrap().normalisation.statistics();
    let data = dmcf_train::train::dataset::read_split(&dir.join("ds"), "train", a.cfg.model.gravity).unwrap();
    assert_eq!(before, gns_statistics(&data, a.cfg.model.dt), "the statistics of the training data");
    assert!(before.velocity_std[1] != 1.0 && before.acceleration_std[1] != 1.0, "{before:?}");
    a.run(None, false).unwrap();
    assert_eq!(a.model.gns.as_ref().unwrap().normalisation.statistics(), before, "never trained");

    let cfg_b = config(dir, "b", &sets);
    let mut b = Trainer::new(cfg_b.clone(), false).unwrap();
    b.run(Some(10), false).unwrap();
    drop(b);
    let mut b = Trainer::new(cfg_b, true).unwrap();
    assert_eq!(b.step, 10);
    assert_eq!(b.model.gns.as_ref().unwrap().normalisation.statistics(), before, "read from the checkpoint");
    b.run(None, false).unwrap();
    let (la, lb) = (log(&dir.join("a/train.jsonl")), log(&dir.join("b/train.jsonl")));
    assert_eq!(la.len(), 20);
    assert_eq!(la, lb, "per-step losses of the two runs");
    assert!(la.iter().any(|r| r["warmup"].as_u64().unwrap() > 0), "warm-up (with the history) ran");
    let probe = |t: &Trainer| {
        use burn::module::Module;
        common::train_data::probe(&t.model.valid(), dir, 4)
    };
    let (pa, pb) = (probe(&a), probe(&b));
    assert!(pa.iter().flatten().all(|v| v.is_finite()));
    assert!(pa.iter().flatten().zip(pb.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits()));
}
