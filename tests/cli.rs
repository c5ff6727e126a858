//! The `dmcf` binary end to end: `inspect` and `compare` on the reference dataset file,
//! `rollout` with the DLF pretrained config, and clear failures on bad input.

mod common;

use std::process::Command;

fn dmcf(args: &[&str]) -> (bool, String, String) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_dmcf")).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

const FILE: &str = "tests/fixtures/msgpack/sim_0000_00.msgpack.zst";

#[test]
fn inspect_reports_the_reference_file() {
    let (ok, out, err) = dmcf(&["inspect", FILE, "--json", "-"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let s = &v[0];
    assert_eq!(s["frames"], 3);
    assert_eq!(s["fluid_particles"], serde_json::json!([50, 50]));
    assert_eq!(s["boundary_particles"], 20);
    assert!((s["dt_estimate"].as_f64().unwrap() - 0.0025).abs() < 1e-6);
    assert_eq!(s["fields"].as_array().unwrap().len(), 9);
    // A directory is searched recursively.
    let (ok, out, _) = dmcf(&["inspect", "tests/fixtures"]);
    assert!(ok && out.contains("sim_0000"), "{out}");
}

#[test]
fn compare_of_a_file_with_itself_is_zero() {
    let (ok, out, err) = dmcf(&["compare", FILE, FILE, "--json", "-"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["frames"].as_array().unwrap().len(), 3);
    for key in ["mean_distance", "rmse", "emd", "velocity_jsd", "max_density_deviation", "centre_of_mass_error"] {
        assert_eq!(v["mean"][key].as_f64().unwrap(), 0.0, "{key}");
    }
}

#[test]
fn bad_input_fails_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.msgpack.zst");
    std::fs::write(&bad, b"definitely not zstd").unwrap();
    let (ok, _, err) = dmcf(&["inspect", bad.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("bad.msgpack.zst") && err.contains("zstd"), "{err}");
    let (ok, _, err) = dmcf(&["compare", FILE, "/nonexistent.msgpack.zst"]);
    assert!(!ok && err.contains("/nonexistent.msgpack.zst"), "{err}");
    // A checkpoint where a dataset file belongs is named as one, not as a corrupt stream.
    let ckpt = dir.path().join("best.ckpt");
    std::fs::write(&ckpt, b"DMCFCKPT1\nrest of a checkpoint").unwrap();
    let (ok, _, err) = dmcf(&["inspect", ckpt.to_str().unwrap()]);
    assert!(!ok && err.contains("best.ckpt") && err.contains("a dmcf checkpoint"), "{err}");
}

/// `dmcf rollout configs/dlf-pretrained.toml` on a scene in the original format reproduces the
/// original DLF model's first step (the fixture scene, written as `*.msgpack.zst`).
#[test]
fn rollout_with_the_dlf_pretrained_config_reproduces_the_original() {
    let fx = common::Fixture::open("dlf/scene_small.safetensors");
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene_small_00.msgpack.zst");
    let pos = fx.points("pos");
    let n = pos.len();
    let frame = dmcf_data::Frame {
        frame_id: 0,
        scene_id: "scene_small".into(),
        pos,
        vel: fx.points("vel"),
        m: vec![0.125; n],
        viscosity: vec![0.01; n],
        grav: None,
        boundary: Some(dmcf_data::Boundary { pos: fx.points("box"), normals: fx.points("box_normals") }),
        id: None,
    };
    dmcf_data::write_frames(&scene, &[frame]).unwrap();
    let out = tmp.path().join("out");
    let (ok, stdout, err) = dmcf(&[
        "rollout",
        "configs/dlf-pretrained.toml",
        "--scene",
        scene.to_str().unwrap(),
        "--steps",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("2 steps"), "{stdout}");
    let frames = dmcf_data::read_frames(&out.join("scene_small_00_pred.msgpack.zst")).unwrap();
    assert_eq!(frames.len(), 3);
    let want = fx.points("step1_pos");
    let e =
        frames[1].pos.iter().zip(&want).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f32::max);
    assert!(e <= 1e-6, "step 1 differs by {e} m");
}

#[test]
fn train_config_errors_name_the_key_and_file() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "[data]\ndataset = 'x'\n[model]\npreset = 'column1d'\n[train]\nlearning_rate = 1\n").unwrap();
    let (ok, _, err) = dmcf(&["train", cfg.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("learning_rate") && err.contains("bad.toml"), "{err}");
    let (ok, _, err) = dmcf(&["train", "configs/quickstart.toml", "--set", "model.radii=[-1.0]"]);
    assert!(!ok);
    assert!(err.contains("model.radii") && err.contains("quickstart.toml"), "{err}");
}

/// A backend that is not compiled in, or not a backend, is an error naming the key and file.
#[test]
fn a_backend_that_is_not_built_is_a_clear_error() {
    let run = |backend: &str| {
        let set = format!("train.backend={backend}");
        let (ok, _, err) = dmcf(&[
            "rollout",
            "configs/dlf-pretrained.toml",
            "--scene",
            "no-such-scene.msgpack.zst",
            "--out",
            "no-such-dir",
            "--set",
            &set,
        ]);
        assert!(!ok);
        err
    };
    if cfg!(not(feature = "wgpu")) {
        let err = run("wgpu");
        assert!(err.contains("train.backend") && err.contains("dlf-pretrained.toml"), "{err}");
        assert!(err.contains("--features wgpu"), "{err}");
    }
    if cfg!(not(feature = "flex")) {
        let err = run("flex");
        assert!(err.contains("train.backend") && err.contains("--features flex"), "{err}");
    }
    let err = run("cuda");
    assert!(err.contains("backend") && err.contains("cuda") && err.contains("dlf-pretrained.toml"), "{err}");
}

/// Output into a pipe that the reader closed (`dmcf inspect DIR | head -1`) ends the command
/// quietly, as for any Unix tool, instead of a "failed printing to stdout" panic.
#[cfg(unix)]
#[test]
fn a_closed_output_pipe_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmcf"))
        .args(["inspect", "tests/fixtures"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the child writes: every write then hits a broken pipe.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success() || out.status.signal() == Some(libc::SIGPIPE), "{:?}: {err}", out.status);
}

/// `dmcf eval` names its report and pictures by what it evaluated, so evaluating the SPH baseline or
/// another dataset (`--set eval.dataset=…`) never overwrites the test report `dmcf train` wrote.
#[test]
fn eval_reports_do_not_overwrite_the_training_report() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::train_data::dataset(dir);
    common::train_data::config(dir, "run", &[]);
    let cfg = dir.join("run.toml");
    let cfg = cfg.to_str().unwrap();
    let (ok, out, err) = dmcf(&["train", cfg]);
    assert!(ok, "{out}\n{err}");
    let trained = std::fs::read(dir.join("run/eval.json")).unwrap();

    let (ok, out, err) = dmcf(&["eval", cfg, "--baseline", "sph"]);
    assert!(ok, "{out}\n{err}");
    let sph: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("run/eval-sph-ds-test.json")).unwrap()).unwrap();
    assert!(sph["split"] == "test" && sph["mean"]["mean_distance"].as_f64().is_some_and(|d| d.is_finite()), "{sph}");
    assert!(dir.join("run/eval-sph-ds-test").is_dir(), "its pictures");

    // The network on the validation split, as if on another dataset.
    let (ok, out, err) = dmcf(&["eval", cfg, "--set", "eval.split=valid"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("eval-ds-valid.json"), "{out}");
    assert!(dir.join("run/eval-ds-valid.json").is_file() && dir.join("run/eval-ds-valid").is_dir());
    assert_eq!(std::fs::read(dir.join("run/eval.json")).unwrap(), trained, "the training's test report is untouched");

    // Every report says what made it: the tool, the config and the model.
    let valid: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("run/eval-ds-valid.json")).unwrap()).unwrap();
    let p = &valid["provenance"];
    assert!(p["tool"].as_str().is_some_and(|t| t.contains("commit") && t.contains("backends")), "{p}");
    assert_eq!(p["config_sha256"].as_str().map(str::len), Some(64), "{p}");
    assert!(p["model"].as_str().is_some_and(|m| m.contains("best.ckpt")), "{p}");
    assert!(p["checkpoint_step"].as_u64().is_some_and(|k| (1..=100).contains(&k)), "{p}");
    assert_eq!(sph["provenance"]["model"], "baseline sph");
    let trained: serde_json::Value = serde_json::from_slice(&trained).unwrap();
    assert_ne!(trained["provenance"]["config_sha256"], p["config_sha256"], "eval.split=valid changes the hash");
}

