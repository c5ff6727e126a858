//! The fused CConv / ASCC op as a Burn backend extension: `fused_conv(features, kernel,
//! stencil, kind)` runs [`crate::conv::fused::kernel`] in Rust with rayon on the host CPU backends'
//! tensors (NdArray; Flex with `--features flex`), and CubeCL kernels on Burn's CubeCL backend
//! (wgpu, with `--features wgpu`: `cube`). Its autodiff rule calls the two gradient ops (each
//! only when its input needs a gradient). Other backends keep the generic tensor-op path
//! ([`IndexMode`](crate::conv::IndexMode)).
// NdArray is deprecated upstream; it is our default CPU backend (see README).
#![allow(deprecated)]

mod backward;
#[cfg(feature = "wgpu")]
mod cube;
#[cfg(feature = "wgpu")]
pub(crate) use cube::upload_taps;
mod gemm;
mod host;
pub mod kernel;

use std::sync::Arc;

use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Backend, Dispatch};
use burn::tensor::Tensor;

use crate::conv::layout::ConvKind;
use crate::conv::stencil::Stencil;

/// Backends with the fused continuous convolution.
#[allow(deprecated)]
#[backend_extension(NdArray, Flex: cfg(feature = "flex"), Cube: cfg(feature = "wgpu"), Autodiff)]
pub trait FusedConvBackend: Backend {
    /// `features` `[M, Cin]`, `kernel` `[K·Cin, Cout]` → `[N, Cout]` over `stencil`.
    fn fused_conv(
        features: FloatTensor<Self>,
        kernel: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self>;
    /// `∂L/∂features` `[M, Cin]` from `grad` `[N, Cout]`.
    fn fused_conv_grad_features(
        kernel: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self>;
    /// `∂L/∂kernel` `[K·Cin, Cout]` from `grad` `[N, Cout]`.
    fn fused_conv_grad_kernel(
        features: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self>;
}

/// The fused convolution on any device whose backend implements the extension (NdArray; Flex
/// with `--features flex`; wgpu with `--features wgpu`; with or without autodiff): `features` `[M, Cin]`, `kernel` `[K, Cin, Cout]` → `[N, Cout]`.
pub fn conv(features: Tensor<2>, kernel: Tensor<3>, stencil: Arc<Stencil>, kind: ConvKind) -> Tensor<2> {
    let [kv, cin, cout] = kernel.dims();
    let kernel = kernel.reshape([kv * cin, cout]);
    Tensor::from_dispatch(<Dispatch as FusedConvBackend>::fused_conv(
        features.into_dispatch(),
        kernel.into_dispatch(),
        stencil,
        kind,
    ))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use burn::tensor::{DType, Device};

    use crate::ascc::{ascc, AsccConfig};
    use crate::cconv::{cconv, CConvConfig};
    use crate::conv::{DeviceStencil, IndexMode, Stencil};
    use crate::neighbors::fixed_radius_search;
    use crate::testing::*;

    /// Output, ∂features and ∂kernel of one layer call in `mode` (f32, autodiff NdArray).
    fn run(
        st: &Arc<Stencil>,
        mode: IndexMode,
        f: &[f64],
        k: &[f64],
        shape: ([usize; 2], [usize; 5]),
        ascc_layer: bool,
    ) -> [Vec<f64>; 3] {
        #[allow(deprecated)]
        let ad = Device::ndarray().autodiff();
        let s = DeviceStencil::new(st.clone(), &ad, DType::F32).with_index_mode(mode);
        let ft = from_values(f.to_vec(), shape.0, &ad, DType::F32).require_grad();
        let kt = from_values(k.to_vec(), shape.1, &ad, DType::F32).require_grad();
        let out =
            if ascc_layer { ascc(ft.clone(), kt.clone(), &s) } else { cconv(ft.clone(), kt.clone(), None, &s, false) };
        let o = values(out.clone());
        let weights =
            from_values((0..o.len()).map(|x| ((x * 7919) % 13) as f64 - 6.0).collect(), out.dims(), &ad, DType::F32);
        let grads = (out * weights).sum().backward();
        [o, values(ft.grad(&grads).unwrap()), values(kt.grad(&grads).unwrap())]
    }

    /// Inputs that are views (a transposed feature matrix, a kernel sliced out of a larger one)
    /// and f64 inputs read the same values as contiguous f32 ones.
    #[test]
    fn strided_and_f64_inputs_read_the_same_values() {
        let mut r = rng(5);
        let (m, n, rad, cin, cout) = (300, 200, 0.1, 4, 5);
        let side = side_for(m, 3, rad, 25.0);
        let (data, queries) = (uniform(&mut r, m, 3, side), uniform(&mut r, n, 3, side));
        let mut cfg = CConvConfig::new(cin, cout, rad);
        cfg.kernel_size = [4, 4, 4];
        let st = Arc::new(cfg.stencil(fixed_radius_search(&data, &queries, rad, false).unwrap()));
        let dev = Device::ndarray();
        let f: Vec<f64> = values(normal_tensor(&mut r, vec![m, cin], &dev, DType::F64));
        let k: Vec<f64> = values(normal_tensor(&mut r, vec![64 * cin, cout + 2], &dev, DType::F64));
        let kernel = |dtype| from_values(k.clone(), [64, cin, cout + 2], &dev, dtype).narrow(2, 1, cout);
        let plain = values(super::conv(
            from_values(f.clone(), [m, cin], &dev, DType::F32),
            kernel(DType::F32),
            st.clone(),
            crate::conv::fused::kernel::ConvKind::Plain,
        ));
        // The same features stored transposed and read through a transposed view.
        let mut ft = vec![0.0; m * cin];
        for i in 0..m {
            for c in 0..cin {
                ft[c * m + i] = f[i * cin + c];
            }
        }
        let strided = values(super::conv(
            from_values(ft, [cin, m], &dev, DType::F32).transpose(),
            kernel(DType::F32),
            st.clone(),
            crate::conv::fused::kernel::ConvKind::Plain,
        ));
        assert_eq!(plain, strided, "a transposed view read different values");
        let double = values(super::conv(
            from_values(f.clone(), [m, cin], &dev, DType::F64),
            kernel(DType::F64),
            st,
            crate::conv::fused::kernel::ConvKind::Plain,
        ));
        assert!(normwise(&plain, &double) < 1e-6, "f64 differs from f32 by {:e}", normwise(&plain, &double));
    }

    /// The fused kernel equals the generic tensor-op path (forward and both gradients) to 1e-6
    /// normwise in f32, for CConv (both layouts, 1D/2D/3D, more queries than sources) and ASCC.
    #[test]
    fn fused_equals_the_generic_path() {
        let mut r = rng(31);
        for dims in 1..=3 {
            let (kc, ka) = match dims {
                1 => ([1, 8, 1], [1, 8, 1]),
                2 => ([1, 8, 8], [1, 8, 8]),
                _ => ([4, 4, 4], [6, 6, 6]),
            };
            let (m, n, rad) = (400, 500, 0.1);
            let side = side_for(m, dims, rad, 25.0);
            let data = uniform(&mut r, m, dims, side);
            let queries = uniform(&mut r, n, dims, side);
            for &(cin, cout) in &[(3usize, 8usize), (16, 3)] {
                let mut cfg = CConvConfig::new(cin, cout, rad);
                cfg.kernel_size = kc;
                let st = Arc::new(cfg.stencil(fixed_radius_search(&data, &queries, rad, false).unwrap()));
                let kv: usize = kc.iter().product();
                let f: Vec<f64> = values(normal_tensor(&mut r, vec![m, cin], &Device::ndarray(), DType::F64));
                let k: Vec<f64> = values(normal_tensor(&mut r, vec![kv * cin, cout], &Device::ndarray(), DType::F64));
                let shape = ([m, cin], [kc[0], kc[1], kc[2], cin, cout]);
                let a = run(&st, IndexMode::Fused, &f, &k, shape, false);
                let b = run(&st, IndexMode::Select, &f, &k, shape, false);
                for (what, x, y) in [("output", &a[0], &b[0]), ("∂features", &a[1], &b[1]), ("∂kernel", &a[2], &b[2])]
                {
                    let e = normwise(x, y);
                    assert!(e < 1e-6, "CConv {dims}D {cin}->{cout}: {what} differs by {e:e}");
                }
            }
            let mut cfg = AsccConfig::new(4, 3, rad);
            cfg.kernel_size = ka;
            let st = Arc::new(cfg.stencil(fixed_radius_search(&data, &data, rad, true).unwrap()));
            let kv: usize = ka.iter().product();
            let f = values(normal_tensor(&mut r, vec![m, 4], &Device::ndarray(), DType::F64));
            let k = values(normal_tensor(&mut r, vec![kv * 4, 3], &Device::ndarray(), DType::F64));
            let shape = ([m, 4], [ka[0], ka[1], ka[2], 4, 3]);
            let a = run(&st, IndexMode::Fused, &f, &k, shape, true);
            let b = run(&st, IndexMode::Select, &f, &k, shape, true);
            for (what, x, y) in [("output", &a[0], &b[0]), ("∂features", &a[1], &b[1]), ("∂kernel", &a[2], &b[2])] {
                let e = normwise(x, y);
                assert!(e < 1e-6, "ASCC {dims}D: {what} differs by {e:e}");
            }
        }
    }
}
