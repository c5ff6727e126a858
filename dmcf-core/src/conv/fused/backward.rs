//! The extension under autodiff: the forward op records the stencil, the kind and both inputs,
//! and its `Backward` calls the two gradient ops, each only when its input needs a gradient.

use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend};

use super::FusedConvBackend;
use crate::conv::layout::ConvKind;
use crate::conv::stencil::Stencil;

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