/// `dmcf average` writes the library's parameter average of its checkpoints (bit for bit), with
/// the inputs in the metadata, and refuses a checkpoint of another model, naming it.
#[test]
fn average_writes_the_mean_of_its_checkpoints() {
    use dmcf_core::network::average::{average, float_params};
    use dmcf_core::Network;
    use dmcf_train::train::checkpoint::{load, save, CheckpointMeta};

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = common::train_data::config(dir, "c", &[]);
    #[allow(deprecated)]
    let dev = burn::tensor::Device::ndarray();
    let nets: Vec<Network> = (0..3).map(|s| Network::init_seeded(&cfg.model, &dev, 10 + s)).collect();
    let mut files = Vec::new();
    for (i, net) in nets.iter().enumerate() {
        let meta = CheckpointMeta { step: 100 * (i + 1), model: cfg.model_table.clone(), ..Default::default() };
        let f = dir.join(format!("step{}.ckpt", 100 * (i + 1)));
        save(&f, &meta, net, None).unwrap();
        files.push(f.display().to_string());
    }
    let c = dir.join("c.toml").display().to_string();
    let out = dir.join("avg.ckpt").display().to_string();
    let (ok, stdout, stderr) = dmcf(&["average", &c, &files[0], &files[1], &files[2], "--out", &out]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("averaged 3 checkpoints"), "{stdout}");

    let ck = load(std::path::Path::new(&out)).unwrap();
    assert_eq!(ck.meta.step, 300);
    assert_eq!(ck.meta.best_valid, None);
    assert_eq!(ck.meta.averaged_from.len(), 3);
    assert!(ck.meta.averaged_from[1].contains("step200.ckpt (step 200)"), "{:?}", ck.meta.averaged_from);
    let got = float_params(&ck.model(Network::init(&cfg.model, &dev)).unwrap());
    let want = float_params(&average(nets).unwrap());
    assert_eq!(got.len(), want.len());
    assert!(got
        .iter()
        .zip(&want)
        .all(|(a, b)| a.1 == b.1 && a.0.iter().zip(&b.0).all(|(x, y)| x.to_bits() == y.to_bits())));

    // A checkpoint of another model: the error names it and what differs.
    let other = dir.join("other.ckpt");
    let mut table = cfg.model_table.clone();
    table.insert("preset".into(), toml::Value::String("liquid3d".into()));
    let net = Network::init_seeded(&dmcf_core::NetworkConfig::preset(dmcf_core::Preset::Liquid3d), &dev, 0);
    save(&other, &CheckpointMeta { model: table, ..Default::default() }, &net, None).unwrap();
    let (ok, _, stderr) = dmcf(&["average", &c, &files[0], &other.display().to_string(), "--out", &out]);
    assert!(!ok);
    assert!(stderr.contains("other.ckpt") && stderr.contains("averaging needs the same model"), "{stderr}");
    // One checkpoint is not an average.
    let (ok, _, stderr) = dmcf(&["average", &c, &files[0], "--out", &out]);
    assert!(!ok && stderr.contains("CHECKPOINTS"), "{stderr}");
}

