//! The fused CConv / ASCC op as a Burn backend extension: `fused_conv(features, kernel,
//! stencil, kind)` runs [`crate::conv::kernel`] in Rust with rayon on the host CPU backends'
//! tensors (NdArray; Flex with `--features flex`), and its autodiff rule calls the kernel's two
//! gradient functions (each only when its input needs a gradient). Other backends keep the
//! generic tensor-op path ([`IndexMode`](crate::conv::stencil::IndexMode)).
// NdArray is deprecated upstream; it is our default CPU backend (see README).
#![allow(deprecated)]

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;
use std::task::{Context, Poll, Waker};

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::NdArray;
use burn::backend::TensorMetadata;
use burn::backend::{backend_extension, Autodiff, AutodiffBackend, Backend, Dispatch};
use burn::tensor::{Tensor, TensorData};

use super::kernel as conv_kernel;
use super::layout::ConvKind;
use super::stencil::Stencil;

/// Waits for a future the backend has already completed (NdArray reads are synchronous).
fn ready<F: Future>(f: F) -> F::Output {
    let mut f = pin!(f);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return v;
        }
        std::thread::yield_now();
    }
}

/// Backends with the fused continuous convolution.
#[allow(deprecated)]
#[backend_extension(NdArray, Flex: cfg(feature = "flex"), Autodiff)]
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

/// A rank-2 float tensor's values (row-major) and shape.
struct Host {
    values: Values,
    rows: usize,
    cols: usize,
}

enum Values {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Row-major values of a rank-2 array view: one `memcpy` when it is contiguous, else a copy
/// through the 2D layout. (`into_data` of an array that autodiff or the model also holds —
/// nearly every input here — iterates element by element over a dynamic-rank view: it was a
/// quarter of a small-scene training step.)
fn rows_of<E: Copy>(view: ndarray::ArrayViewD<'_, E>, what: &str) -> (Vec<E>, usize, usize) {
    let shape = view.shape().to_vec();
    assert_eq!(shape.len(), 2, "fused conv: {what} must be rank 2, got shape {shape:?}");
    let values = match view.as_slice() {
        Some(s) => s.to_vec(),
        None => {
            let v2 = view.into_dimensionality::<ndarray::Ix2>().expect("rank 2");
            v2.as_standard_layout().iter().copied().collect()
        }
    };
    (values, shape[0], shape[1])
}

fn host(t: FloatTensor<NdArray>, what: &str) -> Host {
    use burn::backend::ndarray::NdArrayTensor;
    let (values, rows, cols) = match &t {
        NdArrayTensor::F32(s) => {
            let (v, r, c) = rows_of(s.view(), what);
            (Values::F32(v), r, c)
        }
        NdArrayTensor::F64(s) => {
            let (v, r, c) = rows_of(s.view(), what);
            (Values::F64(v), r, c)
        }
        _ => {
            // Other float dtypes: through TensorData, converted to f32.
            let data = ready(NdArray::float_into_data(t)).expect("NdArray tensor read");
            let shape = data.shape().to_vec();
            assert_eq!(shape.len(), 2, "fused conv: {what} must be rank 2, got shape {shape:?}");
            let v = data.convert::<f32>().into_vec::<f32>().expect("converted float data");
            (Values::F32(v), shape[0], shape[1])
        }
    };
    Host { values, rows, cols }
}

impl Values {
    fn into_f32(self) -> Vec<f32> {
        match self {
            Values::F32(v) => v,
            Values::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        }
    }
    fn into_f64(self) -> Vec<f64> {
        match self {
            Values::F32(v) => v.into_iter().map(f64::from).collect(),
            Values::F64(v) => v,
        }
    }
}

/// A rank-2 float tensor of any host backend, through its `TensorData` (one copy; f64 stays
/// f64, other dtypes become f32).
#[cfg(feature = "flex")]
fn host_via_data<B: Backend>(t: FloatTensor<B>, what: &str) -> Host {
    let data = ready(B::float_into_data(t)).expect("host tensor read");
    let shape = data.shape().to_vec();
    assert_eq!(shape.len(), 2, "fused conv: {what} must be rank 2, got shape {shape:?}");
    let values = if data.dtype() == burn::tensor::DType::F64 {
        Values::F64(data.into_vec::<f64>().expect("f64 data"))
    } else {
        Values::F32(data.convert::<f32>().into_vec::<f32>().expect("converted float data"))
    };
    Host { values, rows: shape[0], cols: shape[1] }
}

/// Runs `f` on the values of `inputs` in f64 if the first is f64, else in f32, and wraps the
/// result `[rows, cols]` as a tensor of backend `B` on `device`.
fn run<B: Backend>(
    inputs: Vec<Host>,
    shape: [usize; 2],
    device: &<FloatTensor<B> as TensorMetadata>::Device,
    f32_op: impl FnOnce(&[Vec<f32>]) -> Vec<f32>,
    f64_op: impl FnOnce(&[Vec<f64>]) -> Vec<f64>,
) -> FloatTensor<B> {
    let out = if inputs.first().is_some_and(|h| matches!(h.values, Values::F64(_))) {
        let vals: Vec<Vec<f64>> = inputs.into_iter().map(|h| h.values.into_f64()).collect();
        TensorData::new(f64_op(&vals), shape)
    } else {
        let vals: Vec<Vec<f32>> = inputs.into_iter().map(|h| h.values.into_f32()).collect();
        TensorData::new(f32_op(&vals), shape)
    };
    B::float_from_data(out, device)
}

/// The extension's three ops, as the kernel computes them on the host.
#[derive(Debug, Clone, Copy)]
enum Op {
    /// (features, kernel) → output.
    Forward,
    /// (kernel, gradient) → ∂features.
    GradFeatures,
    /// (features, gradient) → ∂kernel.
    GradKernel,
}

impl Op {
    /// The names of the two inputs (for shape errors).
    fn inputs(self) -> [&'static str; 2] {
        match self {
            Op::Forward => ["features", "kernel"],
            Op::GradFeatures => ["kernel", "gradient"],
            Op::GradKernel => ["features", "gradient"],
        }
    }

