//! Seconds per step and peak memory of the trained 3D network (DMCF's published Liquid3d model,
//! imported from `tests/fixtures/dmcf`) on a `block3d` scene of a given particle count:
//!
//! ```text
//! cargo run --release --example network_scale -- --particles 100000 [--steps 3] [--threads 1] [--chunk ROWS] [--kd-tree] [--min-level-points N] [--json]
//! cargo run --release --features wgpu --example network_scale -- --backend wgpu --particles 100000
//! ```
//!
//! The block (lattice spacing 0.05 m, the model's particle radius 0.025 m) rests on the floor
//! of a box twice its size (2 layers of wall particles), as `dmcf generate` builds it
//! (`configs/data/block3d.toml`). Each step reports the neighbour search, the stencils (per-query
//! window sums), the network's layers (the fused kernels, taps computed inside) and the
//! integration; the peak resident memory (`VmHWM`) is read at the end, and the step's
//! multiply-adds against the rate this process's GEMM reaches (the floor no kernel beats). With `--chunk ROWS` the
//! stencils are evaluated `ROWS` queries at a time (edges searched inside each layer and
//! dropped: bounded memory; the search then counts as layer time). `--scene FILE` runs on the first
//! frame of a scene file (with its walls) instead of a block. The network is the one
//! trained on ~1-10k-particle scenes: a 1M block is ~1000× its training size.

use std::time::Instant;

use clap::Parser;
use dmcf_core::device::{device, BackendKind};
use dmcf_core::network::import::import_dmcf;
use dmcf_core::network::{NetworkConfig, Preset};
use dmcf_core::simulator::{rollout, Scene};
use dmcf_data::scenes::{Block3d, Family};

#[derive(Parser, Debug)]
struct Args {
    /// Fluid particles in the block.
    #[arg(long, default_value_t = 100_000)]
    particles: usize,
    /// Steps to run (the median is reported).
    #[arg(long, default_value_t = 3)]
    steps: usize,
    /// Rayon threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Evaluate in chunks of this many queries (bounded edge memory; 0 = the whole scene).
    #[arg(long, default_value_t = 0)]
    chunk: usize,
    /// Neighbour searches through the k-d tree only (the cell grid's baseline).
    #[arg(long)]
    kd_tree: bool,
    /// Backend: ndarray (CPU, the fused kernel), flex (CPU, the fused kernel; `--features flex`)
    /// or wgpu (the generic path; `--features wgpu`).
    #[arg(long, default_value = "ndarray")]
    backend: BackendKind,
    /// Drop the coarse levels from the first one with fewer points than this on
    /// (`model.min_level_points`, an approximation); then also one step with every level from
    /// the same state, and how far the two steps' positions lie apart.
    #[arg(long, default_value_t = 0)]
    min_level_points: usize,
    /// Run on the first frame of this scene file (`.msgpack.zst`, with its walls) instead of a
    /// block; `--particles` is then ignored.
    #[arg(long)]
    scene: Option<std::path::PathBuf>,
}

/// Peak resident set size of this process, bytes (Linux `VmHWM`; 0 elsewhere).
fn peak_rss() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Multiply-adds per second of `[8192, 2048] × [2048, 32]` matmuls on `dev`, one per rayon
/// thread at once (best of 5): the rate all of the step's threads reach together.
fn gemm_macs_per_second(dev: &burn::tensor::Device) -> f64 {
    use burn::tensor::{Distribution, Tensor};
    use rayon::prelude::*;
    let (m, k, n) = (8192, 2048, 32);
    let threads = rayon::current_num_threads();
    let a = Tensor::<2>::random([m, k], Distribution::Default, dev);
    let b = Tensor::<2>::random([k, n], Distribution::Default, dev);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        (0..threads).into_par_iter().for_each(|_| {
            let _ = a.clone().matmul(b.clone()).into_data();
        });
        best = best.min(t.elapsed().as_secs_f64());
    }
    (threads * m * k * n) as f64 / best
}

