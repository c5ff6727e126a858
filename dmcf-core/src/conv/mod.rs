//! The convolution data path below the layers: neighbour CSR → taps → accumulate → GEMM.
//!
//! - [`layout`]: what a tap computes and how taps move channels (depends on nothing here);
//! - [`stencil`]: a neighbour list under one filter, host-side only ([`Stencil`]);
//! - [`device_stencil`]: a stencil made ready for one device ([`DeviceStencil`], [`IndexMode`]);
//! - [`generic`]: the tensor-op path that runs and differentiates on every backend;
//! - [`tap_orders`]: the taps grouped by query, source and cell, for the GPU kernels;
//! - [`fused`]: the fused host kernel as a Burn backend extension, in the shape of Burn's
//!   custom-kernel example: `mod.rs` (the extension trait and its entry point), `host` (the op
//!   on the CPU backends' tensors), `backward` (its autodiff rule), `kernel` (the numerics:
//!   taps edge by edge, im2col rows) and `gemm` (the dense part).
//!
//! This file is the one place that knows both paths: [`conv_taps`] and [`ascc_taps`] check the
//! shapes and send the work to the fused kernel on the host CPU backends and on wgpu
//! ([`IndexMode::Fused`]) and to the generic path everywhere else. Nothing below it imports it.

pub mod device_stencil;
pub mod fused;
pub mod generic;
pub mod layout;
pub mod stencil;
pub mod tap_orders;

use burn::tensor::Tensor;

pub use device_stencil::{DeviceStencil, IndexMode};
pub use layout::{layout_for, ConvKind, TapLayout};
pub use stencil::Stencil;

/// The tap-weighted convolution without bias or normalisation:
/// `out_i = Σ_{taps (i, j, k, w)} w · W[k]ᵀ f_j`.
///
/// * `features` — `[M, Cin]` input features of the data points.
/// * `kernel` — `[K, Cin, Cout]`, the `[Kz, Ky, Kx, Cin, Cout]` kernel with its spatial axes
///   flattened (cell `z·Ky·Kx + y·Kx + x`).
/// * returns `[N, Cout]`.
pub fn conv_taps(features: Tensor<2>, kernel: Tensor<3>, stencil: &DeviceStencil) -> Tensor<2> {
    let [m, cin] = features.dims();
    let [kv, kcin, cout] = kernel.dims();
    assert_eq!(kv, stencil.kernel_volume, "kernel has {kv} cells, stencil {}", stencil.kernel_volume);
    assert_eq!(kcin, cin, "kernel expects {kcin} input channels, features have {cin}");
    assert_eq!(
        m, stencil.num_sources,
        "features have {m} rows, the neighbour list {} data points",
        stencil.num_sources
    );
    if !stencil.host().has_edges() {
        return Tensor::zeros([stencil.num_queries, cout], (&features.device(), features.dtype()));
    }
    if stencil.index_mode == IndexMode::Fused {
        return fused::conv(features, kernel, stencil.host().clone(), ConvKind::Plain);
    }
    generic::generic_conv_taps(features, kernel, stencil)
}

/// The ASCC's pair sum on one point set: `out_i = Σ_{taps (i, j, k, w)} w · G[k]ᵀ (f_i + f_j)`
/// with `features` `[N, Cin]` and the flattened antisymmetric kernel `[K, Cin, Cout]`, returning
/// `[N, Cout]`. Fused, every tap carries `f_i + f_j` in one pass; generically it is the
/// convolution term plus the centre term `f_iᵀ M_i`, `M_i = Σ_k S[i, k] · G[k]` with `S` the
/// per-cell tap sums.
pub fn ascc_taps(features: Tensor<2>, kernel: Tensor<3>, stencil: &DeviceStencil) -> Tensor<2> {
    let [n, cin] = features.dims();
    let [kv, _, cout] = kernel.dims();
    assert_eq!(stencil.num_queries, stencil.num_sources, "ASCC runs on one point set");
    if stencil.index_mode == IndexMode::Fused {
        if !stencil.host().has_edges() {
            return Tensor::zeros([n, cout], (&features.device(), features.dtype()));
        }
        return fused::conv(features, kernel, stencil.host().clone(), ConvKind::Ascc);
    }
    let conv_term = conv_taps(features.clone(), kernel.clone(), stencil);
    let m = stencil.cell_sums().matmul(kernel.reshape([kv, cin * cout])).reshape([n, cin, cout]);
    let centre_term = (features.reshape([n, cin, 1]) * m).sum_dim(1).reshape([n, cout]);
    conv_term + centre_term
}
