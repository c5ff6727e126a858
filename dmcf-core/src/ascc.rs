//! Antisymmetric continuous convolution (ASCC), the momentum-conserving output layer
//! (method.md §4).
//!
//! `out_i = Σ_{j ∈ N(i), j ≠ i} a(|d_ij|) · (f_i + f_j)ᵀ G(d_ij)` with `G(−d) = −G(d)`, so the
//! contribution of the pair (i, j) to `out_i` is exactly the negative of its contribution to
//! `out_j`, and `Σ_i out_i = 0` for any weights and any point set.
//!
//! `G` is built from a trainable half kernel `W_h` (size `K/2` along `sym_axis`) by point
//! reflection and negation: `G = concat([−flip_all(W_h), W_h], sym_axis)`. The layer is computed
//! as two convolutions sharing one stencil: `Σ_j a_ij f_jᵀ G(d_ij) + f_iᵀ Σ_j a_ij G(d_ij)`.

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};

use crate::cconv::check_common;
use crate::error::ConfigError;
use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use crate::neighbors::NeighborList;
use crate::stencil::{conv_taps, DeviceStencil, Stencil};

fn default_kernel_size() -> [usize; 3] {
    [6, 6, 6]
}
fn default_sym_axis() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn peak() -> Window {
    Window::Peak
}

/// Configuration of an [`Ascc`] layer (TOML/serde; unknown keys are an error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AsccConfig {
    pub in_channels: usize,
    pub out_channels: usize,
    /// Full kernel size `[Kz, Ky, Kx]` (3D `[6,6,6]`, 2D `[1,8,8]`, 1D `[1,8,1]`); even along
    /// `sym_axis`.
    #[serde(default = "default_kernel_size")]
    pub kernel_size: [usize; 3],
    /// Search radius R, metres (the finest level's radius).
    pub radius: f32,
    /// Kernel axis (0 = z, 1 = y, 2 = x) along which the trainable half is mirrored.
    #[serde(default = "default_sym_axis")]
    pub sym_axis: usize,
    #[serde(default)]
    pub coordinate_mapping: CoordinateMapping,
    #[serde(default)]
    pub interpolation: Interpolation,
    #[serde(default = "yes")]
    pub align_corners: bool,
    #[serde(default = "peak")]
    pub window: Window,
}

impl AsccConfig {
    /// The method's ASCC: kernel [6,6,6], sym axis y, peak window, volume-preserving, linear.
    pub fn new(in_channels: usize, out_channels: usize, radius: f32) -> Self {
        AsccConfig {
            in_channels,
            out_channels,
            kernel_size: default_kernel_size(),
            radius,
            sym_axis: 1,
            coordinate_mapping: CoordinateMapping::default(),
            interpolation: Interpolation::default(),
            align_corners: true,
            window: Window::Peak,
        }
    }

    /// Checks the values; the error names the offending field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_common(self.in_channels, self.out_channels, self.kernel_size, self.radius)?;
        if self.sym_axis > 2 {
            return Err(ConfigError::new("sym_axis", format!("must be 0, 1 or 2, got {}", self.sym_axis)));
        }
        if self.kernel_size[self.sym_axis] % 2 != 0 {
            return Err(ConfigError::new(
                "kernel_size",
                format!("must be even along sym_axis {}, got {:?}", self.sym_axis, self.kernel_size),
            ));
        }
        if self.interpolation == Interpolation::NearestNeighbor {
            // Rounding half away from zero is not odd at cell borders: antisymmetry would break.
            return Err(ConfigError::new("interpolation", "nearest_neighbor is not antisymmetric; use linear"));
        }
        Ok(())
    }

    /// The filter geometry (extent `2R`).
    pub fn geometry(&self) -> FilterGeometry {
        FilterGeometry {
            kernel_size: self.kernel_size,
            extent: 2.0 * self.radius,
            mapping: self.coordinate_mapping,
            interpolation: self.interpolation,
            align_corners: self.align_corners,
            offset: [0.0; 3],
        }
    }

    /// Shape of the trainable half kernel `[.., Cin, Cout]`.
    pub fn half_kernel_shape(&self) -> [usize; 5] {
        let mut k = self.kernel_size;
        k[self.sym_axis] /= 2;
        [k[0], k[1], k[2], self.in_channels, self.out_channels]
    }

    /// Taps of this layer's filter on a neighbour list. The list must be of one point set with
    /// itself, searched with `ignore_query_point` (self excluded).
    pub fn stencil(&self, neighbors: &NeighborList) -> Stencil {
        assert!(neighbors.ignore_query_point, "ASCC needs a neighbour list that excludes the query point");
        Stencil::new(neighbors, &self.geometry(), self.window)
    }

    /// A layer with `W_h ~ U(−0.05, 0.05)`.
    ///
    /// # Panics
    /// If the config is invalid (call [`AsccConfig::validate`] first for an error).
    pub fn init(&self, device: &Device) -> Ascc {
        self.validate().unwrap_or_else(|e| panic!("invalid AsccConfig: {e}"));
        let half = Tensor::random(self.half_kernel_shape(), Distribution::Uniform(-0.05, 0.05), device);
        Ascc { half_kernel: Param::from_tensor(half), config: self.clone() }
    }
}