/// `dmcf curves` draws the runs' logs into a PNG and names each run's best validation; it will
/// not replace an existing file without `--force`, and a missing log, a zero window and a size
/// too small are errors naming what is wrong.
#[test]
fn curves_plot_runs_and_keep_existing_files() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("ascc-seed0");
    std::fs::create_dir(&run).unwrap();
    let log: Vec<String> = (1..=300)
        .map(|s| {
            let v = if s % 100 == 0 { format!(",\"valid_mean_distance\":{}", 0.1 / s as f64) } else { String::new() };
            format!("{{\"loss\":{},\"step\":{s}{v}}}", 1.0 + 1.0 / s as f64)
        })
        .collect();
    std::fs::write(run.join("train.jsonl"), log.join("\n")).unwrap();
    let (r, out) = (run.display().to_string(), tmp.path().join("c.png"));
    let o = out.display().to_string();
    let (ok, stdout, stderr) = dmcf(&["curves", &r, "--out", &o, "--loss-window", "10"]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("ascc-seed0: 300 steps logged, best validation 0.0003 m at step 300"), "{stdout}");
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // An existing file stays unless --force.
    let (ok, _, stderr) = dmcf(&["curves", &r, "--out", &o]);
    assert!(!ok && stderr.contains("--force"), "{stderr}");
    assert_eq!(std::fs::read(&out).unwrap(), png);
    let (ok, _, stderr) = dmcf(&["curves", &r, "--out", &o, "--force", "--size", "800", "600"]);
    assert!(ok, "{stderr}");
    for (args, want) in [
        (vec!["curves", "no-such-run", "--out", "x.png"], "no-such-run"),
        (vec!["curves", &r, "--out", "x.png", "--loss-window", "0"], "--loss-window"),
        (vec!["curves", &r, "--out", "x.png", "--size", "100", "600"], "--size"),
    ] {
        let (ok, _, stderr) = dmcf(&args);
        assert!(!ok && stderr.contains(want), "{args:?}: {stderr}");
    }
    assert!(!std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("x.png").exists());
}

