//! The layers on the other backends agree with NdArray (forward and gradients): wgpu with
//! `--features wgpu` (the CubeCL kernels, its default, and the generic tensor-op path), which
//! needs a Vulkan driver (on a machine without a GPU, Mesa's lavapipe: `apt-get install
//! mesa-vulkan-drivers libvulkan1`; sizes stay small, as lavapipe's buffers are), and Flex (the
//! fused host kernel) with `--features flex`.
//!
//! ```text
//! cargo test -p dmcf-core --features wgpu --test backends
//! cargo test -p dmcf-core --features flex --test backends
//! ```
#![cfg(any(feature = "wgpu", feature = "flex"))]

use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use dmcf_core::device::{device, host_f32, BackendKind};
use dmcf_core::{fixed_radius_search, Ascc, AsccConfig, CConv, CConvConfig, DeviceStencil, IndexMode, Point};

/// A jittered lattice block of `n` points, spacing 0.05 m.
fn block(n: usize, seed: u64) -> Vec<Point> {
    let side = (n as f64).cbrt().ceil() as usize;
    let mut s = seed;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.01
    };
    (0..n)
        .map(|i| {
            let (x, y, z) = (i % side, (i / side) % side, i / (side * side));
            [x as f32 * 0.05 + rnd(), y as f32 * 0.05 + rnd(), z as f32 * 0.05 + rnd()]
        })
        .collect()
}

fn features(n: usize, c: usize, dev: &Device) -> Tensor<2> {
    let v: Vec<f32> = (0..n * c).map(|k| ((k * 7919 % 1000) as f32 / 500.0) - 1.0).collect();
    Tensor::from_data(TensorData::new(v, [n, c]), dev)
}

fn normwise(a: &[f32], b: &[f32]) -> f32 {
    let max = b.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs())) / max
}

/// (output, d loss / d features, d loss / d kernel) of one layer on one device, in the device's
/// own index mode or in `mode`.
fn run(
    dev: &Device,
    mode: Option<IndexMode>,
    ascc: bool,
    pts: &[Point],
    kernel: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let ad = dev.clone().autodiff();
    let n = pts.len();
    let r = 0.1125;
    let nl = fixed_radius_search(pts, pts, r, ascc).unwrap();
    if ascc {
        let cfg = AsccConfig::new(8, 3, r);
        let st = DeviceStencil::new(cfg.stencil(&nl), &ad, DType::F32);
        assert_eq!(st.index_mode, IndexMode::for_device(dev));
        let st = match mode {
            Some(m) => st.with_index_mode(m),
            None => st,
        };
        let half =
            Tensor::<5>::from_data(TensorData::new(kernel.to_vec(), cfg.half_kernel_shape()), &ad).require_grad();
        let layer = Ascc::from_half_kernel(cfg, half.clone()).unwrap();
        let f = features(n, 8, &ad).require_grad();
        let out = layer.forward(f.clone(), &st);
        let g = (out.clone() * out.clone()).sum().backward();
        (host_f32(out), host_f32(f.grad(&g).unwrap()), host_f32(half.grad(&g).unwrap()))
    } else {
        let cfg = CConvConfig::new(4, 16, r);
        let st = DeviceStencil::new(cfg.stencil(&nl), &ad, DType::F32);
        let st = match mode {
            Some(m) => st.with_index_mode(m),
            None => st,
        };
        let k = Tensor::<5>::from_data(TensorData::new(kernel.to_vec(), [4, 4, 4, 4, 16]), &ad).require_grad();
        let layer = CConv::from_tensors(cfg, k.clone(), Some(Tensor::zeros([16], &ad))).unwrap();
        let f = features(n, 4, &ad).require_grad();
        let out = layer.forward(f.clone(), &st);
        let g = (out.clone() * out.clone()).sum().backward();
        (host_f32(out), host_f32(f.grad(&g).unwrap()), host_f32(k.grad(&g).unwrap()))
    }
}

