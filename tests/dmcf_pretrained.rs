//! The published DMCF Liquid3d model, imported into the hierarchical `ascc` network (preset
//! `liquid3d`), reproduces the original TensorFlow + Open3D rollout
//! (`tests/fixtures/dmcf/liquid3d_scene.*`): hierarchy point counts exactly, positions within
//! 1e-5 m after 1 step and 1e-4 m after 5 (the fixture's float32 guidance), 275,084 parameters.

mod common;

use burn::prelude::*;
use common::{fixture, max_abs_diff as max_abs, Fixture};
use dmcf_core::device::{device, BackendKind};
use dmcf_core::network::import::import_dmcf;
use dmcf_core::network::{NetworkConfig, Preset};
use dmcf_core::simulator::{host_points, step, tensor_points, Scene};

#[test]
fn dmcf_liquid3d_reproduces_the_original_rollout() {
    reproduces_the_original_rollout(BackendKind::Ndarray);
}

/// The same on the wgpu backend (the CubeCL kernels; `--features wgpu`, needs a Vulkan
/// driver: Mesa's lavapipe will do).
#[cfg(feature = "wgpu")]
#[test]
fn dmcf_liquid3d_on_wgpu_reproduces_the_original_rollout() {
    reproduces_the_original_rollout(BackendKind::Wgpu);
}

fn reproduces_the_original_rollout(backend: BackendKind) {
    let dev = device(backend).unwrap();
    let cfg = NetworkConfig::preset(Preset::Liquid3d);
    let net = import_dmcf(&fixture("dmcf/liquid3d_weights.safetensors"), &cfg, &dev).unwrap();
    assert_eq!(net.num_params(), 275_084);
    let fx = Fixture::open("dmcf/liquid3d_scene.safetensors");
    let scene = Scene { boundary: fx.points("box"), normals: fx.points("box_normals"), gravity: cfg.gravity };
    let want_counts = fx.i64("level_counts_step1");
    let want_kept = fx.i64("box_kept_per_step");
    let (_, traj_pos) = fx.f32("pos_steps");
    let (_, traj_vel) = fx.f32("vel_steps");
    let n = 1000;
    let rows = |v: &[f32], k: usize| -> Vec<[f32; 3]> {
        v[k * n * 3..(k + 1) * n * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    let mut pos = tensor_points(&fx.points("fluid_pos"), &dev);
    let mut vel = tensor_points(&fx.points("fluid_vel"), &dev);
    for k in 0..5 {
        let s = step(&net, &scene, pos, vel, k).unwrap();
        if k == 0 {
            let got: Vec<i64> = s.output.level_counts.iter().map(|&c| c as i64).collect();
            assert_eq!(got, want_counts, "points per hierarchy level at step 1");
        }
        assert_eq!(s.output.boundary_kept as i64, want_kept[k], "boundary points kept at step {}", k + 1);
        let ep = max_abs(&host_points(s.pos.clone()), &rows(&traj_pos, k));
        let ev = max_abs(&host_points(s.vel.clone()), &rows(&traj_vel, k));
        println!("step {}: |Δpos| {ep:.3e} m, |Δvel| {ev:.3e} m/s", k + 1);
        let (tp, tv) = if k == 0 { (1e-5, 1e-3) } else { (1e-4, 5e-3) };
        assert!(ep <= tp, "step {}: positions differ by {ep} m", k + 1);
        assert!(ev <= tv, "step {}: velocities differ by {ev} m/s", k + 1);
        pos = s.pos;
        vel = s.vel;
    }
}
