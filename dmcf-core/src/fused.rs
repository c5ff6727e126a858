//! The fused tap accumulation as a Burn backend extension: one op `taps_apply(x, op, adjoint)`
//! that runs [`TapOperator`](crate::taps::TapOperator) in Rust with rayon on NdArray tensors,
//! and its autodiff rule (the gradient of a linear operator is its adjoint).
//!
//! It replaces the generic `select` → scale → `select_assign(Add)` chain, which materialises a
//! `[T, C]` tensor per layer (T = taps ≈ 8 × edges), with one pass over the taps and no
//! intermediate. Other backends keep the generic path ([`IndexMode`](crate::stencil::IndexMode)).
// NdArray is deprecated upstream; it is our default CPU backend (see README).
#![allow(deprecated)]

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;
use std::task::{Context, Poll, Waker};

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{unary, Backward, Ops, OpsKind};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::NdArray;
use burn::backend::TensorMetadata;
use burn::backend::{backend_extension, Autodiff, Backend, Dispatch};
use burn::tensor::{DType, Tensor, TensorData};

use crate::taps::TapOperator;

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

/// Backends with a fused tap accumulation.
#[allow(deprecated)]
#[backend_extension(NdArray, Autodiff)]
pub trait TapsBackend: Backend {
    /// `x` `[R_in, C]` → `[R_out, C]` through the operator (`adjoint`: through its transpose).
    fn taps_apply(x: FloatTensor<Self>, op: Arc<TapOperator>, adjoint: bool) -> FloatTensor<Self>;
}

#[allow(deprecated)]
impl TapsBackend for NdArray {
    fn taps_apply(x: FloatTensor<Self>, op: Arc<TapOperator>, adjoint: bool) -> FloatTensor<Self> {
        let device = x.device();
        let data = ready(NdArray::float_into_data(x)).expect("NdArray tensor read");
        let shape: Vec<usize> = data.shape().to_vec();
        assert_eq!(shape.len(), 2, "taps_apply takes a rank-2 tensor");
        let (rows, c) = (shape[0], shape[1]);
        let groups = op.groups(adjoint);
        let want_rows = groups_in_rows(&op, adjoint);
        assert_eq!(rows, want_rows, "taps_apply: input has {rows} rows, the operator expects {want_rows}");
        let out = match data.dtype() {
            DType::F64 => {
                let x: Vec<f64> = data.try_into_vec::<f64>().expect("f64 data");
                TensorData::new(groups.apply(&x, c), [groups.out_rows(), c])
            }
            _ => {
                let x: Vec<f32> = data.convert::<f32>().try_into_vec::<f32>().expect("f32 data");
                TensorData::new(groups.apply(&x, c), [groups.out_rows(), c])
            }
        };
        NdArray::float_from_data(out, &device)
    }
}

/// Rows of the input of one direction: the forward's output rows for the adjoint.
fn groups_in_rows(op: &TapOperator, adjoint: bool) -> usize {
    if adjoint {
        op.forward.out_rows()
    } else {
        op.in_rows
    }
}

impl<B: Backend + TapsBackend, C: CheckpointStrategy> TapsBackend for Autodiff<B, C> {
    fn taps_apply(x: FloatTensor<Self>, op: Arc<TapOperator>, adjoint: bool) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct TapsBackward;

        impl<B: Backend + TapsBackend> Backward<B, 1> for TapsBackward {
            type State = (Arc<TapOperator>, bool);

            fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let (op, adjoint) = ops.state;
                unary::<B, _>(ops.parents, ops.node, grads, |grad| B::taps_apply(grad, op, !adjoint));
            }
        }

        let node = x.node();
        let out = B::taps_apply(x.into_primitive(), op.clone(), adjoint);
        match TapsBackward.prepare::<C>([node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish((op, adjoint), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// `x` `[R_in, C]` through the operator on any device whose backend implements the extension
/// (NdArray, with or without autodiff).
pub fn taps_apply(x: Tensor<2>, op: Arc<TapOperator>, adjoint: bool) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as TapsBackend>::taps_apply(x.into_dispatch(), op, adjoint))
}
