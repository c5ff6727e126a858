//! The generic convolution path, in plain Burn tensor ops, so that it runs and differentiates on
//! every backend:
//! - *im2col* (`Cin ≤ Cout`): `A[i·K + k, :] += w · f[j, :]`, then `out = A[N, K·Cin] · W[K·Cin, Cout]`;
//! - *transposed* (`Cin > Cout`): `H = f · W'[Cin, K·Cout]`, then `out[i, :] += w · H[j·K + k, :]`.
//!
//! Both do the same GEMM; the per-tap work and the intermediate scale with `min(Cin, Cout)`.

use burn::tensor::Tensor;

use super::device_stencil::DeviceStencil;
use super::layout::{layout_for, TapLayout};

/// The generic (tensor-op) path of [`crate::conv::conv_taps`], which checks the shapes and
/// dispatches: `out_i = Σ_{taps (i, j, k, w)} w · W[k]ᵀ f_j` with `features` `[M, Cin]`, `kernel`
/// `[K, Cin, Cout]`, returning `[N, Cout]`. Runs in chunks of queries that keep every buffer
/// below the stencil's chunk size.
pub fn generic_conv_taps(features: Tensor<2>, kernel: Tensor<3>, stencil: &DeviceStencil) -> Tensor<2> {
    let [m, cin] = features.dims();
    let [kv, _, cout] = kernel.dims();
    // The transposed layout's H covers every data point at once; where it would be larger
    // than a chunk, im2col (chunked over queries) keeps every buffer bounded.
    let transposed = layout_for(cin, cout) == TapLayout::Transposed && m * kv * cout <= stencil.chunk_elements;
    let pieces: Vec<Tensor<2>> = if !transposed {
        // im2col: A[i·K + k, :] += w · f[j, :], then one GEMM per chunk of queries.
        let w = kernel.reshape([kv * cin, cout]);
        stencil
            .chunks(cin, kv * cin)
            .into_iter()
            .map(|c| {
                let a = stencil.accumulate(features.clone(), TapLayout::Im2col, c);
                a.reshape([c.q1 - c.q0, kv * cin]).matmul(w.clone())
            })
            .collect()
    } else {
        // transposed: H[j·K + k, :] = W[k]ᵀ f_j, then out[i, :] += w · H[j·K + k, :]
        let w_t = kernel.swap_dims(0, 1).reshape([cin, kv * cout]);
        let h = features.matmul(w_t).reshape([m * kv, cout]);
        stencil.chunks(cout, 0).into_iter().map(|c| stencil.accumulate(h.clone(), TapLayout::Transposed, c)).collect()
    };
    if pieces.len() == 1 {
        pieces.into_iter().next().expect("one piece")
    } else {
        Tensor::cat(pieces, 0)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use burn::tensor::{DType, Device};

    use super::*;
    use crate::conv::device_stencil::IndexMode;
    use crate::conv::stencil::Stencil;
    use crate::filter::{FilterGeometry, Window};
    use crate::neighbors::fixed_radius_search;
    use crate::testing::{rng, side_for, uniform};

    /// The generic path split into many query chunks (both layouts, and the transposed
    /// layout's fallback to im2col) gives the whole result: outputs and both gradients to
    /// 1e-12 in f64, in 1D, 2D and 3D.
    #[test]
    fn chunked_generic_path_equals_the_whole() {
        #[allow(deprecated)]
        let dev = Device::ndarray().autodiff();
        let mut r = rng(21);
        for dims in 1..=3 {
            let kernel_size = match dims {
                1 => [1, 8, 1],
                2 => [1, 8, 8],
                _ => [4, 4, 4],
            };
            let kv: usize = kernel_size.iter().product();
            let radius = 0.1;
            let (m, n) = (150, 90);
            let side = side_for(m, dims, radius, 20.0);
            let data = uniform(&mut r, m, dims, side);
            let queries = uniform(&mut r, n, dims, side);
            let nl = fixed_radius_search(&data, &queries, radius, false).unwrap();
            let geom = FilterGeometry { kernel_size, extent: 2.0 * radius, ..crate::testing::geometry_6() };
            let host = Arc::new(Stencil::new(nl, &geom, Window::Poly6));
            let taps = host.tap_list().weight.len();
            for (cin, cout) in [(3, 5), (5, 3)] {
                let feats = crate::testing::normal_tensor(&mut r, vec![m, cin], &dev, DType::F64);
                let kernel = crate::testing::normal_tensor(&mut r, vec![kv * cin, cout], &dev, DType::F64);
                let run = |elements: usize| {
                    let st = DeviceStencil::new(host.clone(), &dev, DType::F64)
                        .with_index_mode(IndexMode::GatherScatter)
                        .with_chunk_elements(elements);
                    let f = feats.clone().require_grad();
                    let k = kernel.clone().require_grad();
                    let out = generic_conv_taps(f.clone(), k.clone().reshape([kv, cin, cout]), &st);
                    let g = (out.clone() * out.clone()).sum().backward();
                    let transposed = layout_for(cin, cout) == TapLayout::Transposed && m * kv * cout <= elements;
                    let pieces = if transposed { st.chunks(cout, 0).len() } else { st.chunks(cin, kv * cin).len() };
                    let v = |t: Tensor<2>| crate::testing::values(t.inner());
                    (pieces, [v(out), v(f.grad(&g).unwrap()), v(k.grad(&g).unwrap())])
                };
                let (one, whole) = run(usize::MAX);
                assert_eq!(one, 1);
                // Small enough for many chunks; in between, the transposed layout keeps its H
                // (m·K·cout elements) while its taps are chunked.
                for elements in [64, m * kv * cout, taps] {
                    let (pieces, got) = run(elements);
                    assert!(pieces > 1, "dims {dims} {cin}->{cout}: {pieces} piece(s) at {elements}");
                    for (name, a, b) in
                        [("output", &got[0], &whole[0]), ("∂f", &got[1], &whole[1]), ("∂W", &got[2], &whole[2])]
                    {
                        let e = crate::testing::normwise(a, b);
                        assert!(e < 1e-12, "dims {dims} {cin}->{cout} at {elements}: {name} differs by {e:e}");
                    }
                }
            }
        }
    }
}
