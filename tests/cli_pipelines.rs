//! The `dmcf` binary as a pipeline sees it: `rollout` checks the scene against the model and
//! watches the rollout, long commands print progress lines without a terminal, and Ctrl-C
//! saves what was done.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::train_data::{config, dataset};
use dmcf_core::Network;

fn dmcf(args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dmcf"));
    c.args(args).current_dir(env!("CARGO_MANIFEST_DIR"));
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

/// The tiny column dataset, its config `dir/c.toml` and an untrained network of it saved as
/// `dir/random.ckpt`; the first test scene.
fn column(dir: &Path) -> (PathBuf, PathBuf) {
    dataset(dir);
    let cfg = config(dir, "c", &[]);
    #[allow(deprecated)]
    let net = Network::init_seeded(&cfg.model, &burn::tensor::Device::ndarray(), 0);
    let ck = dir.join("random.ckpt");
    dmcf_train::train::checkpoint::save(&ck, &dmcf_train::train::checkpoint::CheckpointMeta::default(), &net, None)
        .unwrap();
    let scene = dmcf_train::train::dataset::split_files(&dir.join("ds"), "test").unwrap()[0].clone();
    (ck, scene)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// An untrained column network lets the fluid fall through its floor: the rollout's frames are
/// written, and the command says it blew up and exits non-zero; the progress shows as lines.
#[test]
fn a_rollout_that_blows_up_is_written_and_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (ck, scene) = column(dir);
    let out = dir.join("out");
    let c = dir.join("c.toml");
    let args = ["rollout", s(&c), "--checkpoint", s(&ck), "--scene", s(&scene), "--steps", "60", "--out", s(&out)];
    let (ok, stdout, err) = dmcf(&args, &[("DMCF_PROGRESS_SECONDS", "0")]);
    assert!(!ok, "{stdout}");
    assert!(err.contains("blew up") && err.contains("left the domain at frame"), "{err}");
    assert!(err.contains("rollout: 60/60 steps (100 %)"), "progress lines without a terminal: {err}");
    let name = scene.file_name().unwrap().to_string_lossy().replace(".msgpack.zst", "_pred.msgpack.zst");
    assert_eq!(dmcf_data::read_frames(&out.join(name)).unwrap().len(), 61, "every frame is written");
}

/// Scenes the model cannot run are errors naming what is wrong, before the first step.
#[test]
fn a_scene_the_model_cannot_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (ck, scene) = column(dir);
    let frames = dmcf_data::read_frames(&scene).unwrap();
    let c = dir.join("c.toml");
    let bad = |name: &str, edit: &dyn Fn(&mut dmcf_data::Frame)| {
        let mut f = frames.clone();
        edit(&mut f[0]);
        let p = dir.join(format!("{name}.msgpack.zst"));
        dmcf_data::write_frames(&p, &f).unwrap();
        let out = dir.join(format!("out-{name}"));
        let (ok, _, err) =
            dmcf(&["rollout", s(&c), "--checkpoint", s(&ck), "--scene", s(&p), "--steps", "3", "--out", s(&out)], &[]);
        assert!(!ok, "{name} ran");
        assert!(!out.exists(), "{name}: nothing written");
        err
    };
    let e = bad("spread-in-x", &|f| f.pos.iter_mut().enumerate().for_each(|(i, p)| p[0] = 0.01 * i as f32));
    assert!(e.contains("the model is 1D") && e.contains("along x"), "{e}");
    let e = bad("negative-mass", &|f| f.m[0] = -1.0);
    assert!(e.contains("mass -1"), "{e}");
    let e = bad("zero-normal", &|f| f.boundary.as_mut().unwrap().normals[0] = [0.0; 3]);
    assert!(e.contains("wall particle 0") && e.contains("not a unit vector"), "{e}");
    let e = bad("far", &|f| f.pos[1][1] = 1e30);
    assert!(e.contains("from the origin"), "{e}");
    let e = bad("nan", &|f| f.vel[0][1] = f32::NAN);
    assert!(e.contains("non-finite") && e.contains("vel"), "{e}");
}

/// Ctrl-C during `train` saves a checkpoint of the last step and exits non-zero; `--resume`
/// continues from it. `train` without a terminal prints progress lines.
#[cfg(unix)]
#[test]
fn an_interrupted_training_saves_its_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    config(dir, "c", &[]);
    let c = dir.join("c.toml");
    // Checkpoints only at the end of 100000 steps: only the interrupt can write one early.
    let sets = ["--set", "train.steps=100000", "--set", "train.checkpoint_every=100000", "--no-eval"];
    let child = Command::new(env!("CARGO_BIN_EXE_dmcf"))
        .args(["train", s(&c)])
        .args(sets)
        .env("DMCF_PROGRESS_SECONDS", "0")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = dir.join("c/train.jsonl");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&log).map(|l| l.lines().count()).unwrap_or(0) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "no training steps within 2 minutes");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // SAFETY: kill only sends a signal to the child we spawned.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("interrupted after step") && err.contains("--resume"), "{err}");
    assert!(err.contains("train: ") && err.contains("/100000 steps"), "progress lines without a terminal: {err}");
    let ck = dmcf_train::train::checkpoint::load(&dir.join("c/last.ckpt")).unwrap();
    assert!(ck.meta.step >= 3, "checkpoint of step {}", ck.meta.step);
    let logged = std::fs::read_to_string(&log).unwrap().lines().count();
    assert_eq!(ck.meta.step, logged, "the checkpoint holds every logged step");
    let steps = format!("train.steps={}", ck.meta.step + 2);
    let resume = ["train", s(&c), "--resume", "--set", "train.checkpoint_every=100000", "--set", &steps, "--no-eval"];
    let (ok, _, err) = dmcf(&resume, &[]);
    assert!(ok, "{err}");
    assert_eq!(dmcf_train::train::checkpoint::load(&dir.join("c/last.ckpt")).unwrap().meta.step, ck.meta.step + 2);
}
