//! The trainer's failure path and the SPH baseline on a tiny generated 1D column dataset (a
//! separate process from `train.rs`: Burn's random generator is per process, and the resume
//! test must not share it with another trainer running at the same time).

mod common;

use common::train_data::{config, dataset};
use dmcf_train::train::config::TrainConfig;
use dmcf_train::train::trainer::Trainer;

#[test]
fn a_blow_up_stops_with_the_step_and_keeps_the_last_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let mut t = Trainer::new(config(dir, "c", &["train.lr=1e12", "train.checkpoint_every=1"]), false).unwrap();
    let err = format!("{:#}", t.run(None, false).unwrap_err());
    assert!(err.contains("step") && err.contains("non-finite"), "{err}");
    assert!(err.contains("last good checkpoint"), "{err}");
    let ck = dmcf_train::train::checkpoint::load(&dir.join("c/last.ckpt")).unwrap();
    assert!(ck.meta.step >= 1 && ck.meta.step < 100, "checkpoint of step {}", ck.meta.step);
}

/// The SPH baseline with the ground truth's own sub-step limit reproduces the ground truth (it
/// restarts from the stored float32 frame 0), and a coarser step differs.
#[test]
fn sph_baseline_with_the_data_step_reproduces_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let m = dmcf_train::eval::baseline::manifest(&dir.join("ds")).unwrap();
    let file = &dmcf_train::train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0];
    let sd = dmcf_train::train::dataset::SceneData::read(file, [0.0, -10.0, 0.0]).unwrap();
    let fine = m.config.family.scene(m.seed, 0).solver.max_dt();
    let err = |dt: f64| {
        let (frames, _) = dmcf_train::eval::baseline::sph_rollout(&m, &sd, 20, dt).unwrap();
        assert_eq!(frames.len(), 21);
        frames[20].pos.iter().zip(&sd.frames[20].pos).map(|(a, b)| (a[1] - b[1]).abs()).fold(0.0f32, f32::max)
    };
    let (e_fine, e_coarse) = (err(fine), err(0.0025));
    assert!(e_fine < 1e-5, "same step: {e_fine} m");
    assert!(e_coarse > e_fine, "a coarser step should differ more ({e_coarse} vs {e_fine})");
}

/// `train.init` starts a fresh run (step 0, schedules from their start, no best validation) from
/// another run's parameters, `data.extra` adds its datasets' train scenes, and an init checkpoint
/// of another model is refused naming the file and the key.
#[test]
fn fine_tuning_starts_from_the_checkpoints_parameters_on_the_extra_scenes_too() {
    use common::train_data::probe;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    common::train_data::column_dataset(dir, "ds2", 7, "{ train = 2 }");
    let mut a = Trainer::new(config(dir, "a", &["train.steps=10"]), false).unwrap();
    a.run(None, false).unwrap();
    let trained = probe(&burn::module::Module::valid(&a.model), dir, 3);
    let base = Trainer::new(config(dir, "base", &[]), false).unwrap();
    assert_eq!(base.train_scenes(), 3);
    let fresh = probe(&burn::module::Module::valid(&base.model), dir, 3);

    let extra = "data.extra=[{ dataset = 'ds2', generate = 'gen-ds2.toml' }]";
    let ft_cfg = config(dir, "ft", &["train.init='a/last.ckpt'", extra]);
    assert_eq!(ft_cfg.train.init.as_deref(), Some(dir.join("a/last.ckpt").as_path()));
    let mut ft = Trainer::new(ft_cfg, false).unwrap();
    assert_eq!((ft.step, ft.best_valid), (0, None));
    assert_eq!(ft.train_scenes(), 5, "3 scenes of ds + 2 of ds2");
    let started = probe(&burn::module::Module::valid(&ft.model), dir, 3);
    let same = |x: &[[f32; 3]], y: &[[f32; 3]]| {
        x.iter().flatten().zip(y.iter().flatten()).all(|(p, q)| p.to_bits() == q.to_bits())
    };
    assert!(same(&started, &trained), "the fine-tuning run starts from the checkpoint's parameters");
    assert!(!same(&started, &fresh), "and not from the seed's");
    ft.run(Some(2), false).unwrap();
    let logged = common::train_data::log(&dir.join("ft/train.jsonl"));
    assert_eq!(logged.first().unwrap()["step"], 1, "the step count starts afresh");

    let other = config(dir, "bad", &["train.init='a/last.ckpt'", "model.use_acc=true"]);
    let err = format!("{:#}", Trainer::new(other, false).err().unwrap());
    assert!(err.contains("a/last.ckpt") && err.contains("train.init") && err.contains("[model]"), "{err}");
    // Rotation normalisation changes what the parameters are fed, not which there are: a
    // fine-tuning may switch it (to learn every wall without it), a resumed run may not.
    let renorm = config(dir, "rn", &["train.init='a/last.ckpt'", "model.rotation_normalisation=true"]);
    let rn = Trainer::new(renorm, false).unwrap();
    let started = probe(&burn::module::Module::valid(&rn.model), dir, 3);
    assert!(same(&started, &trained), "gravity along -y: the normalisation is the identity");
    // So does the frame of weightless scenes.
    let frame = config(dir, "wf", &["train.init='a/last.ckpt'", "model.weightless_frame='velocity'"]);
    assert!(Trainer::new(frame, false).is_ok(), "train.init may change model.weightless_frame");
    let err = TrainConfig::from_file(&dir.join("wf.toml"), &["model.weightless_frame='sideways'".into()]).unwrap_err();
    let err = format!("{err:#}");
    assert!(err.contains("wf.toml") && err.contains("model.weightless_frame:") && err.contains("sideways"), "{err}");
    let mut resumed = config(dir, "a", &["model.rotation_normalisation=true"]);
    resumed.train.steps = 20;
    let err = format!("{:#}", Trainer::new(resumed, true).err().unwrap());
    assert!(err.contains("resume") && err.contains("[model]"), "{err}");
    // A missing init checkpoint or extra dataset is an error naming the key, not a panic.
    let missing = config(dir, "m1", &["train.init='nope.ckpt'"]);
    let err = format!("{:#}", Trainer::new(missing, false).err().unwrap());
    assert!(err.contains("train.init") && err.contains("nope.ckpt"), "{err}");
    let missing = config(dir, "m2", &["data.extra=[{ dataset = 'nope' }]"]);
    let err = format!("{:#}", Trainer::new(missing, false).err().unwrap());
    assert!(err.contains("data.extra") && err.contains("nope"), "{err}");
}
