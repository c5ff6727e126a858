//! One scene skip timed against itself turned off, interleaved (on, off, on, off, …) on one
//! frame of a dataset file, so that the machine's drift hits both sides alike; `dmcf bench
//! --skips` times whole rollouts one row after another instead.
//!
//! ```text
//! cargo run --release --example skip_ab -- FILE [--skip unused-rows] [--frame 0] [--reps 10] [--preset liquid3d] [--grad]
//! ```
//!
//! The network is randomly initialised (seed 1): a step's cost depends on the architecture and
//! the scene, not on the weights. `--grad` times forward + backward (a training step's
//! network part) instead of the forward step. Both sides' Δx are checked equal (1e-6 of the
//! largest).

use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use dmcf_core::graph::StepGraph;
use dmcf_core::network::{Network, NetworkConfig, Preset, Skips, StepInput};
use dmcf_core::simulator::{host_points, tensor_points};

#[derive(Parser, Debug)]
struct Args {
    /// A dataset file (`*.msgpack.zst`); boundary particles from its first frame.
    file: PathBuf,
    /// The skip to time (a name of `Skips::each_off`: empty-boundary, identity-rotation,
    /// flat-axes, unused-rows).
    #[arg(long, default_value = "unused-rows")]
    skip: String,
    /// Frame of the file to step from.
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Steps per side.
    #[arg(long, default_value_t = 10)]
    reps: usize,
    /// Network preset (liquid3d, obstacles2d, column1d, dlf).
    #[arg(long, default_value = "liquid3d")]
    preset: String,
    /// Time forward + backward of Σ Δx² (autodiff device).
    #[arg(long)]
    grad: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let preset = match args.preset.as_str() {
        "liquid3d" => Preset::Liquid3d,
        "obstacles2d" => Preset::Obstacles2d,
        "column1d" => Preset::Column1d,
        "dlf" => Preset::Dlf,
        other => anyhow::bail!("--preset: expected liquid3d, obstacles2d, column1d or dlf, got {other}"),
    };
    let off = Skips::each_off()
        .into_iter()
        .find(|(name, _)| *name == args.skip)
        .map(|(_, s)| s)
        .ok_or_else(|| anyhow::anyhow!("--skip: no skip named {}", args.skip))?;
    let frames = dmcf_data::io::read_frames(&args.file)?;
    let f = frames.get(args.frame).ok_or_else(|| {
        anyhow::anyhow!("--frame {}: {} has {} frames", args.frame, args.file.display(), frames.len())
    })?;
    let (walls, normals) = frames[0].boundary.as_ref().map_or((vec![], vec![]), |b| (b.pos.clone(), b.normals.clone()));
    #[allow(deprecated)]
    let plain = burn::tensor::Device::ndarray();
    let dev = if args.grad { plain.autodiff() } else { plain };
    let cfg = NetworkConfig::preset(preset);
    let mut net = Network::init_seeded(&cfg, &dev, 1);
    // [total s, search s] per side; Δx of each side's first step.
    let mut sums = [[0.0f64; 2]; 2];
    let mut first: [Option<Vec<[f32; 3]>>; 2] = [None, None];
    for rep in 0..2 * args.reps.max(1) {
        let side = rep % 2;
        net.skips = if side == 0 { Skips::default() } else { off };
        let input = StepInput {
            pos_star: &f.pos,
            vel_star: tensor_points(&f.vel, &dev),
            boundary: &walls,
            normals: &normals,
            gravity: f.grav.unwrap_or(cfg.gravity),
            history: None,
            frame: None,
        };
        let t0 = Instant::now();
        let mut graph = StepGraph::new(&dev);
        let out = net.correction(&input, &mut graph)?;
        let dx = if args.grad {
            let c = out.correction;
            let _ = (c.clone() * c.clone()).sum().backward();
            c.inner()
        } else {
            out.correction
        };
        let dx = host_points(dx);
        sums[side][0] += t0.elapsed().as_secs_f64();
        sums[side][1] += out.timings.search.as_secs_f64();
        first[side].get_or_insert(dx);
    }
    let (a, b) = (first[0].as_ref().unwrap(), first[1].as_ref().unwrap());
    let scale = a.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
    let err = a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    anyhow::ensure!(err <= 1e-6 * scale, "the skip changed Δx by {err} (largest |Δx| {scale})");
    let n = args.reps.max(1) as f64;
    println!(
        "{}: {} fluid + {} boundary particles, {}, {} threads, mean of {} steps per side",
        args.file.display(),
        f.pos.len(),
        walls.len(),
        if args.grad { "forward + backward" } else { "forward" },
        rayon::current_num_threads(),
        args.reps.max(1)
    );
    for (side, name) in [(0, format!("{} on", args.skip)), (1, format!("{} off", args.skip))] {
        println!("{name:<24} {:.4} s per step (search {:.4} s)", sums[side][0] / n, sums[side][1] / n);
    }
    println!("on / off: {:.3}", sums[0][0] / sums[1][0]);
    Ok(())
}
