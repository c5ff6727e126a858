//! Time per step of the published models on their fixture scenes, next to the accuracy against
//! the original implementations:
//!
//! `cargo run --release --example pretrained_step_time [-- --threads T]`
//!
//! DMCF Liquid3d: 1000-particle block + 8507 kept wall points (tests/fixtures/dmcf); DLF:
//! 2016-particle block + the 38,706-point default box (tests/fixtures/dlf).

use std::path::Path;
use std::time::Instant;

use dmcf_core::device::{device, BackendKind};
use dmcf_core::network::import::{import_dlf, import_dmcf};
use dmcf_core::network::{NetworkConfig, Preset};
use dmcf_core::simulator::{host_points, step, tensor_points, Scene};
use safetensors::SafeTensors;

fn points(st: &SafeTensors, name: &str) -> Vec<[f32; 3]> {
    let t = st.tensor(name).unwrap();
    t.data()
        .chunks_exact(12)
        .map(|c| std::array::from_fn(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap())))
        .collect()
}

fn run(
    label: &str,
    net: &dmcf_core::Network,
    scene: &Scene,
    pos: Vec<[f32; 3]>,
    vel: Vec<[f32; 3]>,
    want: &[f32],
    steps: usize,
) {
    let dev = device(BackendKind::Ndarray).unwrap();
    let n = pos.len();
    let (mut p, mut v) = (tensor_points(&pos, &dev), tensor_points(&vel, &dev));
    let mut times = Vec::new();
    let mut worst = 0.0f32;
    for k in 0..steps {
        let t0 = Instant::now();
        let s = step(net, scene, p, v, k).unwrap();
        let got = host_points(s.pos.clone());
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let (search, stencils) =
            (s.output.timings.search.as_secs_f64() * 1e3, s.output.timings.stencils.as_secs_f64() * 1e3);
        let e =
            got.iter().flatten().zip(&want[k * n * 3..(k + 1) * n * 3]).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        worst = worst.max(e);
        println!(
            "{label} step {}: {ms:.0} ms (search {search:.0}, stencils {stencils:.0}), |Δpos| vs original {e:.1e} m",
            k + 1
        );
        times.push(ms);
        p = s.pos;
        v = s.vel;
    }
    times.sort_by(f64::total_cmp);
    println!("{label}: median {:.0} ms per step over {steps} steps, worst |Δpos| {worst:.1e} m", times[steps / 2]);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--threads") {
        let t: usize = args[i + 1].parse().unwrap();
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().unwrap();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let dev = device(BackendKind::Ndarray).unwrap();

    let cfg = NetworkConfig::preset(Preset::Liquid3d);
    let net = import_dmcf(&root.join("dmcf/liquid3d_weights.safetensors"), &cfg, &dev).unwrap();
    let bytes = std::fs::read(root.join("dmcf/liquid3d_scene.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let scene = Scene { boundary: points(&st, "box"), normals: points(&st, "box_normals"), gravity: cfg.gravity };
    let want: Vec<f32> = points(&st, "pos_steps").into_iter().flatten().collect();
    run("DMCF Liquid3d", &net, &scene, points(&st, "fluid_pos"), points(&st, "fluid_vel"), &want, 5);

    let cfg = NetworkConfig::preset(Preset::Dlf);
    let net = import_dlf(&root.join("dlf/pretrained_model_weights.safetensors"), &cfg, &dev).unwrap();
    let bytes = std::fs::read(root.join("dlf/scene_small.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let scene = Scene { boundary: points(&st, "box"), normals: points(&st, "box_normals"), gravity: cfg.gravity };
    let want: Vec<f32> = points(&st, "traj_pos").into_iter().flatten().collect();
    run("DLF pretrained", &net, &scene, points(&st, "pos"), points(&st, "vel"), &want, 10);
}
