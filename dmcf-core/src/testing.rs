//! Random inputs for the property tests (test builds only).

use burn::tensor::{DType, Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation};
use crate::neighbors::Point;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// The coordinates a `dims`-dimensional problem uses: 1D is the y (gravity) axis, as the
/// `[1, K, 1]` kernels expect; 2D is x, y.
pub fn active_axes(dims: usize) -> &'static [usize] {
    match dims {
        1 => &[1],
        2 => &[0, 1],
        _ => &[0, 1, 2],
    }
}

/// `n` points uniform in `[0, side)` along the active axes (unused coordinates exactly 0).
pub fn uniform(rng: &mut ChaCha8Rng, n: usize, dims: usize, side: f32) -> Vec<Point> {
    (0..n)
        .map(|_| {
            let mut p = [0.0; 3];
            for &a in active_axes(dims) {
                p[a] = rng.gen_range(0.0..side);
            }
            p
        })
        .collect()
}

/// `n` points in a few tight Gaussian blobs, a tenth of them exact duplicates of others.
pub fn clustered(rng: &mut ChaCha8Rng, n: usize, dims: usize, sigma: f32) -> Vec<Point> {
    let centres = uniform(rng, 4, dims, 1.0);
    let normal = Normal::new(0.0f32, sigma).unwrap();
    let mut pts: Vec<Point> = (0..n)
        .map(|i| {
            let c = centres[i % centres.len()];
            let mut p = [0.0; 3];
            for &a in active_axes(dims) {
                p[a] = c[a] + normal.sample(rng);
            }
            p
        })
        .collect();
    for i in 0..n / 10 {
        let src = rng.gen_range(0..n);
        pts[i] = pts[src];
    }
    pts
}

/// Side of a cube in which `n` uniform points have about `k` neighbours within `r`.
pub fn side_for(n: usize, dims: usize, r: f32, k: f32) -> f32 {
    let vol_ball = match dims {
        1 => 2.0 * r,
        2 => std::f32::consts::PI * r * r,
        _ => 4.0 / 3.0 * std::f32::consts::PI * r * r * r,
    };
    (n as f32 * vol_ball / k).powf(1.0 / dims as f32)
}

/// A `[rows, cols]` tensor of N(0, 1) values in `dtype`.
pub fn normal_tensor(rng: &mut ChaCha8Rng, shape: Vec<usize>, device: &Device, dtype: DType) -> Tensor<2> {
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| Normal::new(0.0, 1.0).unwrap().sample(rng)).collect();
    Tensor::from_data(TensorData::new(v, shape), (device, dtype))
}

/// Values of a tensor of any rank as f64.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_into_vec::<f64>().unwrap()
}

/// A tensor of any rank from f64 values.
pub fn from_values<const D: usize>(v: Vec<f64>, shape: [usize; D], device: &Device, dtype: DType) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (device, dtype))
}

/// `max |a − b| / max |b|`.
pub fn normwise(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let max = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    if max == 0.0 {
        err
    } else {
        err / max
    }
}

/// Checks autodiff gradients of `loss = Σ forward(inputs) ⊙ R` (R random) against central
/// finite differences, on NdArray in f64. `inputs` are flat f64 values; `forward` receives them
/// as rank-1 tensors (on the autodiff device for the analytic pass, on the plain device for the
/// differences) and reshapes them itself. Probes `probes` random entries of every input and
/// returns the worst `|g_ad − g_fd| / max(1, max |g_fd|)`.
pub fn gradient_check(
    inputs: &[Vec<f64>],
    forward: &dyn Fn(&Device, Vec<Tensor<1>>) -> Tensor<2>,
    probes: usize,
    seed: u64,
) -> f64 {
    #[allow(deprecated)]
    let plain = Device::ndarray();
    let ad = plain.clone().autodiff();
    let mut rng = rng(seed);
    let make = |vals: &[Vec<f64>], dev: &Device| -> Vec<Tensor<1>> {
        vals.iter().map(|v| from_values(v.clone(), [v.len()], dev, DType::F64)).collect()
    };
    let out_shape = forward(&plain, make(inputs, &plain)).dims();
    let r: Vec<f64> = (0..out_shape[0] * out_shape[1]).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let loss = |vals: &[Vec<f64>]| -> f64 {
        let out = values(forward(&plain, make(vals, &plain)));
        out.iter().zip(&r).map(|(a, b)| a * b).sum()
    };
    let tracked: Vec<Tensor<1>> = make(inputs, &ad).into_iter().map(|t| t.require_grad()).collect();
    let out = forward(&ad, tracked.clone());
    let rt = from_values(r.clone(), [out_shape[0], out_shape[1]], &ad, DType::F64);
    let grads = (out * rt).sum().backward();
    let mut worst = 0.0f64;
    for (k, t) in tracked.iter().enumerate() {
        let g = t.grad(&grads).map(values).unwrap_or_else(|| vec![0.0; inputs[k].len()]);
        let eps = 1e-4;
        let mut fd_vals = Vec::new();
        let mut ad_vals = Vec::new();
        for _ in 0..probes {
            let idx = rng.gen_range(0..inputs[k].len());
            let mut plus = inputs.to_vec();
            plus[k][idx] += eps;
            let mut minus = inputs.to_vec();
            minus[k][idx] -= eps;
            fd_vals.push((loss(&plus) - loss(&minus)) / (2.0 * eps));
            ad_vals.push(g[idx]);
        }
        let scale = fd_vals.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        for (a, f) in ad_vals.iter().zip(&fd_vals) {
            worst = worst.max((a - f).abs() / scale);
        }
    }
    worst
}

/// A 3D filter of kernel `[6, 6, 6]` over a ball of radius 0.1, with the mapping, interpolation
/// and corners every layer uses by default.
pub fn geometry_6() -> FilterGeometry {
    FilterGeometry {
        kernel_size: [6, 6, 6],
        extent: 0.2,
        mapping: CoordinateMapping::BallToCubeVolumePreserving,
        interpolation: Interpolation::Linear,
        align_corners: true,
        offset: [0.0; 3],
    }
}
