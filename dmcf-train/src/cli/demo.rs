//! `dmcf demo`: the layers on a fluid block, showing the momentum guarantee.
//!
//! A random network CConv(fluid → fluid, [1, v] → 32) → ReLU → output layer predicts position
//! corrections Δx for a jittered 3D block. With the ASCC output layer `Σ_i Δx_i` is zero up to
//! float round-off for any weights; with a plain CConv output layer (the "No Sym" ablation) it
//! is not.

use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use dmcf_core::device::{device, host_f32, BackendKind};
use dmcf_core::{fixed_radius_search, AsccConfig, CConvConfig, DeviceStencil, Point};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Options of `dmcf demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Particles in the block.
    #[arg(long, default_value_t = 8000, value_parser = crate::arg_values::at_least_one)]
    pub n: usize,
    /// Backend: ndarray (CPU), wgpu (needs --features wgpu) or flex (CPU, needs --features flex).
    #[arg(long, default_value = "ndarray")]
    pub backend: BackendKind,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Per-component `|Σ_i Δx_i| / Σ_i |Δx_i|`, the relative momentum change of the correction.
fn momentum_ratio(dx: &[f32]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let (s, a) = dx.chunks_exact(3).fold((0.0f64, 0.0f64), |(s, a), r| (s + r[c] as f64, a + (r[c] as f64).abs()));
        *o = if a > 0.0 { s.abs() / a } else { 0.0 };
    }
    out
}

pub fn run(args: &DemoArgs) -> Result<()> {
    let dev = device(args.backend).map_err(anyhow::Error::msg)?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let spacing = 0.05f32;
    let side = (args.n as f64).cbrt().ceil() as usize;
    let pts: Vec<Point> = (0..args.n)
        .map(|i| {
            let (x, y, z) = (i % side, (i / side) % side, i / (side * side));
            let j = |k: usize, rng: &mut ChaCha8Rng| k as f32 * spacing + rng.gen_range(-0.005..0.005);
            [j(x, &mut rng), j(y, &mut rng), j(z, &mut rng)]
        })
        .collect();
    let radius = 2.25 * spacing;
    let t0 = Instant::now();
    let nl_all = fixed_radius_search(&pts, &pts, radius, false).context("neighbour search")?;
    let nl_others = fixed_radius_search(&pts, &pts, radius, true).context("neighbour search")?;
    let search_ms = t0.elapsed().as_secs_f64() * 1e3;

    let hidden = CConvConfig::new(4, 32, radius);
    let ascc_cfg = AsccConfig::new(32, 3, radius);
    let mut nosym_cfg = CConvConfig::new(32, 3, radius);
    nosym_cfg.ignore_query_point = true;
    // No bias: a bias alone would already break Σ Δx = 0; the point is the pairwise terms.
    nosym_cfg.bias = false;
    let t0 = Instant::now();
    let st_hidden = DeviceStencil::new(hidden.stencil(&nl_all), &dev, DType::F32);
    let st_ascc = DeviceStencil::new(ascc_cfg.stencil(&nl_others), &dev, DType::F32);
    let st_nosym = DeviceStencil::new(nosym_cfg.stencil(&nl_others), &dev, DType::F32);
    let stencil_ms = t0.elapsed().as_secs_f64() * 1e3;

    let vel: Vec<f32> = (0..args.n * 4).map(|k| if k % 4 == 0 { 1.0 } else { rng.gen_range(-1.0..1.0) }).collect();
    let feats = Tensor::<2>::from_data(TensorData::new(vel, [args.n, 4]), &dev);
    dev.seed(args.seed);
    let t0 = Instant::now();
    let h = burn::tensor::activation::relu(hidden.init(&dev).forward(feats, &st_hidden));
    let dx_ascc: Vec<f32> = host_f32(ascc_cfg.init(&dev).forward(h.clone(), &st_ascc));
    let net_ms = t0.elapsed().as_secs_f64() * 1e3;
    let dx_nosym: Vec<f32> = host_f32(nosym_cfg.init(&dev).forward(h, &st_nosym));

    println!("dmcf demo: {} particles, spacing {spacing} m, R = {radius} m, {} edges", args.n, nl_all.num_edges());
    println!("  neighbour search {search_ms:.1} ms, taps {stencil_ms:.1} ms, CConv + ASCC forward {net_ms:.1} ms");
    let show = |name: &str, r: [f64; 3]| {
        println!("  {name:<28} |Σ Δx| / Σ |Δx| per axis: {:.2e} {:.2e} {:.2e}", r[0], r[1], r[2])
    };
    show("ASCC output layer:", momentum_ratio(&dx_ascc));
    show("plain CConv output (No Sym):", momentum_ratio(&dx_nosym));
    Ok(())
}