/// One layer on `backend` (in `mode`, else the backend's own) against NdArray, each of output
/// and gradients within `bound` normwise.
fn compare(backend: BackendKind, mode: Option<IndexMode>, ascc: bool, kernel_len: usize, bound: f32) {
    let pts = block(3000, 3);
    let kernel: Vec<f32> = (0..kernel_len).map(|k| ((k * 104729 % 2000) as f32 / 1000.0 - 1.0) * 0.05).collect();
    let cpu = run(&device(BackendKind::Ndarray).unwrap(), None, ascc, &pts, &kernel);
    let other = run(&device(backend).unwrap(), mode, ascc, &pts, &kernel);
    let layer = if ascc { "ASCC" } else { "CConv" };
    let backend = format!("{backend:?} ({})", mode.map_or("own mode".into(), |m| format!("{m:?}")));
    for (name, a, b) in
        [("output", &other.0, &cpu.0), ("feature grad", &other.1, &cpu.1), ("kernel grad", &other.2, &cpu.2)]
    {
        let e = normwise(a, b);
        eprintln!("{layer} {name}: {backend:?} vs ndarray normwise {e:e}");
        assert!(e < bound, "{layer} {name}: {backend:?} vs ndarray normwise {e:e}");
    }
}

const CCONV_KERNEL: usize = 4 * 4 * 4 * 4 * 16;
const ASCC_HALF_KERNEL: usize = 6 * 3 * 6 * 8 * 3;

/// The CubeCL kernels are wgpu's own mode; the generic path stays the fallback.
#[cfg(feature = "wgpu")]
#[test]
fn cconv_on_wgpu_equals_ndarray() {
    #[allow(deprecated)]
    let cpu = Device::ndarray();
    assert_eq!(IndexMode::for_device(&device(BackendKind::Wgpu).unwrap()), IndexMode::Fused);
    assert_eq!(IndexMode::for_device(&cpu), IndexMode::Fused);
    compare(BackendKind::Wgpu, None, false, CCONV_KERNEL, 1e-5);
    compare(BackendKind::Wgpu, Some(IndexMode::GatherScatter), false, CCONV_KERNEL, 1e-4);
}

#[cfg(feature = "wgpu")]
#[test]
fn ascc_on_wgpu_equals_ndarray() {
    compare(BackendKind::Wgpu, None, true, ASCC_HALF_KERNEL, 1e-5);
    compare(BackendKind::Wgpu, Some(IndexMode::GatherScatter), true, ASCC_HALF_KERNEL, 1e-4);
}

/// The CubeCL kernels against the host kernel on every shape they see: 1D, 2D and 3D filters,
/// fewer and more input than output channels, more queries than sources, and the ASCC in each
/// dimension; output, ∂features and ∂kernel within 1e-5 normwise (f32 sums in other orders).
#[cfg(feature = "wgpu")]
#[test]
fn the_gpu_kernels_equal_the_cpu_kernel_on_every_shape() {
    use dmcf_core::conv::{ascc_taps, conv_taps};
    #[allow(deprecated)]
    let cpu = Device::ndarray().autodiff();
    let gpu = device(BackendKind::Wgpu).unwrap().autodiff();
    let mut seed = 11u64;
    let mut points = |n: usize, dims: usize, side: f32| -> Vec<Point> {
        (0..n)
            .map(|_| {
                let mut p = [0.0f32; 3];
                for a in p.iter_mut().take(dims) {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    *a = (seed >> 40) as f32 / (1u64 << 24) as f32 * side;
                }
                p
            })
            .collect()
    };
    let values = |n: usize, salt: usize| -> Vec<f32> {
        (0..n).map(|k| (((k + salt) * 7919 % 2001) as f32 / 1000.0) - 1.0).collect()
    };
    for dims in 1..=3 {
        let (kc, ka) = match dims {
            1 => ([1, 8, 1], [1, 8, 1]),
            2 => ([1, 8, 8], [1, 8, 8]),
            _ => ([4, 4, 4], [6, 6, 6]),
        };
        let side = [0.0, 2.0, 0.5, 0.3][dims];
        let (data, queries) = (points(400, dims, side), points(500, dims, side));
        let r = 0.1;
        let shapes: [(usize, usize, bool); 3] = [(3, 8, false), (16, 3, false), (4, 3, true)];
        for (cin, cout, is_ascc) in shapes {
            let (ks, q) = if is_ascc { (ka, &data) } else { (kc, &queries) };
            let kv: usize = ks.iter().product();
            let nl = fixed_radius_search(&data, q, r, is_ascc).unwrap();
            let host = if is_ascc {
                let mut cfg = AsccConfig::new(cin, cout, r);
                cfg.kernel_size = ks;
                cfg.stencil(&nl)
            } else {
                let mut cfg = CConvConfig::new(cin, cout, r);
                cfg.kernel_size = ks;
                cfg.stencil(&nl)
            };
            let host = std::sync::Arc::new(host);
            let f = values(data.len() * cin, 1);
            let w = values(kv * cin * cout, 2);
            let on = |dev: &Device| {
                let st = DeviceStencil::new(host.clone(), dev, DType::F32);
                assert_eq!(st.index_mode, IndexMode::Fused);
                let ft = Tensor::<2>::from_data(TensorData::new(f.clone(), [data.len(), cin]), dev).require_grad();
                let wt = Tensor::<3>::from_data(TensorData::new(w.clone(), [kv, cin, cout]), dev).require_grad();
                let out = if is_ascc {
                    ascc_taps(ft.clone(), wt.clone(), &st)
                } else {
                    conv_taps(ft.clone(), wt.clone(), &st)
                };
                let weights = Tensor::<2>::from_data(TensorData::new(values(out.dims()[0] * cout, 3), out.dims()), dev);
                let g = (out.clone() * weights).sum().backward();
                [host_f32(out), host_f32(ft.grad(&g).unwrap()), host_f32(wt.grad(&g).unwrap())]
            };
            let (a, b) = (on(&gpu), on(&cpu));
            for (what, x, y) in [("output", &a[0], &b[0]), ("∂features", &a[1], &b[1]), ("∂kernel", &a[2], &b[2])] {
                let e = normwise(x, y);
                eprintln!("{dims}D {cin}->{cout} ascc {is_ascc}: {what} normwise {e:e}");
                assert!(e < 1e-5, "{dims}D {cin}->{cout} ascc {is_ascc}: {what} differs by {e:e}");
            }
        }
    }
}

