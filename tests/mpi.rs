//! Several processes under `mpirun --oversubscribe -np 2` on this machine (loopback only), with the
//! `mpi` feature (`cargo test --features mpi --test mpi`, which `.ci/run` runs): sharded
//! generation gives the bytes of one process, 20 training steps on 2 ranks give the
//! single-process losses and validations within 1e-6 relative, and a rollout on 2 and 4 ranks
//! (slabs of the scene) gives the one-process frames and keeps the momentum.
#![cfg(feature = "mpi")]

mod common;

use std::path::Path;
use std::process::Command;

use common::layer::{momentum_drift, weightless_layer};
use common::train_data::{assert_same_steps, config, dataset, log};

/// `dmcf ARGS` on `ranks` processes (1: without mpirun), in `dir`; panics with its output if it fails.
fn dmcf(ranks: usize, dir: &Path, args: &[&str]) -> String {
    let bin = env!("CARGO_BIN_EXE_dmcf");
    let mut cmd = if ranks == 1 {
        Command::new(bin)
    } else {
        let mut c = Command::new("mpirun");
        c.args(["--oversubscribe", "-np", &ranks.to_string()])
            .args([
                "--mca",
                "btl",
                "self,tcp",
                "--mca",
                "btl_tcp_if_include",
                "lo",
                "--mca",
                "oob_tcp_if_include",
                "lo",
            ])
            .arg(bin);
        c
    };
    // CI runs as root, which Open MPI refuses unless told.
    let out = cmd
        .args(args)
        .current_dir(dir)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .expect("mpirun (Debian: openmpi-bin)");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "dmcf {args:?} on {ranks} ranks failed:\n{text}");
    text
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for split in ["train", "valid", "test"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(split)).unwrap().map(|e| e.unwrap().path()).collect();
        names.sort();
        for p in names {
            out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
        }
    }
    out.push(("manifest.json".into(), std::fs::read(dir.join("manifest.json")).unwrap()));
    out
}

#[test]
fn two_ranks_generate_the_bytes_of_one() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(
        dir.join("gen.toml"),
        "[dataset]\nout = 'ds'\nseed = 5\nframes = 12\nsplits = { train = 3, valid = 1, test = 1 }\n\
         [column1d]\nmax_particles = 6\n",
    )
    .unwrap();
    dmcf(1, dir, &["generate", "gen.toml", "--quiet"]);
    let one = files(&dir.join("ds"));
    std::fs::remove_dir_all(dir.join("ds")).unwrap();
    let text = dmcf(2, dir, &["generate", "gen.toml", "--quiet"]);
    assert!(text.contains("shard 0/2") && text.contains("shard 1/2"), "{text}");
    let two = files(&dir.join("ds"));
    assert_eq!(one.len(), two.len());
    for ((name, a), (_, b)) in one.iter().zip(&two) {
        assert!(a == b, "{name} differs");
    }
    assert!(!dir.join("ds/manifest.partial.json").exists());
}

#[test]
fn two_ranks_train_as_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    // Batch 2 with warm-up, a window change and validation: one sample per rank.
    let sets = ["train.steps=20", "train.warmup_bounds=[8]", "train.window_bounds=[6]", "train.validate_every=5"];
    for out in ["one", "two"] {
        config(dir, out, &sets);
    }
    let with_sets = |cfg: &'static str| {
        let mut a = vec!["train", cfg, "--no-eval"];
        for s in &sets {
            a.extend(["--set", s]);
        }
        a
    };
    dmcf(1, dir, &with_sets("one.toml"));
    let text = dmcf(2, dir, &with_sets("two.toml"));
    assert!(text.contains("on 2 ranks"), "{text}");
    let (a, b) = (log(&dir.join("one/train.jsonl")), log(&dir.join("two/train.jsonl")));
    assert_same_steps(&a, &b, 20, 1e-6);
    assert!(a.iter().any(|r| r["warmup"].as_u64().unwrap() > 0));
    assert!(dir.join("two/last.ckpt").exists() && dir.join("two/best.ckpt").exists());
}

