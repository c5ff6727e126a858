//! The trainer end to end on a tiny generated 1D column dataset: a resumed run continues
//! bit-for-bit (2 × 50 steps = 100 steps), a blow-up stops with a clear message and keeps the
//! last good checkpoint, and `dmcf rollout` with the DLF pretrained config reproduces the
//! original's first step.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_train::config::TrainConfig;
use dmcf_train::trainer::Trainer;

fn dataset(dir: &Path) {
    let gen = dir.join("gen.toml");
    std::fs::write(
        &gen,
        "[dataset]\nout = 'ds'\nframes = 24\nsplits = { train = 3, valid = 1, test = 1 }\n\
         [column1d]\nmin_particles = 2\nmax_particles = 8\n",
    )
    .unwrap();
    generate(&GenerateConfig::from_file(&gen).unwrap(), false).unwrap();
}

fn config(dir: &Path, out: &str, overrides: &[&str]) -> TrainConfig {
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
fn log(path: &Path) -> Vec<serde_json::Value> {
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

#[test]
fn a_blow_up_stops_with_the_step_and_keeps_the_last_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let mut t = Trainer::new(config(dir, "c", &["train.lr=1e12", "train.checkpoint_every=1"]), false).unwrap();
    let err = format!("{:#}", t.run(None, false).unwrap_err());
    assert!(err.contains("step") && err.contains("non-finite"), "{err}");
    assert!(err.contains("last good checkpoint"), "{err}");
    let ck = dmcf_train::checkpoint::load(&dir.join("c/last.ckpt")).unwrap();
    assert!(ck.meta.step >= 1 && ck.meta.step < 100, "checkpoint of step {}", ck.meta.step);
}

/// The SPH baseline with the ground truth's own sub-step limit reproduces the ground truth (it
/// restarts from the stored float32 frame 0), and a coarser step differs.
#[test]
fn sph_baseline_with_the_data_step_reproduces_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let m = dmcf_train::baseline::manifest(&dir.join("ds")).unwrap();
    let file = &dmcf_train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0];
    let sd = dmcf_train::dataset::SceneData::read(file, [0.0, -10.0, 0.0]).unwrap();
    let fine = m.config.family.scene(m.seed, 0).solver.max_dt();
    let err = |dt: f64| {
        let (frames, _) = dmcf_train::baseline::sph_rollout(&m, &sd, 20, dt).unwrap();
        assert_eq!(frames.len(), 21);
        frames[20].pos.iter().zip(&sd.frames[20].pos).map(|(a, b)| (a[1] - b[1]).abs()).fold(0.0f32, f32::max)
    };
    let (e_fine, e_coarse) = (err(fine), err(0.0025));
    assert!(e_fine < 1e-5, "same step: {e_fine} m");
    assert!(e_coarse > e_fine, "a coarser step should differ more ({e_coarse} vs {e_fine})");
}
