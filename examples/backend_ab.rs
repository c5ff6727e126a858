//! NdArray against Flex on one training run, interleaved step by step (NdArray, Flex, NdArray,
//! …) in one process, so that this machine's drift hits both sides alike. Both trainers start
//! from the same config and seed, so they take the same draws (scenes, windows, warm-ups) and
//! do the same work; their losses are compared too. With `--rollouts R`, each side's trained
//! model then rolls out the first scene of the evaluation split R times in turn (inference:
//! `eval.frames` frames, s per frame).
//!
//! ```text
//! cargo run --release --features flex --example backend_ab -- CONFIG [--steps 100] [--rollouts 0] [--set KEY=VALUE]
//! ```
//!
//! Each side writes its run under a temporary directory (removed at the end). Validation and
//! checkpoints are switched off; `--set` overrides any other key of both sides.

use std::time::Instant;

use clap::Parser;
use dmcf_train::train::config::TrainConfig;
use dmcf_train::train::trainer::Trainer;

#[derive(Parser, Debug)]
struct Args {
    /// A training config.
    config: std::path::PathBuf,
    /// Steps per side.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Interleaved rollouts per side of the first evaluation scene, after the training steps.
    #[arg(long, default_value_t = 0)]
    rollouts: usize,
    /// Override a config key on both sides.
    #[arg(long = "set")]
    overrides: Vec<String>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let tmp = tempfile::tempdir()?;
    let side = |backend: &str| -> anyhow::Result<Trainer> {
        let mut set = args.overrides.clone();
        set.extend([
            format!("train.backend={backend}"),
            format!("train.steps={}", args.steps),
            format!("train.out={}", tmp.path().join(backend).display()),
            "train.validate_every=1000000000".into(),
            "train.checkpoint_every=1000000000".into(),
        ]);
        Trainer::new(TrainConfig::from_file(&args.config, &set)?, false)
    };
    let mut sides = [side("ndarray")?, side("flex")?];
    let mut seconds = [Vec::new(), Vec::new()];
    let mut worst_loss = 0.0f64;
    for _ in 0..args.steps {
        let mut loss = [0.0f64; 2];
        for (k, t) in sides.iter_mut().enumerate() {
            let t0 = Instant::now();
            loss[k] = t.train_step()?.loss;
            seconds[k].push(t0.elapsed().as_secs_f64());
        }
        worst_loss = worst_loss.max((loss[0] - loss[1]).abs() / loss[0].abs().max(1e-30));
    }
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let (a, b) = (median(&seconds[0]), median(&seconds[1]));
    let (ta, tb): (f64, f64) = (seconds[0].iter().sum(), seconds[1].iter().sum());
    println!(
        "{}: {} steps per side, interleaved, {} threads",
        args.config.display(),
        args.steps,
        rayon::current_num_threads()
    );
    println!("ndarray  median {a:.4} s per step, total {ta:.2} s");
    println!("flex     median {b:.4} s per step, total {tb:.2} s");
    println!("flex / ndarray: median {:.3}, total {:.3}; losses within {worst_loss:.1e} (relative)", b / a, tb / ta);
    if args.rollouts > 0 {
        rollouts(&sides, args.rollouts, &median)?;
    }
    Ok(())
}

/// Interleaved rollouts of the first evaluation scene by each side's model.
fn rollouts(sides: &[Trainer; 2], reps: usize, median: &dyn Fn(&[f64]) -> f64) -> anyhow::Result<()> {
    use burn::module::Module;
    let cfg = &sides[0].cfg;
    let (dataset, _) = cfg.eval_dataset().ok_or_else(|| anyhow::anyhow!("the config has no evaluation dataset"))?;
    let file = dmcf_train::train::dataset::split_files(&dataset, &cfg.eval.split)?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: the {} split is empty", dataset.display(), cfg.eval.split))?;
    let scene = dmcf_train::train::dataset::SceneData::read(&file, cfg.model.gravity)?;
    let frames = cfg.eval.frames.min(scene.frames.len().saturating_sub(1)).max(1);
    let nets = [sides[0].model.valid(), sides[1].model.valid()];
    let mut per_frame = [Vec::new(), Vec::new()];
    let mut last = [Vec::new(), Vec::new()];
    for _ in 0..reps {
        for (k, net) in nets.iter().enumerate() {
            let (out, s) = dmcf_train::eval::predict(net, &scene, frames)?;
            per_frame[k].push(s);
            last[k] = out.last().map(|f| f.pos.clone()).unwrap_or_default();
        }
    }
    let apart =
        last[0].iter().flatten().zip(last[1].iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    let (a, b) = (median(&per_frame[0]), median(&per_frame[1]));
    println!("{}: {frames} frames, {reps} rollouts per side", file.display());
    println!("ndarray  median {a:.5} s per frame");
    println!("flex     median {b:.5} s per frame");
    println!("flex / ndarray: {:.3}; last frames {apart:.1e} m apart", b / a);
    Ok(())
}
