//! The published DeepLagrangianFluids model, imported into the `cconv` variant, reproduces the
//! original PyTorch + Open3D rollout (`tests/fixtures/dlf/scene_small.*`): positions after
//! 1 step within 1e-6 m, after 10 steps within 1e-5 m; intermediates of step 1 within the
//! fixture's 5e-5 normwise; neighbour counts exactly.

mod common;

use burn::prelude::*;
use common::{fixture, max_abs_diff as max_abs, Fixture};
use dmcf_core::device::{device, BackendKind};
use dmcf_core::graph::StepGraph;
use dmcf_core::network::import::import_dlf;
use dmcf_core::network::{NetworkConfig, Preset, StepInput};
use dmcf_core::simulator::{host_points, step, tensor_points, Scene};

#[test]
fn dlf_pretrained_reproduces_the_original_rollout() {
    reproduces_the_original_rollout(BackendKind::Ndarray);
}

/// The same on the wgpu backend (the CubeCL kernels; `--features wgpu`, needs a Vulkan
/// driver: Mesa's lavapipe will do).
#[cfg(feature = "wgpu")]
#[test]
fn dlf_pretrained_on_wgpu_reproduces_the_original_rollout() {
    reproduces_the_original_rollout(BackendKind::Wgpu);
}

fn reproduces_the_original_rollout(backend: BackendKind) {
    let dev = device(backend).unwrap();
    let cfg = NetworkConfig::preset(Preset::Dlf);
    let net = import_dlf(&fixture("dlf/pretrained_model_weights.safetensors"), &cfg, &dev).unwrap();
    assert_eq!(net.num_params(), 692_902, "the reference count (buffers gravity and offsets excluded)");
    let fx = Fixture::open("dlf/scene_small.safetensors");
    let scene = Scene { boundary: fx.points("box"), normals: fx.points("box_normals"), gravity: cfg.gravity };

    // Step 1 with its intermediates.
    let pos0 = fx.points("pos");
    let vel0 = fx.points("vel");
    let s = step(&net, &scene, tensor_points(&pos0, &dev), tensor_points(&vel0, &dev), 0).unwrap();
    assert!(max_abs(&s.pos_star, &fx.points("step1.pos_star")) == 0.0, "the predictor is bit-exact");
    let p1 = host_points(s.pos.clone());
    let v1 = host_points(s.vel.clone());
    let e_pos = max_abs(&p1, &fx.points("step1_pos"));
    let e_vel = max_abs(&v1, &fx.points("step1_vel"));
    println!("step 1: |Δpos| {e_pos:.3e} m, |Δvel| {e_vel:.3e} m/s");
    assert!(e_pos <= 1e-6, "step-1 positions differ by {e_pos} m");
    assert!(e_vel <= 5e-5, "step-1 velocities differ by {e_vel} m/s");

    // Neighbour counts (conv0_fluid's list: self excluded).
    let mut graph = StepGraph::new(&dev);
    let f = graph.add_set(s.pos_star.clone());
    let b = graph.add_set(scene.boundary.clone());
    let counts_f = graph.neighbors(f, f, cfg.radii[0], true).unwrap().counts();
    let counts_b = graph.neighbors(b, f, cfg.radii[0], true).unwrap().counts();
    let want_f = fx.i64("step1.num_fluid_neighbors");
    let want_b = fx.i64("step1.num_box_neighbors");
    assert!(counts_f.iter().zip(&want_f).all(|(a, b)| *a as i64 == *b), "fluid neighbour counts");
    assert!(counts_b.iter().zip(&want_b).all(|(a, b)| *a as i64 == *b), "box neighbour counts");
    let input = StepInput {
        pos_star: &s.pos_star,
        vel_star: tensor_points(&fx.points("step1.vel_star"), &dev),
        boundary: &scene.boundary,
        normals: &scene.normals,
        gravity: scene.gravity,
        history: None,
        frame: None,
    };
    let corr = net.correction(&input, &mut StepGraph::new(&dev)).unwrap().correction;
    let (_, want) = fx.f32("step1.pos_correction");
    let got: Vec<f32> = host_points(corr).into_iter().flatten().collect();
    let maxref = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let normwise = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max) / maxref;
    println!("step 1 pos_correction normwise {normwise:.3e}");
    assert!(normwise <= 5e-5, "pos_correction normwise {normwise}");

    // Ten steps, fed back.
    let (_, traj) = fx.f32("traj_pos");
    let n = pos0.len();
    let mut pos = s.pos;
    let mut vel = s.vel;
    let mut worst = e_pos;
    for k in 1..10 {
        let s = step(&net, &scene, pos, vel, k).unwrap();
        let p = host_points(s.pos.clone());
        let want: Vec<[f32; 3]> =
            traj[k * n * 3..(k + 1) * n * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let e = max_abs(&p, &want);
        println!("step {}: |Δpos| {e:.3e} m", k + 1);
        worst = worst.max(e);
        pos = s.pos;
        vel = s.vel;
    }
    let e10 = max_abs(&host_points(pos), &fx.points("step10_pos"));
    let ev10 = max_abs(&host_points(vel), &fx.points("step10_vel"));
    println!("step 10: |Δpos| {e10:.3e} m, |Δvel| {ev10:.3e} m/s; worst over the steps {worst:.3e} m");
    assert!(e10 <= 1e-5, "step-10 positions differ by {e10} m");
    assert!(ev10 <= 5e-4, "step-10 velocities differ by {ev10} m/s");
}