/// The released 2D model (ASCC, 2 levels) on 2 and 4 ranks: the merged frames equal the one-process
/// rollout (4 f32 ulps per coordinate plus 1e-4 of the largest velocity change, in m/s·dt), the
/// total momentum changes by round-off only (as in one process), and `--parts` keeps each
/// rank's rows with their ids.
#[test]
fn two_and_four_ranks_roll_out_as_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    weightless_layer(&dir.join("layer.msgpack.zst"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = root.join("configs/obstacles2d-2levels-15k-outx1250-widegrav.toml");
    let ckpt = root.join("models/obstacles2d-2levels-15k-outx1250-widegrav/best.ckpt");
    let (cfg, ckpt) = (cfg.to_str().unwrap(), ckpt.to_str().unwrap());
    let args = |out: &'static str| {
        vec!["rollout", cfg, "--checkpoint", ckpt, "--scene", "layer.msgpack.zst", "--steps", "6", "--out", out]
    };
    dmcf(1, dir, &args("one"));
    let one = dmcf_data::read_frames(&dir.join("one/layer_pred.msgpack.zst")).unwrap();
    let dv: f32 = one
        .windows(2)
        .flat_map(|w| w[1].vel.iter().flatten().zip(w[0].vel.iter().flatten()).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f32::max);
    assert!(dv > 1e-3, "the model changed the velocities by {dv} m/s only");
    for (ranks, out) in [(2, "two"), (4, "four")] {
        let text = dmcf(ranks, dir, &args(out));
        for r in 0..ranks {
            assert!(text.contains(&format!("rank {r} of {ranks}: slab")), "{text}");
        }
        let many = dmcf_data::read_frames(&dir.join(format!("{out}/layer_pred.msgpack.zst"))).unwrap();
        assert_eq!((one.len(), many.len()), (7, 7));
        assert!(!dir.join(format!("{out}/layer_pred.rank0of{ranks}.msgpack.zst")).exists(), "merged parts are removed");
        for (a, b) in one.iter().zip(&many) {
            for (field, x, y, scale) in [("pos", &a.pos, &b.pos, dv * 0.0025), ("vel", &a.vel, &b.vel, dv)] {
                for (p, q) in x.iter().flatten().zip(y.iter().flatten()) {
                    let excess = (p - q).abs() - 4.0 * f32::EPSILON * p.abs();
                    assert!(excess <= 1e-4 * scale, "{ranks} ranks, frame {}: {field} {p} vs {q}", a.frame_id);
                }
            }
        }
        let (m1, m) = (momentum_drift(&one), momentum_drift(&many));
        let worst = one
            .iter()
            .zip(&many)
            .flat_map(|(a, b)| a.pos.iter().flatten().zip(b.pos.iter().flatten()).map(|(p, q)| (p - q).abs()))
            .fold(0.0, f32::max);
        eprintln!("{ranks} ranks: max |Δpos| {worst:.2e} m; |ΔP| / Σ|Δv| {m:.2e} (one process {m1:.2e}); largest |Δv| {dv:.3} m/s");
        assert!(m <= 1e-4 && m <= 2.0 * m1 + 1e-6, "|ΔP| / Σ|Δv| on {ranks} ranks {m}, in one process {m1}");
    }

    let mut parts = args("kept");
    parts.push("--parts");
    dmcf(2, dir, &parts);
    let mut ids = Vec::new();
    for r in 0..2 {
        let f = dmcf_data::read_frames(&dir.join(format!("kept/layer_pred.rank{r}of2.msgpack.zst"))).unwrap();
        assert_eq!(f.len(), 7);
        ids.extend(f[6].id.clone().expect("part frames carry ids"));
    }
    ids.sort();
    assert_eq!(ids, (0..720).collect::<Vec<u32>>());
}
