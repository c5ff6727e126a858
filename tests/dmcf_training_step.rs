//! One training step of the original DMCF code (TensorFlow + Open3D, `pipelines/simulator.py`
//! `train`, optimiser update left out) against ours through the trainer's own path
//! (`dmcf_train::train::unroll::unroll`, the config's `[model]` and `[train]`): the published Liquid3d
//! model on two 3D scenes (`tests/fixtures/dmcf/train_step_case{1,3}`) and the paper's 2D
//! network with seeded weights (`tests/fixtures/dmcf2d/wbcsph_train_step_A`).
//!
//! Every setting comes from the fixture (batch, T, warm-up frames, time weights, gravity, the
//! warm-up's density bound); the loss terms and the warm-up rule from the config, which is
//! checked against the original's config in the fixture. Compared, per unrolled step:
//! - the target frame (the original's returned warm-up count decides it) and the points per
//!   hierarchy level, exactly;
//! - the loss weights' neighbour counts n_i, exactly but where the original's own advected state
//!   has a pair within 1e-4 of the radius in q (a count there depends on float32 rounding: the
//!   canyon's second step flips 16 of 1280);
//! - the predicted positions within 10× the fixture's noise floor (the original run again with
//!   the fluid order reversed: what any other summation order sees);
//! - the loss on the original's n_i, within what the position differences can change it by
//!   (`fac · mean_i w_i |Δx_i|`: the distance is 1-Lipschitz) plus 10× the floor's loss noise;
//!   so are the total loss and, through the same graph, every gradient tensor: each normwise
//!   and all of them together (global L2) within 10× the floor's figures.
//! Taking the loss on the original's n_i keeps a rounding flip at the radius out of the loss
//! and the gradients (each flip changes a particle's weight by exp(−s) ≈ 2.5 % in 3D).

mod common;

use dmcf_core::Point;
use std::path::Path;

use burn::optim::GradientsParams;
use burn::prelude::*;
use common::{fixture, max_abs_diff, Fixture};
use dmcf_core::network::import::{dmcf_variables, import_dmcf};
use dmcf_core::simulator::Scene;
use dmcf_train::train::config::TrainConfig;
use dmcf_train::train::unroll::{unroll, State, UnrollSettings};
use serde_json::Value;

#[test]
fn liquid3d_training_step_on_the_canyon_equals_the_original() {
    training_step_equals_the_original("configs/dmcf-liquid3d-pretrained.toml", "dmcf/train_step_case1");
}

#[test]
fn liquid3d_training_step_on_its_own_rollout_equals_the_original() {
    training_step_equals_the_original("configs/dmcf-liquid3d-pretrained.toml", "dmcf/train_step_case3");
}

#[test]
fn wbcsph_2d_training_step_equals_the_original() {
    training_step_equals_the_original("configs/dmcf-wbcsph.toml", "dmcf2d/wbcsph_train_step_A");
}