    /// `(Cin, Cout, output shape)` from the two inputs.
    fn dims(self, a: &Host, b: &Host, st: &Stencil) -> (usize, usize, [usize; 2]) {
        match self {
            Op::Forward => (a.cols, b.cols, [st.num_queries, b.cols]),
            Op::GradFeatures => {
                let cin = a.rows / st.kernel_volume;
                (cin, a.cols, [st.num_sources, cin])
            }
            Op::GradKernel => (a.cols, b.cols, [st.kernel_volume * a.cols, b.cols]),
        }
    }

    fn apply<T: conv_kernel::Real>(
        self,
        st: &Stencil,
        a: &[T],
        b: &[T],
        cin: usize,
        cout: usize,
        kind: ConvKind,
    ) -> Vec<T> {
        match self {
            Op::Forward => conv_kernel::forward(st, a, b, cin, cout, kind),
            Op::GradFeatures => conv_kernel::grad_features(st, a, b, cin, cout, kind),
            Op::GradKernel => conv_kernel::grad_kernel(st, a, b, cin, cout, kind),
        }
    }
}

/// Runs `op` on two tensors of a host backend `B`, read by `read`.
fn host_op<B: Backend>(
    op: Op,
    a: FloatTensor<B>,
    b: FloatTensor<B>,
    stencil: &Stencil,
    kind: ConvKind,
    read: fn(FloatTensor<B>, &str) -> Host,
) -> FloatTensor<B> {
    let device = a.device();
    let [name_a, name_b] = op.inputs();
    let (a, b) = (read(a, name_a), read(b, name_b));
    let (cin, cout, shape) = op.dims(&a, &b, stencil);
    run::<B>(
        vec![a, b],
        shape,
        &device,
        |v| op.apply(stencil, &v[0], &v[1], cin, cout, kind),
        |v| op.apply(stencil, &v[0], &v[1], cin, cout, kind),
    )
}

/// The extension on a host backend `$b` whose tensors `$read` reads.
macro_rules! host_fused_conv {
    ($b:ty, $read:expr) => {
        impl FusedConvBackend for $b {
            fn fused_conv(
                f: FloatTensor<Self>,
                w: FloatTensor<Self>,
                st: Arc<Stencil>,
                kind: ConvKind,
            ) -> FloatTensor<Self> {
                host_op::<Self>(Op::Forward, f, w, &st, kind, $read)
            }
            fn fused_conv_grad_features(
                w: FloatTensor<Self>,
                g: FloatTensor<Self>,
                st: Arc<Stencil>,
                kind: ConvKind,
            ) -> FloatTensor<Self> {
                host_op::<Self>(Op::GradFeatures, w, g, &st, kind, $read)
            }
            fn fused_conv_grad_kernel(
                f: FloatTensor<Self>,
                g: FloatTensor<Self>,
                st: Arc<Stencil>,
                kind: ConvKind,
            ) -> FloatTensor<Self> {
                host_op::<Self>(Op::GradKernel, f, g, &st, kind, $read)
            }
        }
    };
}

host_fused_conv!(NdArray, host);
#[cfg(feature = "flex")]
host_fused_conv!(burn::backend::Flex, host_via_data::<burn::backend::Flex>);

impl<B: Backend + FusedConvBackend, C: CheckpointStrategy> FusedConvBackend for Autodiff<B, C> {
    fn fused_conv(
        features: FloatTensor<Self>,
        kernel: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct ConvBackward;

        impl<B: Backend + FusedConvBackend> Backward<B, 2> for ConvBackward {
            /// The stencil, the kind, and the inputs each gradient needs (the other one's).
            type State = (Arc<Stencil>, ConvKind, FloatTensor<B>, FloatTensor<B>);

            fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let (stencil, kind, features, kernel) = ops.state;
                let grad = grads.consume::<B>(&ops.node);
                let [node_f, node_w] = ops.parents;
                if let Some(node) = node_w {
                    let dw = B::fused_conv_grad_kernel(features, grad.clone(), stencil.clone(), kind);
                    grads.register::<B>(node.id, dw);
                }
                if let Some(node) = node_f {
                    let df = B::fused_conv_grad_features(kernel, grad, stencil, kind);
                    grads.register::<B>(node.id, df);
                }
            }
        }