/// Queries with ~500 neighbours (a coarse level's, thousands of taps each) and sources read by
/// as many: their sums are split over threads, and equal the CPU kernel's within 1e-5 normwise
/// (one thread per output summing ~5000 taps came out wrong on lavapipe).
#[cfg(feature = "wgpu")]
#[test]
fn long_tap_sums_on_wgpu_equal_the_cpu_kernel() {
    use dmcf_core::conv::{ascc_taps, conv_taps};
    #[allow(deprecated)]
    let cpu = Device::ndarray().autodiff();
    let gpu = device(BackendKind::Wgpu).unwrap().autodiff();
    let data = block(2000, 9);
    let queries: Vec<Point> = data.iter().step_by(7).copied().collect();
    let r = 0.25;
    for is_ascc in [false, true] {
        let (cin, cout) = if is_ascc { (8, 3) } else { (16, 8) };
        let q = if is_ascc { &data } else { &queries };
        let nl = fixed_radius_search(&data, q, r, is_ascc).unwrap();
        let per_query = nl.num_edges() / q.len();
        assert!(per_query > 300, "{per_query} neighbours per query: not a long sum");
        let host = std::sync::Arc::new(if is_ascc {
            AsccConfig::new(cin, cout, r).stencil(nl)
        } else {
            CConvConfig::new(cin, cout, r).stencil(nl)
        });
        let kv = host.kernel_volume;
        let on = |dev: &Device| {
            let st = DeviceStencil::new(host.clone(), dev, DType::F32);
            let f = features(data.len(), cin, dev).require_grad();
            let w: Vec<f32> =
                (0..kv * cin * cout).map(|k| ((k * 104729 % 2000) as f32 / 1000.0 - 1.0) * 0.05).collect();
            let w = Tensor::<3>::from_data(TensorData::new(w, [kv, cin, cout]), dev).require_grad();
            let out = if is_ascc { ascc_taps(f.clone(), w.clone(), &st) } else { conv_taps(f.clone(), w.clone(), &st) };
            let g = (out.clone() * out.clone()).sum().backward();
            [host_f32(out), host_f32(f.grad(&g).unwrap()), host_f32(w.grad(&g).unwrap())]
        };
        let (a, b) = (on(&gpu), on(&cpu));
        for (what, x, y) in [("output", &a[0], &b[0]), ("∂features", &a[1], &b[1]), ("∂kernel", &a[2], &b[2])] {
            let e = normwise(x, y);
            eprintln!("long sums, ascc {is_ascc}, {per_query} per query: {what} normwise {e:e}");
            assert!(e < 1e-5, "long sums, ascc {is_ascc}: {what} differs by {e:e}");
        }
    }
}

