//! The extension on the host CPU backends (NdArray; Flex with `--features flex`): their tensors'
//! values read into `Vec`s, the kernel run on them in f32 or f64, the result wrapped back.
#![allow(deprecated)]

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;
use std::task::{Context, Poll, Waker};

use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::Backend;
use burn::backend::NdArray;
use burn::backend::TensorMetadata;
use burn::tensor::TensorData;

use super::kernel as conv_kernel;
use super::FusedConvBackend;
use crate::conv::layout::ConvKind;
use crate::conv::stencil::Stencil;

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
/// nearly every input here — iterates element by element over a dynamic-rank view; what that
/// cost: docs/performance.md, *Why the code is shaped so*.)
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
