//! The paper's 2D network as the original DMCF code builds it (configs/WBC-SPH.yml: 4 levels,
//! kernels [1, 8, 8], the gravity-aligned frame, the fluid input [1, v*, g], out_scale dt²),
//! with the original's own seeded weights, against its 3-step rollouts of a 2D obstacle scene
//! (`tests/fixtures/dmcf2d/wbcsph_forward.*`), through `configs/dmcf-wbcsph.toml`'s `[model]`
//! and the rollout `dmcf rollout` runs. Two runs: gravity straight down (the frame is the
//! identity) and the scene's tilted gravity (a rotation about z).
//!
//! Compared: walls kept by the boundary filter and points per level (exactly); positions
//! within 10× the fixture's noise floor per step (the original with the fluid order reversed:
//! 3.0e-8, 1.8e-7, 1.1e-6 m after steps 1–3, `wbcsph_forward.json` notes), velocities within
//! that bound's 2/dt; the loss weights' neighbour counts n_i exactly, but for the pairs the
//! fixture reports within 1e-5 of the radius in q, each of which may flip two counts.

mod common;

use std::path::Path;

use burn::prelude::*;
use common::{fixture, max_abs_diff, Fixture};
use dmcf_core::network::import::import_dmcf;
use dmcf_core::simulator::{rollout, Scene};
use dmcf_train::train::config::TrainConfig;
use serde_json::Value;

/// 10× the fixture's per-step noise floor of the positions, metres.
const POS_TOL: [f32; 3] = [3.0e-7, 1.8e-6, 1.1e-5];

#[test]
fn wbcsph_2d_forward_equals_the_original_under_upright_gravity() {
    forward_equals_the_original("std");
}

#[test]
fn wbcsph_2d_forward_equals_the_original_in_the_tilted_frame() {
    forward_equals_the_original("scene");
}

fn forward_equals_the_original(run: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = TrainConfig::from_file(&root.join("configs/dmcf-wbcsph.toml"), &[]).unwrap();
    #[allow(deprecated)]
    let dev = Device::ndarray();
    let net = import_dmcf(&fixture("dmcf2d/wbcsph_random_weights.safetensors"), &cfg.model, &dev).unwrap();
    let weights_meta: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("dmcf2d/wbcsph_random_weights.json")).unwrap()).unwrap();
    assert_eq!(net.num_params() as u64, weights_meta["n_params"].as_u64().unwrap(), "parameters");

    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("dmcf2d/wbcsph_forward.json")).unwrap()).unwrap();
    let fx = Fixture::open("dmcf2d/wbcsph_forward.safetensors");
    let gravity = fx.points_flat(&format!("grav_{run}"));
    let scene = Scene { boundary: fx.points("box"), normals: fx.points("box_normals"), gravity };
    let counts = fx.i64(&format!("{run}/level_point_counts"));
    let runs = &meta["runs"][run];
    let mut seen = 0;
    rollout(&net, &scene, &fx.points("start_pos"), &fx.points("start_vel"), 3, &dev, |k, pos, vel, out| {
        let key = |name: &str| format!("{run}/step{k}/{name}");
        let kept = fx.i64(&key("boundary_kept_mask")).iter().filter(|&&m| m == 1).count();
        assert_eq!(out.boundary_kept, kept, "{run} step {k}: walls kept by the boundary filter");
        let levels: Vec<i64> = out.level_counts.iter().map(|&c| c as i64).collect();
        assert_eq!(levels, counts[(k - 1) * 4..k * 4], "{run} step {k}: points per level");

        let (_, n_i) = fx.f32(&key("num_fluid_neighbors"));
        let flips = out.fluid_neighbors.iter().zip(&n_i).filter(|(a, b)| **a as f32 != **b).count();
        let near = runs["checks"][k - 1]["n_i"]["fluid_pairs_abs_q_minus_1_below"]["1e-5"].as_u64().unwrap() as usize;
        assert!(flips <= 2 * near, "{run} step {k}: n_i of {flips} particles differ ({near} pairs at the radius)");

        let dp = max_abs_diff(pos, &fx.points(&key("pos")));
        let dv = max_abs_diff(vel, &fx.points(&key("vel")));
        let vel_tol = 2.0 * POS_TOL[k - 1] / cfg.model.dt;
        println!(
            "{run} step {k}: |Δpos| {dp:.2e} m (tol {:.1e}), |Δvel| {dv:.2e} m/s (tol {vel_tol:.1e}), \
             n_i flips {flips} ({near} pairs within 1e-5 of the radius)",
            POS_TOL[k - 1]
        );
        assert!(dp <= POS_TOL[k - 1], "{run} step {k}: positions differ by {dp} m");
        assert!(dv <= vel_tol, "{run} step {k}: velocities differ by {dv} m/s");
        seen = k;
    })
    .unwrap();
    assert_eq!(seen, 3, "three steps");
}