/// Bad numeric options are errors naming the option, never a panic or a table of zeros.
#[test]
fn bad_numbers_are_errors_naming_the_option() {
    for (args, option) in [
        (vec!["compare", FILE, FILE, "--bins", "0"], "--bins"),
        (vec!["compare", FILE, FILE, "--density-radius", "0"], "--density-radius"),
        (vec!["compare", FILE, FILE, "--density-radius", "nan"], "--density-radius"),
        (vec!["compare", FILE, FILE, "--dt", "0"], "--dt"),
        (vec!["compare", FILE, FILE, "--dt", "-1"], "--dt"),
        (vec!["compare", FILE, FILE, "--dt", "nan"], "--dt"),
        (vec!["compare", FILE, FILE, "--gravity", "0,nan,0"], "--gravity"),
        (vec!["vtk", FILE, "--out", "/nonexistent/never", "--radius", "0"], "--radius"),
        (vec!["vtk", FILE, "--out", "/nonexistent/never", "--radius", "-1"], "--radius"),
        (vec!["vtk", FILE, "--out", "/nonexistent/never", "--radius", "inf"], "--radius"),
        (vec!["eval", "configs/dlf-pretrained.toml", "--set", "eval.frames=0"], "eval.frames"),
        (vec!["train", "configs/quickstart.toml", "--set", "train.steps=0"], "train.steps"),
        (vec!["train", "configs/quickstart.toml", "--set", "train.jitter=-1"], "train.jitter"),
        (vec!["train", "configs/quickstart.toml", "--set", "train.velocity_noise=-0.1"], "train.velocity_noise"),
        (vec!["generate", "configs/data/quickstart.toml", "--shard", "2/2"], "--shard"),
        (
            vec!["rollout", "configs/dlf-pretrained.toml", "--scene", FILE, "--out", "/nonexistent/never", "--parts"],
            "--parts",
        ),
        (vec!["train", "configs/quickstart.toml", "--set", "train.loss_factor=nan"], "train.loss_factor"),
    ] {
        let (ok, _, err) = dmcf(&args);
        assert!(!ok, "{args:?} succeeded");
        assert!(err.contains(option) && !err.contains("panicked"), "{args:?}: {err}");
    }
}