/// The antisymmetric convolution layer. No bias: a bias would break `Σ_i out_i = 0`.
#[derive(Module, Debug)]
pub struct Ascc {
    /// The trainable half `[.., Cin, Cout]`, half size along `sym_axis`.
    pub half_kernel: Param<Tensor<5>>,
    #[module(skip)]
    pub config: AsccConfig,
}

impl Ascc {
    /// A layer with the given trainable half kernel (e.g. imported from DMCF).
    pub fn from_half_kernel(config: AsccConfig, half_kernel: Tensor<5>) -> Result<Self, ConfigError> {
        config.validate()?;
        if half_kernel.dims() != config.half_kernel_shape() {
            return Err(ConfigError::new(
                "half_kernel",
                format!("shape {:?} does not match the config's {:?}", half_kernel.dims(), config.half_kernel_shape()),
            ));
        }
        Ok(Ascc { half_kernel: Param::from_tensor(half_kernel), config })
    }

    /// The full antisymmetric kernel `[Kz, Ky, Kx, Cin, Cout]`.
    pub fn kernel(&self) -> Tensor<5> {
        antisymmetric_kernel(self.half_kernel.val(), self.config.sym_axis)
    }

    /// `features` `[N, Cin]` → `[N, Cout]` on one point set (`stencil` of the set with itself).
    pub fn forward(&self, features: Tensor<2>, stencil: &DeviceStencil) -> Tensor<2> {
        ascc(features, self.kernel(), stencil)
    }
}

/// `G = concat([−flip_all(half), half], sym_axis)`: then `G[K−1−z, K−1−y, K−1−x] = −G[z, y, x]`.
pub fn antisymmetric_kernel(half: Tensor<5>, sym_axis: usize) -> Tensor<5> {
    let mirrored = half.clone().flip([0, 1, 2]).neg();
    Tensor::cat(vec![mirrored, half], sym_axis)
}

/// Functional ASCC: `features` `[N, Cin]`, full antisymmetric `kernel` `[Kz, Ky, Kx, Cin, Cout]`
/// → `[N, Cout]`, as `conv(f; G)_i + f_iᵀ M_i` with `M_i = Σ_j a_ij G(d_ij)`.
pub fn ascc(features: Tensor<2>, kernel: Tensor<5>, stencil: &DeviceStencil) -> Tensor<2> {
    let [n, cin] = features.dims();
    assert_eq!(stencil.num_queries, stencil.num_sources, "ASCC runs on one point set");
    let [kz, ky, kx, kcin, cout] = kernel.dims();
    let kv = kz * ky * kx;
    let flat = kernel.reshape([kv, kcin, cout]);
    let conv_term = conv_taps(features.clone(), flat.clone(), stencil);
    // M_i = Σ_k S[i, k] · G[k] with S the per-cell tap sums: [N, K] · [K, Cin·Cout].
    let m = stencil.cell_sums().matmul(flat.reshape([kv, cin * cout])).reshape([n, cin, cout]);
    let centre_term = (features.reshape([n, cin, 1]) * m).sum_dim(1).reshape([n, cout]);
    conv_term + centre_term
}