/// A chunked stencil (inference on a scene whose edges do not fit at once) runs one chunk of
/// taps at a time on wgpu and gives the whole stencil's output.
#[cfg(feature = "wgpu")]
#[test]
fn a_chunked_stencil_on_wgpu_gives_the_whole_output() {
    use dmcf_core::conv::stencil::Chunks;
    use dmcf_core::neighbors::{flat_axes, NeighborSearch};
    use std::sync::Arc;
    let gpu = device(BackendKind::Wgpu).unwrap();
    let pts = block(2000, 5);
    let r = 0.1125;
    for is_ascc in [false, true] {
        let (cin, cout) = if is_ascc { (8, 3) } else { (4, 16) };
        let nl = fixed_radius_search(&pts, &pts, r, is_ascc).unwrap();
        let (ac, cc) = (AsccConfig::new(cin, cout, r), CConvConfig::new(cin, cout, r));
        let (geometry, window, whole) = if is_ascc {
            (ac.geometry(), ac.window, ac.stencil(nl))
        } else {
            (cc.geometry(), cc.window, cc.stencil(nl))
        };
        let kv = geometry.volume();
        let set = Arc::new(pts.clone());
        let chunks = Chunks {
            search: Arc::new(NeighborSearch::with_flat_axes(&pts, flat_axes(&pts, &pts)).unwrap()),
            data: set.clone(),
            queries: set,
            radius: r,
            ignore_query_point: is_ascc,
            rows: 300,
        };
        let chunked = dmcf_core::Stencil::chunked(chunks, &geometry, window, is_ascc);
        let f = features(pts.len(), cin, &gpu);
        let w: Vec<f32> = (0..kv * cin * cout).map(|k| ((k * 104729 % 2000) as f32 / 1000.0 - 1.0) * 0.05).collect();
        let w = Tensor::<3>::from_data(TensorData::new(w, [kv, cin, cout]), &gpu);
        let out = |st: dmcf_core::Stencil| {
            let st = DeviceStencil::new(st, &gpu, DType::F32);
            let y = if is_ascc {
                dmcf_core::conv::ascc_taps(f.clone(), w.clone(), &st)
            } else {
                dmcf_core::conv::conv_taps(f.clone(), w.clone(), &st)
            };
            host_f32(y)
        };
        let (a, b) = (out(chunked), out(whole));
        let e = normwise(&a, &b);
        assert!(e < 1e-6, "ascc {is_ascc}: the chunked output differs by {e:e}");
    }
}

/// Flex runs the same fused kernel: only the dense ops around it (the ASCC's kernel
/// mirroring, the loss) are Flex's own, so the bound is round-off.
#[cfg(feature = "flex")]
#[test]
fn cconv_on_flex_equals_ndarray() {
    compare(BackendKind::Flex, None, false, CCONV_KERNEL, 1e-6);
}

#[cfg(feature = "flex")]
#[test]
fn ascc_on_flex_equals_ndarray() {
    compare(BackendKind::Flex, None, true, ASCC_HALF_KERNEL, 1e-6);
}

#[cfg(feature = "wgpu")]
/// An empty scene is the simulator's clear error on wgpu too (zero-row tensors made the GPU
/// backend's broadcast panic in the predictor before the check moved ahead of it).
#[test]
fn an_empty_scene_on_wgpu_is_a_clear_error() {
    use dmcf_core::network::{Network, NetworkConfig, Preset};
    use dmcf_core::simulator::{rollout, Scene};
    let dev = device(BackendKind::Wgpu).unwrap();
    let net = Network::init(&NetworkConfig::preset(Preset::Dlf), &dev);
    let scene = Scene { boundary: vec![], normals: vec![], gravity: net.config.gravity };
    let err = rollout(&net, &scene, &[], &[], 3, &dev, |_, _, _, _| {}).err().expect("an error").to_string();
    assert!(err.contains("no fluid particles"), "{err}");
}
