//! Layer benchmark: neighbour search, CConv/ASCC forward and forward + backward on a 3D fluid
//! block (lattice spacing 0.05 m, R = 0.1125 m).
//!
//! ```text
//! cargo run --release -p dmcf-core --example bench_layer -- --n 10000 [--layer cconv|ascc] [--json]
//! ```
//! CConv: kernel [4,4,4], 8 → 32 channels, poly6 window, volume-preserving mapping.
//! ASCC: kernel [6,6,6], 32 → 3 channels, peak window, same radius and block.
//! Prints medians over `--reps` runs, in milliseconds. `search_ms` is the kiddo search;
//! `stencil_ms` = `taps_ms` (building the stencil: per-query window sums; on the generic paths
//! also the materialised taps) + `prepare_ms` (what the devices need before the first call: the
//! reversed edge list for the fused transposed gradients, or the tap tensors); `fwd_ms` /
//! `fwd_bwd_ms` run the layer (the forward+backward time includes its forward and the gradients
//! of both the features and the kernel).
//!
//! Also printed: the FLOP floor of the layer, `N·K·Cin·Cout` multiply-adds for the GEMM plus
//! `E·8·min(Cin, Cout)` for the per-edge accumulation (8 trilinear taps per edge), and the
//! achieved GFLOP/s of the forward (2 flops per multiply-add).

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::{DType, Distribution};
use clap::Parser;
use dmcf_core::device::{device, BackendKind};
use dmcf_core::{fixed_radius_search, AsccConfig, CConvConfig, DeviceStencil, IndexMode, Point};

#[derive(Parser, Debug)]
struct Args {
    /// Number of particles.
    #[arg(long, default_value_t = 10_000)]
    n: usize,
    /// Which layer: cconv or ascc.
    #[arg(long, default_value = "cconv")]
    layer: String,
    /// Repetitions (the median is reported).
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// Backend: ndarray, wgpu (needs --features wgpu) or flex (needs --features flex).
    #[arg(long, default_value = "ndarray")]
    backend: BackendKind,
    /// Rayon threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Use the generic tensor-op path (select / select_assign on the CPU, gather / scatter on a
    /// GPU) instead of the fused kernel (the host kernel on the CPU, the CubeCL kernels on wgpu).
    #[arg(long)]
    generic: bool,
}