/// The fixture's noise floor: the original's own run with the fluid order reversed, for this
/// case (`case<id>_reversed`, `case_<id>_reversed`, else `comparisons.rev`).
fn noise_floor(meta: &Value) -> &Value {
    let floor = &meta["noise_floor"];
    let id = match &meta["case"] {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    };
    [format!("case{id}_reversed"), format!("case_{id}_reversed")]
        .iter()
        .find_map(|k| floor.get(k))
        .or_else(|| floor["comparisons"].get("rev"))
        .unwrap_or_else(|| panic!("no reversed-order noise floor for case {id}"))
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

/// Rows `k` of a `[K, N, 3]` tensor.
fn frame(fx: &Fixture, name: &str, k: usize) -> Vec<Point> {
    let (shape, v) = fx.f32(name);
    let n = shape[1];
    v[k * n * 3..(k + 1) * n * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn training_step_equals_the_original(config: &str, case: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = TrainConfig::from_file(&root.join(config), &[]).unwrap();
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture(&format!("{case}.json"))).unwrap()).unwrap();
    let fx = Fixture::open(&format!("{case}.safetensors"));
    let settings = &meta["settings"];

    // The weights the fixture was made with: its own file (2D, seeded) or the config's (3D,
    // the published checkpoint). Their sidecar holds the original's config.
    let weights_file = match meta["weights"]["file"].as_str() {
        Some(name) => fixture(case).with_file_name(name),
        None => cfg.weights.as_ref().expect("the config names its weights").file.clone(),
    };
    let weights_meta: Value =
        serde_json::from_str(&std::fs::read_to_string(weights_file.with_extension("json")).unwrap()).unwrap();

    // The config writes out the original's loss, time step and warm-up bound.
    let model_yaml = if weights_meta["config"]["yaml_model"].is_object() {
        &weights_meta["config"]["yaml_model"]
    } else {
        &weights_meta["config"]["yaml"]
    };
    let loss_yaml = &model_yaml["loss"]["weighted_mse"];
    let t = cfg.train.loss_terms();
    assert_eq!(t.factor, num(&loss_yaml["fac"], "fac"), "{config}: train.loss_factor");
    assert_eq!(t.gamma, num(&loss_yaml["gamma"], "gamma"), "{config}: train.gamma");
    assert_eq!(t.neighbor_scale, num(&loss_yaml["neighbor_scale"], "neighbor_scale"), "{config}: neighbor_scale");
    let max_dens_err = num(&settings["max_dens_err"], "max_dens_err");
    assert_eq!(cfg.train.max_density_error, max_dens_err, "{config}: train.max_density_error");
    assert_eq!(cfg.model.dt, num(&model_yaml["timestep"], "timestep") as f32, "{config}: model.dt");

    #[allow(deprecated)]
    let dev = Device::ndarray().autodiff();
    let net = import_dmcf(&weights_file, &cfg.model, &dev).unwrap();
    let inference = net.valid();

    let batch = settings["batch"].as_u64().unwrap() as usize;
    let (_, time_w) = fx.f32("time_w");
    let time_w: Vec<f64> = time_w.iter().map(|&w| w as f64).collect();
    assert_eq!(time_w.len(), settings["T"].as_u64().unwrap() as usize);
    let floor = noise_floor(&meta);
    let steps_meta = meta["results"]["steps"].as_array().unwrap();

    let lt = cfg.train.loss_terms();
    let pos_tol = 10.0 * num(&floor["pred_pos_max_abs_diff"], "pred_pos_max_abs_diff") as f32;
    let loss_floor = 10.0 * num(&floor["loss_rel"], "loss_rel");
    let mut total: Option<Tensor<1>> = None;
    let (mut total_ref, mut total_tol) = (0.0f64, 0.0f64);
    for b in 0..batch {
        let key = |k: &str| format!("b{b}/{k}");
        // The gravity the original fed: `b/acc` (2D, per particle) or `b/grav` (3D, a vector).
        let gravity = if fx.has(&key("acc")) { fx.points(&key("acc"))[0] } else { fx.points_flat(&key("grav")) };
        let scene = Scene { boundary: fx.points(&key("box")), normals: fx.points(&key("box_normals")), gravity };
        let pre = fx.i64(&key("pre"))[0] as usize;
        let s = UnrollSettings {
            warmup: pre,
            max_density_error: max_dens_err,
            density_radius: cfg.model.radii[0],
            weights: &time_w,
            loss: lt,
            targets: cfg.train.warmup_targets,
        };
        let truth = |k: usize| frame(&fx, &key("pos"), k);
        let u = unroll(
            &net,
            &inference,
            &scene,
            State::new(fx.points(&key("start_pos")), fx.points(&key("start_vel"))),
            &truth,
            |_| {},
            &s,
            case,
        )
        .unwrap();
        let returned = fx.i64(&key("pre_returned"))[0] as usize;
        let (_, want_terms) = fx.f32("loss_terms/weighted_mse");
        let (_, n_ref) = fx.f32(&key("num_fluid_neighbors"));
        let mut sample: Option<Tensor<1>> = None;
        for (t, step) in u.steps.iter().enumerate() {
            let what = format!("{case} b{b} step {t}");
            let sm = steps_meta.iter().find(|m| m["b"] == b && m["t"] == t).expect("the fixture's step record");
            assert_eq!(step.target, returned + t + 1, "{what}: the target frame");
            let counts: Vec<u64> =
                sm["level_point_counts"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect();
            let ours: Vec<u64> = step.level_counts.iter().map(|&c| c as u64).collect();
            assert_eq!(ours, counts, "{what}: points per hierarchy level");

            // n_i: equal but where the original's own advected state has a pair within float32
            // noise of the radius (a count there depends on rounding).
            let n = step.fluid_neighbors.len();
            let n_ref: Vec<u32> = n_ref[t * n..(t + 1) * n].iter().map(|&c| c as u32).collect();
            let flipped: Vec<usize> = (0..n).filter(|&i| step.fluid_neighbors[i] != n_ref[i]).collect();
            let (prev_pos, prev_vel) = match t {
                0 => (fx.points(&key("tape_start_pos")), fx.points(&key("tape_start_vel"))),
                _ => (frame(&fx, &key("pred_pos"), t - 1), frame(&fx, &key("pred_vel"), t - 1)),
            };
            let near = near_radius(&advected(&prev_pos, &prev_vel, gravity, cfg.model.dt), cfg.model.radii[0]);
            let unexplained: Vec<&usize> = flipped.iter().filter(|i| !near.contains(i)).collect();
            assert!(unexplained.is_empty(), "{what}: n_i of particles {unexplained:?} differ away from the radius");

            let pred_ref = frame(&fx, &key("pred_pos"), t);
            let pos = step.pos();
            let dp = max_abs_diff(&pos, &pred_ref);
            assert!(dp <= pos_tol, "{what}: predicted positions differ by {dp} m (tol {pos_tol:.1e})");

            // The loss, with the original's n_i: it may differ by what the positions do,
            // fac · mean_i w_i |Δx_i| (the distance is 1-Lipschitz), and by rounding.
            let y = frame(&fx, &key("pos"), step.target);
            let l = dmcf_train::train::loss::frame_loss(
                step.pred.clone(),
                dmcf_core::simulator::tensor_points(&y, &dev),
                &n_ref,
                lt.factor,
                lt.neighbor_scale,
                lt.gamma,
            );
            let value = dmcf_core::device::host_f32(l.clone().detach())[0] as f64;
            let want = want_terms[b * time_w.len() + t] as f64;
            let weight = |c: u32| (-lt.neighbor_scale * c as f64).exp();
            let lipschitz =
                lt.factor / n as f64 * (0..n).map(|i| weight(n_ref[i]) * dist(pos[i], pred_ref[i])).sum::<f64>();
            let tol = lipschitz + loss_floor * want;
            println!(
                "{what}: |Δpos| {dp:.2e} m (tol {pos_tol:.1e}); n_i flips {} ({} particles near the radius); \
                 loss {value:.8} vs {want:.8}: {:.2e} (tol {tol:.2e}); with our n_i {:.8}",
                flipped.len(),
                near.len(),
                (value - want).abs(),
                step.loss()
            );
            assert!((value - want).abs() <= tol, "{what}: loss {value} vs the original's {want}");
            let l = l.mul_scalar(time_w[t]);
            sample = Some(match sample {
                Some(a) => a + l,
                None => l,
            });
            total_ref += want * time_w[t];
            total_tol += tol * time_w[t];
        }
        let wsum: f64 = time_w.iter().sum();
        let l = sample.unwrap().div_scalar(wsum * batch as f64);
        total = Some(match total {
            Some(a) => a + l,
            None => l,
        });
    }
    let wsum: f64 = time_w.iter().sum();
    let loss = total.unwrap();
    let value = dmcf_core::device::host_f32(loss.clone().detach())[0] as f64;
    let want = fx.f32("loss").1[0] as f64;
    let summed = total_ref / (wsum * batch as f64);
    assert!((summed - want).abs() <= 1e-6 * want, "{case}: the fixture's loss is its weighted per-step terms");
    let tol = total_tol / (wsum * batch as f64);
    println!("{case}: loss {value:.8} vs {want:.8}: {:.2e} (tol {tol:.2e})", (value - want).abs());
    assert!((value - want).abs() <= tol, "{case}: loss {value} vs the original's {want}");

    // Every gradient tensor, by the original's variable name.
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    let vars = dmcf_variables(&net).expect("an ascc network");
    let (mut diff2, mut ref2, mut ours2) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst = (0.0f64, String::new());
    let tensor_tol = 10.0 * num(&floor["grad_max_tensor_normwise_rel"], "grad_max_tensor_normwise_rel");
    let global_tol = 10.0 * num(&floor["grad_global_l2_rel"], "grad_global_l2_rel");
    for v in &vars {
        let ours: Vec<f32> = match v.shape.len() {
            1 => grads.get::<1>(v.id).map(dmcf_core::device::host_f32),
            2 => grads.get::<2>(v.id).map(dmcf_core::device::host_f32),
            5 => grads.get::<5>(v.id).map(dmcf_core::device::host_f32),
            r => panic!("{}: rank {r}", v.name),
        }
        .unwrap_or_else(|| panic!("{case}: no gradient for {}", v.name));
        let (shape, want) = fx.f32(&format!("grad/{}", v.name));
        assert_eq!(shape, v.shape, "{}", v.name);
        let max_ref = want.iter().fold(0.0f64, |m, &x| m.max((x as f64).abs()));
        let max_diff = ours.iter().zip(&want).fold(0.0f64, |m, (&a, &b)| m.max((a as f64 - b as f64).abs()));
        diff2 += ours.iter().zip(&want).map(|(&a, &b)| (a as f64 - b as f64).powi(2)).sum::<f64>();
        ref2 += want.iter().map(|&b| (b as f64).powi(2)).sum::<f64>();
        ours2 += ours.iter().map(|&a| (a as f64).powi(2)).sum::<f64>();
        let normwise = max_diff / max_ref.max(f64::MIN_POSITIVE);
        if normwise > worst.0 {
            worst = (normwise, v.name.clone());
        }
        assert!(normwise <= tensor_tol, "{case}: gradient of {}: normwise {normwise:.3e} > {tensor_tol:.1e}", v.name);
    }
    assert_eq!(vars.len(), fx.names().iter().filter(|n| n.starts_with("grad/")).count(), "every gradient tensor");
    let global = (diff2 / ref2).sqrt();
    println!(
        "{case}: {} gradient tensors; worst normwise {:.2e} ({}, tol {tensor_tol:.1e}); global L2 rel {global:.2e} (tol {global_tol:.1e}); |g| {:.6} vs {:.6}",
        vars.len(),
        worst.0,
        worst.1,
        ours2.sqrt(),
        fx.f32("grad_norm").1[0]
    );
    assert!(global <= global_tol, "{case}: gradients differ by {global:.3e} (global L2, relative)");
}

/// `x* = x + dt (v + dt g)`, in f64.
fn advected(pos: &[Point], vel: &[Point], g: Point, dt: f32) -> Vec<[f64; 3]> {
    let dt = dt as f64;
    pos.iter()
        .zip(vel)
        .map(|(p, v)| std::array::from_fn(|a| p[a] as f64 + dt * (v[a] as f64 + dt * g[a] as f64)))
        .collect()
}

/// The particles with a partner at `|d|²/r² − 1` within 1e-4 (float32 noise of positions of a
/// few metres, ~1e-6 m, moves q by ~2e-5 at r = 0.1 m).
fn near_radius(x: &[[f64; 3]], r: f32) -> std::collections::BTreeSet<usize> {
    let r2 = (r as f64).powi(2);
    let mut near = std::collections::BTreeSet::new();
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let d2: f64 = (0..3).map(|a| (x[i][a] - x[j][a]).powi(2)).sum();
            if (d2 / r2 - 1.0).abs() < 1e-4 {
                near.insert(i);
                near.insert(j);
            }
        }
    }
    near
}

fn dist(a: Point, b: Point) -> f64 {
    (0..3).map(|k| (a[k] as f64 - b[k] as f64).powi(2)).sum::<f64>().sqrt()
}
