//! # dmcf-core
//!
//! The model crate of dmcf-rs: fixed-radius neighbour search on a kiddo k-d tree, the
//! continuous convolution ([`cconv::CConv`], equal to Open3D's `ContinuousConv`) and the
//! antisymmetric continuous convolution ([`ascc::Ascc`]) that makes learned position
//! corrections conserve linear momentum exactly (Prantl et al., NeurIPS 2022).
//!
//! Data path of a layer: [`neighbors::fixed_radius_search`] → [`stencil::Stencil`] (the list
//! under one filter geometry, CPU) → [`stencil::DeviceStencil`] (prepared for a device) →
//! [`cconv::cconv`] / [`ascc::ascc`]: on NdArray the fused kernel ([`conv_kernel`], a Burn
//! backend extension in [`fused`]: taps computed per edge inside the kernel, one GEMM per
//! block), elsewhere accumulate + GEMM in Burn tensor ops; differentiable on every backend.
//!
//! On top: [`voxel`] resampling, the per-step [`graph::StepGraph`] (lists and stencils shared by
//! every layer of a step), the [`network::Network`] (the hierarchical ASCC network of DMCF, its
//! No-Sym ablation and DeepLagrangianFluids' CConv network; presets and weight importers), the
//! [`integrator`] and the [`simulator`].
//!
//! Shapes: positions `[N, 3]` as `[f32; 3]` rows (metres; unused dims 0 for 1D/2D), features
//! `[N, C]`, kernels `[Kz, Ky, Kx, Cin, Cout]` (Open3D layout).

pub mod ascc;
pub mod cconv;
pub mod conv;
pub mod device;
pub mod domain;
pub mod error;
pub mod filter;
pub mod graph;
mod huge_pages;
pub mod integrator;
pub mod neighbors;
pub mod network;
pub mod simulator;
#[cfg(test)]
pub(crate) mod testing;
pub mod threads;
pub mod voxel;

pub use ascc::{ascc, Ascc, AsccConfig};
pub use cconv::{cconv, CConv, CConvConfig};
pub use conv::{layout_for, DeviceStencil, IndexMode, Stencil};
pub use error::ConfigError;
pub use filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
pub use neighbors::{fixed_radius_search, NeighborError, NeighborList, Point};
pub use network::{Network, NetworkConfig, Preset, Variant};
pub use simulator::{rollout, step, Scene};