fn f32s(v: &[[f64; 3]]) -> Vec<[f32; 3]> {
    v.iter().map(|p| p.map(|c| c as f32)).collect()
}

fn main() -> anyhow::Result<()> {
    // Products on the calling thread, split over rayon by the kernel (`dmcf_core::threads`).
    dmcf_core::threads::single_threaded_gemm();
    let args = Args::parse();
    if args.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(args.threads).build_global()?;
    }
    let dev = device(args.backend).map_err(anyhow::Error::msg)?;
    if args.chunk > 0 && !dmcf_core::device::has_fused_kernel(&dev) {
        // A chunked stencil searches its edges inside the fused kernels (the host one, and on
        // wgpu the CubeCL ones, one chunk of taps on the device at a time); the generic path
        // needs the whole tap list (it chunks its own buffers instead).
        anyhow::bail!("--chunk runs where the fused kernel does (ndarray, flex, wgpu) only");
    }
    let cfg = NetworkConfig::preset(Preset::Liquid3d);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let mut net = import_dmcf(&root.join("dmcf/liquid3d_weights.safetensors"), &cfg, &dev)?;

    net.chunk_rows = (args.chunk > 0).then_some(args.chunk);
    net.config.min_level_points = args.min_level_points;
    if args.kd_tree {
        net.finder = dmcf_core::neighbors::FinderKind::KdTree;
    }
    let t0 = Instant::now();
    let (scene, pos, vel) = match &args.scene {
        Some(file) => {
            let frames = dmcf_data::read_frames(file)?;
            let first = frames.first().ok_or_else(|| anyhow::anyhow!("{}: no frames", file.display()))?;
            let b = first.boundary.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no walls", file.display()))?;
            let scene = Scene { boundary: b.pos.clone(), normals: b.normals.clone(), gravity: cfg.gravity };
            (scene, first.pos.clone(), first.vel.clone())
        }
        None => {
            let family =
                Family::Block3d(Block3d { particles: args.particles, particle_radius: 0.025, drop_height: 0.0 });
            let init = family.scene(0, 0);
            let scene =
                Scene { boundary: f32s(&init.boundary), normals: f32s(&init.boundary_normals), gravity: cfg.gravity };
            (scene, f32s(&init.pos), f32s(&init.vel))
        }
    };
    let setup = t0.elapsed().as_secs_f64();

    // Stability of the rollout (the model was trained on scenes of ~10³ particles): the fastest
    // particle over all steps, and at the end the particles out of the box and the max-density
    // deviation from the first frame.
    let mut max_speed = 0.0f32;
    let mut last = pos.clone();
    let mut levels = (Vec::new(), 0);
    let mut work = dmcf_core::network::work::Work::default();
    let times = rollout(&net, &scene, &pos, &vel, args.steps, &dev, |_, p, v, out| {
        max_speed = v.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(max_speed, f32::max);
        last = p.to_vec();
        levels = (out.level_counts.clone(), out.levels_used);
        work = out.work;
    })?;
    // The dropped levels' effect on one step: positions after one step with and without them.
    let drop_effect = if args.min_level_points > 0 {
        let first = |net: &dmcf_core::network::Network| -> anyhow::Result<Vec<[f32; 3]>> {
            let mut x = Vec::new();
            rollout(net, &scene, &pos, &vel, 1, &dev, |_, p, _, _| x = p.to_vec())?;
            Ok(x)
        };
        let dropped = first(&net)?;
        let mut full_net = net.clone();
        full_net.config.min_level_points = 0;
        let full = first(&full_net)?;
        let dist = |a: &[[f32; 3]], b: &[[f32; 3]]| {
            a.iter()
                .zip(b)
                .map(|(p, q)| (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>().sqrt())
                .sum::<f64>()
                / a.len().max(1) as f64
        };
        Some((dist(&dropped, &full), dist(&full, &pos)))
    } else {
        None
    };
    let walls = dmcf_data::stability::Walls::new(&scene.boundary, &scene.normals).include(&pos);
    let escaped = walls.escaped(&last, 0.05, [0.0, 1.0, 0.0]);
    let density_dev = dmcf_data::metrics::max_density_deviation(&last, &pos, &scene.boundary, cfg.radii[0]);
    let mut totals: Vec<f64> = times.iter().map(|t| t.total).collect();
    totals.sort_by(f64::total_cmp);
    let med = |f: &dyn Fn(&dmcf_core::simulator::StepTimes) -> f64| {
        let mut v: Vec<f64> = times.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (search, stencils, integrate, network) =
        (med(&|t| t.search), med(&|t| t.stencils), med(&|t| t.integrate), med(&|t| t.network()));
    let step = totals[totals.len() / 2];
    let rss = peak_rss() as f64 / (1u64 << 30) as f64;
    // The floor: the step's multiply-adds at the rate this process's GEMM reaches on a product
    // of a conv's shape ([rows, K·Cin] × [K·Cin, Cout]: 64 cells × 32 in, 32 out).
    let gemm_rate = gemm_macs_per_second(&dev);
    let floor = work.macs() as f64 / gemm_rate;
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "particles": pos.len(), "boundary": scene.boundary.len(), "steps": args.steps,
                "threads": rayon::current_num_threads(), "setup_s": setup,
                "step_s": step, "search_s": search, "stencils_s": stencils, "network_s": network,
                "integrate_s": integrate, "peak_rss_gib": rss, "chunk": args.chunk, "kd_tree": args.kd_tree,
                "backend": format!("{:?}", args.backend).to_lowercase(),
                "max_speed": max_speed, "escaped": escaped, "max_density_deviation": density_dev,
                "level_counts": levels.0, "levels_used": levels.1, "min_level_points": args.min_level_points,
                "drop_step_distance_m": drop_effect.map(|d| d.0), "step_distance_m": drop_effect.map(|d| d.1),
                "edges": work.edges, "gemm_macs": work.gemm_macs, "edge_macs": work.edge_macs,
                "gemm_macs_per_s": gemm_rate, "mac_floor_s": floor,
            })
        );
    } else {
        println!(
            "{} fluid + {} wall particles, {} thread(s), chunk {}, {}: {step:.2} s per step (median of {}; search {search:.2}, stencils {stencils:.3}, layers {network:.2}, integrate {integrate:.3}); peak RSS {rss:.2} GiB",
            pos.len(),
            scene.boundary.len(),
            rayon::current_num_threads(),
            args.chunk,
            if args.kd_tree { "k-d tree" } else { "cell grid where it pays" },
            args.steps
        );
        println!(
            "after {} steps: fastest particle {max_speed:.3} m/s, {escaped} out of the box, max-density deviation from frame 0 {density_dev:.3}",
            args.steps
        );
        println!("levels {:?}, {} used (min_level_points {})", levels.0, levels.1, args.min_level_points);
        println!(
            "work per step: {:.1} M edges, {:.2} G multiply-adds (GEMM {:.2} G + per-edge {:.2} G{}); this process's GEMM: {:.1} G MAC/s → floor {floor:.2} s, layers at {:.1} G MAC/s ({:.0} % of the GEMM rate)",
            work.edges as f64 / 1e6,
            work.macs() as f64 / 1e9,
            work.gemm_macs as f64 / 1e9,
            work.edge_macs as f64 / 1e9,
            if args.chunk > 0 { "; chunked edges not counted" } else { "" },
            gemm_rate / 1e9,
            work.macs() as f64 / network / 1e9,
            100.0 * work.macs() as f64 / network / gemm_rate
        );
        if let Some((d, step)) = drop_effect {
            println!(
                "one step from frame 0 with the dropped levels vs with all: positions {d:.3e} m apart on average (the step itself moves them {step:.3e} m)"
            );
        }
    }
    Ok(())
}