/// `--gravity` takes negative components in its documented form; a comparison of nothing, or of
/// files at other time steps, is an error; a shorter prediction is compared on its frames with a
/// warning; without a time step the position metrics are still computed.
#[test]
fn compare_checks_what_it_compares() {
    for g in [["--gravity", "0,-9.81,0"], ["--gravity", "-1,-9.81,0"]] {
        let (ok, out, err) = dmcf(&["compare", FILE, FILE, g[0], g[1]]);
        assert!(ok && out.contains("3 frames compared"), "{g:?}: {err}");
    }
    let (ok, out, err) = dmcf(&["compare", FILE, FILE, "--gravity=0,-9.81,0"]);
    assert!(ok && out.contains("3 frames compared"), "{err}");

    let tmp = tempfile::tempdir().unwrap();
    let frames = dmcf_data::read_frames(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(FILE).as_path()).unwrap();
    let write = |name: &str, frames: &[dmcf_data::Frame]| {
        let p = tmp.path().join(name);
        dmcf_data::write_frames(&p, frames).unwrap();
        p.display().to_string()
    };
    let empty = write("empty.msgpack.zst", &[]);
    let (ok, _, err) = dmcf(&["compare", &empty, FILE]);
    assert!(!ok && err.contains("nothing to compare"), "{err}");
    let short = write("short.msgpack.zst", &frames[..2]);
    let (ok, out, err) = dmcf(&["compare", &short, FILE]);
    assert!(ok && out.contains("2 frames compared") && err.contains("comparing the first 2"), "{out} {err}");
    // The same motion at 8× the time step: velocities 1/8 of the displacements' rate.
    let slow: Vec<dmcf_data::Frame> = frames
        .iter()
        .map(|f| dmcf_data::Frame { vel: f.vel.iter().map(|v| v.map(|c| c / 8.0)).collect(), ..f.clone() })
        .collect();
    let slow = write("slow.msgpack.zst", &slow);
    let (ok, _, err) = dmcf(&["compare", &slow, FILE]);
    assert!(!ok && err.contains("s per frame") && err.contains("same instant"), "{err}");
    // No time step to be had: every metric but the momentum change.
    let still: Vec<dmcf_data::Frame> =
        frames.iter().map(|f| dmcf_data::Frame { vel: vec![[0.0; 3]; f.len()], ..f.clone() }).collect();
    let still = write("still.msgpack.zst", &still);
    let (ok, out, err) = dmcf(&["compare", &still, &still, "--json", "-"]);
    assert!(ok && err.contains("momentum change is left out"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["mean"]["mean_distance"].as_f64(), Some(0.0));
    assert!(v["frames"][1]["momentum_change"].is_null());
}

/// `inspect` takes the time step from the dataset's manifest, and says when it has none.
#[test]
fn inspect_takes_the_time_step_from_the_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("ds/test/sim_0000_00.msgpack.zst");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    std::fs::copy(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(FILE), &file).unwrap();
    std::fs::write(tmp.path().join("ds/manifest.json"), r#"{"dt": 0.004}"#).unwrap();
    let (ok, out, err) = dmcf(&["inspect", file.to_str().unwrap()]);
    assert!(ok && out.contains("dt (dataset manifest) 0.004 s"), "{out} {err}");
}

/// `dmcf rollout --slabs 3` (the decomposed rollout on threads of one process) writes the frames
/// of the one-process rollout: the released 2D model on a wall-free weightless layer, within 4
/// f32 ulps per coordinate plus 1e-4 of the largest velocity change (times dt for positions),
/// with the momentum kept as in one process; `--parts` keeps every rank's rows once.
#[test]
fn rollout_in_slabs_is_the_one_process_rollout() {
    use common::layer::{momentum_drift, weightless_layer};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let scene = dir.join("layer.msgpack.zst");
    weightless_layer(&scene);
    let run = |out: &str, extra: &[&str]| {
        let out = dir.join(out);
        let mut args = vec![
            "rollout",
            "configs/obstacles2d-2levels-15k-outx1250-widegrav.toml",
            "--checkpoint",
            "models/obstacles2d-2levels-15k-outx1250-widegrav/best.ckpt",
            "--scene",
            scene.to_str().unwrap(),
            "--steps",
            "6",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let (ok, stdout, err) = dmcf(&args);
        assert!(ok, "{args:?}: {err}");
        (out, stdout)
    };
    let (one, _) = run("one", &[]);
    let (three, text) = run("three", &["--slabs", "3"]);
    assert!(text.contains("rank 2 of 3: slab"), "{text}");
    let a = dmcf_data::read_frames(&one.join("layer_pred.msgpack.zst")).unwrap();
    let b = dmcf_data::read_frames(&three.join("layer_pred.msgpack.zst")).unwrap();
    assert_eq!((a.len(), b.len()), (7, 7));
    let dv = a
        .windows(2)
        .flat_map(|w| w[1].vel.iter().flatten().zip(w[0].vel.iter().flatten()).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f32::max);
    assert!(dv > 1e-3, "the model changed the velocities by {dv} m/s only");
    for (fa, fb) in a.iter().zip(&b) {
        for (x, y, scale) in [(&fa.pos, &fb.pos, dv * 0.0025), (&fa.vel, &fb.vel, dv)] {
            for (p, q) in x.iter().flatten().zip(y.iter().flatten()) {
                assert!(
                    (p - q).abs() - 4.0 * f32::EPSILON * p.abs() <= 1e-4 * scale,
                    "frame {}: {p} vs {q}",
                    fa.frame_id
                );
            }
        }
    }
    let (m1, m3) = (momentum_drift(&a), momentum_drift(&b));
    assert!(m3 <= 1e-4 && m3 <= 2.0 * m1 + 1e-6, "|ΔP| / Σ|Δv| in 3 slabs {m3}, in one process {m1}");
    let (kept, _) = run("kept", &["--slabs", "2", "--parts"]);
    let mut ids: Vec<u32> = (0..2)
        .flat_map(|r| {
            let f = dmcf_data::read_frames(&kept.join(format!("layer_pred.rank{r}of2.msgpack.zst"))).unwrap();
            f[6].id.clone().expect("part frames carry ids")
        })
        .collect();
    ids.sort();
    assert_eq!(ids, (0..720).collect::<Vec<u32>>());
}