/// The first `n` points of a cubic lattice of spacing 0.05 m.
fn block(n: usize) -> Vec<Point> {
    let side = (n as f64).cbrt().ceil() as usize;
    (0..n)
        .map(|i| {
            let (x, y, z) = (i % side, (i / side) % side, i / (side * side));
            [x as f32 * 0.05, y as f32 * 0.05, z as f32 * 0.05]
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn time<T>(f: impl FnOnce() -> T) -> (f64, T) {
    let t = Instant::now();
    let out = f();
    (t.elapsed().as_secs_f64() * 1e3, out)
}

fn main() {
    // Products on the calling thread, split over rayon by the kernel (`dmcf_core::threads`).
    dmcf_core::threads::single_threaded_gemm();
    let args = Args::parse();
    if args.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(args.threads).build_global().unwrap();
    }
    let dev = device(args.backend).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    let ad = dev.clone().autodiff();
    let radius = 0.1125f32;
    let pts = block(args.n);
    let ascc = match args.layer.as_str() {
        "cconv" => false,
        "ascc" => true,
        other => {
            eprintln!("error: --layer must be cconv or ascc, got '{other}'");
            std::process::exit(2)
        }
    };
    let cconv_cfg = CConvConfig::new(8, 32, radius);
    let ascc_cfg = AsccConfig::new(32, 3, radius);
    let cin = if ascc { 32 } else { 8 };

    let (mut search, mut stencil, mut fwd, mut fwd_bwd) = (vec![], vec![], vec![], vec![]);
    let (mut taps_ms, mut prep_ms) = (vec![], vec![]);
    let mut edges = 0;
    let mut taps = 0;
    // One untimed repetition first: GPU backends compile (and autotune) their kernels on first
    // use, which is not the layer's run time.
    for rep in 0..=args.reps {
        let (t, nl) = time(|| std::sync::Arc::new(fixed_radius_search(&pts, &pts, radius, ascc).unwrap()));
        search.push(t);
        edges = nl.num_edges();
        let (t_taps, s) = time(|| {
            let s = if ascc { ascc_cfg.stencil(nl.clone()) } else { cconv_cfg.stencil(nl.clone()) };
            if args.generic {
                s.tap_list();
            }
            s
        });
        let (t_prep, (st, st_ad)) = time(|| {
            let shared = std::sync::Arc::new(s);
            let (mut a, mut b) =
                (DeviceStencil::new(shared.clone(), &dev, DType::F32), DeviceStencil::new(shared, &ad, DType::F32));
            if args.generic {
                // Select on the CPU; on a GPU gather/scatter (select_assign was measured wrong there).
                let mode =
                    if dmcf_core::device::is_host_cpu(&dev) { IndexMode::Select } else { IndexMode::GatherScatter };
                (a, b) = (a.with_index_mode(mode), b.with_index_mode(mode));
            }
            let (cin, cout) = if ascc { (32, 3) } else { (8, 32) };
            a.prepare(cin, cout);
            b.prepare(cin, cout);
            // Uploads to a GPU are queued: wait for them here, not in the first forward.
            dev.sync().expect("device sync");
            (a, b)
        });
        taps_ms.push(t_taps);
        prep_ms.push(t_prep);
        let t = t_taps + t_prep;
        stencil.push(t);
        taps = if args.generic { st.host().tap_list().weight.len() } else { 0 };
        let feats = Tensor::<2>::random([args.n, cin], Distribution::Normal(0.0, 1.0), &dev);
        let (layer_c, layer_a) = (cconv_cfg.init(&dev), ascc_cfg.init(&dev));
        // Inputs and weights drawn before the clock starts (devices run lazily).
        let _ = (feats.clone().into_data(), layer_c.kernel.val().into_data(), layer_a.half_kernel.val().into_data());
        let run = || {
            let out = if ascc { layer_a.forward(feats.clone(), &st) } else { layer_c.forward(feats.clone(), &st) };
            out.into_data()
        };
        let (t, _) = time(run);
        fwd.push(t);
        let feats_ad = Tensor::<2>::from_data(feats.into_data(), &ad).require_grad();
        let (layer_c, layer_a) = (cconv_cfg.init(&ad), ascc_cfg.init(&ad));
        let _ = (layer_c.kernel.val().into_data(), layer_a.half_kernel.val().into_data());
        let (t, _) = time(|| {
            let out = if ascc {
                layer_a.forward(feats_ad.clone(), &st_ad)
            } else {
                layer_c.forward(feats_ad.clone(), &st_ad)
            };
            let grads = out.sum().backward();
            let kernel_grad = if ascc {
                layer_a.half_kernel.val().grad(&grads).map(|g| g.into_data())
            } else {
                layer_c.kernel.val().grad(&grads).map(|g| g.into_data())
            };
            (feats_ad.grad(&grads).unwrap().into_data(), kernel_grad.expect("kernel gradient"))
        });
        fwd_bwd.push(t);
        if rep == 0 {
            for v in [&mut search, &mut stencil, &mut fwd, &mut fwd_bwd, &mut taps_ms, &mut prep_ms] {
                v.clear();
            }
        }
    }
    let (search, stencil, fwd, fwd_bwd) = (median(search), median(stencil), median(fwd), median(fwd_bwd));
    let (taps_ms, prep_ms) = (median(taps_ms), median(prep_ms));
    let (cin, cout, kv) = if ascc { (32usize, 3usize, 216usize) } else { (8, 32, 64) };
    let floor_macs = (args.n * kv * cin * cout + edges * 8 * cin.min(cout)) as f64;
    let gflops = 2.0 * floor_macs / (fwd * 1e-3) / 1e9;
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "n": args.n, "layer": args.layer, "backend": format!("{:?}", args.backend).to_lowercase(),
                "edges": edges, "taps": taps,
                "search_ms": search, "stencil_ms": stencil, "taps_ms": taps_ms, "prepare_ms": prep_ms, "fwd_ms": fwd, "fwd_bwd_ms": fwd_bwd,
                "reps": args.reps, "threads": rayon::current_num_threads(), "generic": args.generic,
                "floor_mmacs": floor_macs / 1e6, "fwd_gflops": gflops,
            })
        );
    } else {
        println!(
            "{} n={} edges={edges} taps={taps}: search {search:.1} ms, stencil {stencil:.1} ms (taps {taps_ms:.1} + prepare {prep_ms:.1}), fwd {fwd:.1} ms, fwd+bwd {fwd_bwd:.1} ms; floor {:.0} M multiply-adds, fwd {gflops:.2} GFLOP/s",
            args.layer, args.n, floor_macs / 1e6
        );
    }
}