        let (f, node_f) = features.into_parts();
        let (w, node_w) = kernel.into_parts();
        let out = B::fused_conv(f.clone(), w.clone(), stencil.clone(), kind);
        match ConvBackward.prepare::<C>([node_f, node_w]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish((stencil, kind, f, w), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn fused_conv_grad_features(
        kernel: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self> {
        // Second derivatives are not needed by any of our losses: constants here.
        let out = B::fused_conv_grad_features(kernel.into_primitive(), grad.into_primitive(), stencil, kind);
        <Autodiff<B, C> as AutodiffBackend>::from_inner(out)
    }

    fn fused_conv_grad_kernel(
        features: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        stencil: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self> {
        let out = B::fused_conv_grad_kernel(features.into_primitive(), grad.into_primitive(), stencil, kind);
        <Autodiff<B, C> as AutodiffBackend>::from_inner(out)
    }
}

/// The fused convolution on any device whose backend implements the extension (NdArray, and
/// Flex with `--features flex`, with or without autodiff): `features` `[M, Cin]`, `kernel` `[K, Cin, Cout]` → `[N, Cout]`.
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
    use crate::conv::stencil::{DeviceStencil, IndexMode, Stencil};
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
            crate::conv::kernel::ConvKind::Plain,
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
            crate::conv::kernel::ConvKind::Plain,
        ));
        assert_eq!(plain, strided, "a transposed view read different values");
        let double = values(super::conv(
            from_values(f.clone(), [m, cin], &dev, DType::F64),
            kernel(DType::F64),
            st,
            crate::conv::kernel::ConvKind::Plain,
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
