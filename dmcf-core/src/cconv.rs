//! Continuous convolution (CConv), equal to Open3D's `ContinuousConv` (method.md §3).
//!
//! `out(x_i) = Σ_{j ∈ N(i)} w(|d_ij|²/R²) · Σ_corners t_c · W[c]ᵀ f_j (+ bias)`, with
//! `d_ij = p_j − x_i`, optionally divided by `Σ_j w(…)` (`normalize`).

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use crate::neighbors::NeighborList;
use crate::stencil::{conv_taps, DeviceStencil, Stencil};

fn default_kernel_size() -> [usize; 3] {
    [4, 4, 4]
}
fn yes() -> bool {
    true
}

/// Configuration of a [`CConv`] layer (TOML/serde; unknown keys are an error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CConvConfig {
    /// Input feature channels Cin.
    pub in_channels: usize,
    /// Output feature channels Cout.
    pub out_channels: usize,
    /// Kernel size `[Kz, Ky, Kx]` (2D: `[1, K, K]`, 1D: `[1, K, 1]`).
    #[serde(default = "default_kernel_size")]
    pub kernel_size: [usize; 3],
    /// Search radius R, metres; the filter extent is 2R.
    pub radius: f32,
    #[serde(default)]
    pub coordinate_mapping: CoordinateMapping,
    #[serde(default)]
    pub interpolation: Interpolation,
    #[serde(default = "yes")]
    pub align_corners: bool,
    /// Divide by the sum of the window over the neighbours (skipped where it is 0).
    #[serde(default)]
    pub normalize: bool,
    #[serde(default)]
    pub window: Window,
    /// Drop data points at exactly the query's coordinates.
    #[serde(default)]
    pub ignore_query_point: bool,
    /// Add a trainable bias.
    #[serde(default = "yes")]
    pub bias: bool,
    /// Filter-centre offset in cell units (only without `align_corners`).
    #[serde(default)]
    pub offset: [f32; 3],
}

impl CConvConfig {
    /// A config with the method's defaults (kernel [4,4,4], volume-preserving, linear,
    /// align_corners, poly6, bias, no normalisation).
    pub fn new(in_channels: usize, out_channels: usize, radius: f32) -> Self {
        CConvConfig {
            in_channels,
            out_channels,
            kernel_size: default_kernel_size(),
            radius,
            coordinate_mapping: CoordinateMapping::default(),
            interpolation: Interpolation::default(),
            align_corners: true,
            normalize: false,
            window: Window::Poly6,
            ignore_query_point: false,
            bias: true,
            offset: [0.0; 3],
        }
    }

    /// Checks the values; the error names the offending field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_common(self.in_channels, self.out_channels, self.kernel_size, self.radius)
    }

    /// The filter geometry (extent `2R`).
    pub fn geometry(&self) -> FilterGeometry {
        FilterGeometry {
            kernel_size: self.kernel_size,
            extent: 2.0 * self.radius,
            mapping: self.coordinate_mapping,
            interpolation: self.interpolation,
            align_corners: self.align_corners,
            offset: self.offset,
        }
    }

    /// Taps of this layer's filter on a neighbour list.
    pub fn stencil(&self, neighbors: &NeighborList) -> Stencil {
        Stencil::new(neighbors, &self.geometry(), self.window)
    }

    /// A layer with `W ~ U(−0.05, 0.05)` and zero bias.
    ///
    /// # Panics
    /// If the config is invalid (call [`CConvConfig::validate`] first for an error).
    pub fn init(&self, device: &Device) -> CConv {
        self.validate().unwrap_or_else(|e| panic!("invalid CConvConfig: {e}"));
        let [kz, ky, kx] = self.kernel_size;
        let kernel = Tensor::random(
            [kz, ky, kx, self.in_channels, self.out_channels],
            Distribution::Uniform(-0.05, 0.05),
            device,
        );
        let bias = self.bias.then(|| Param::from_tensor(Tensor::zeros([self.out_channels], device)));
        CConv { kernel: Param::from_tensor(kernel), bias, config: self.clone() }
    }
}

pub(crate) fn check_common(cin: usize, cout: usize, k: [usize; 3], radius: f32) -> Result<(), ConfigError> {
    if cin == 0 {
        return Err(ConfigError::new("in_channels", "must be at least 1"));
    }
    if cout == 0 {
        return Err(ConfigError::new("out_channels", "must be at least 1"));
    }
    if k.iter().any(|&s| s == 0) {
        return Err(ConfigError::new("kernel_size", format!("every size must be at least 1, got {k:?}")));
    }
    if !(radius.is_finite() && radius > 0.0) {
        return Err(ConfigError::new("radius", format!("must be positive and finite, got {radius}")));
    }
    Ok(())
}

/// A continuous convolution layer. Kernel in Open3D layout `[Kz, Ky, Kx, Cin, Cout]`, so
/// Open3D, DLF and DMCF weights load unchanged.
#[derive(Module, Debug)]
pub struct CConv {
    /// `[Kz, Ky, Kx, Cin, Cout]`.
    pub kernel: Param<Tensor<5>>,
    /// `[Cout]`.
    pub bias: Option<Param<Tensor<1>>>,
    #[module(skip)]
    pub config: CConvConfig,
}

impl CConv {
    /// A layer with the given weights (e.g. imported from Open3D/DLF/DMCF).
    /// `kernel` `[Kz, Ky, Kx, Cin, Cout]` must match the config; `bias` `[Cout]` is required
    /// iff `config.bias`.
    pub fn from_tensors(config: CConvConfig, kernel: Tensor<5>, bias: Option<Tensor<1>>) -> Result<Self, ConfigError> {
        config.validate()?;
        let [kz, ky, kx] = config.kernel_size;
        let want = [kz, ky, kx, config.in_channels, config.out_channels];
        if kernel.dims() != want {
            return Err(ConfigError::new("kernel", format!("shape {:?} does not match the config's {want:?}", kernel.dims())));
        }
        match (&bias, config.bias) {
            (Some(b), true) if b.dims() == [config.out_channels] => {}
            (None, false) => {}
            (b, _) => {
                return Err(ConfigError::new(
                    "bias",
                    format!("config.bias = {} but bias shape is {:?}", config.bias, b.as_ref().map(|b| b.dims())),
                ))
            }
        }
        Ok(CConv { kernel: Param::from_tensor(kernel), bias: bias.map(Param::from_tensor), config })
    }

    /// `features` `[M, Cin]` of the data points → `[N, Cout]` at the query points of `stencil`.
    pub fn forward(&self, features: Tensor<2>, stencil: &DeviceStencil) -> Tensor<2> {
        cconv(
            features,
            self.kernel.val(),
            self.bias.as_ref().map(|b| b.val()),
            stencil,
            self.config.normalize,
        )
    }
}

/// Functional CConv: `features` `[M, Cin]`, `kernel` `[Kz, Ky, Kx, Cin, Cout]`, optional `bias`
/// `[Cout]` → `[N, Cout]`. With `normalize`, the sum over neighbours is divided by the window
/// sum before the bias is added (Open3D's order).
pub fn cconv(
    features: Tensor<2>,
    kernel: Tensor<5>,
    bias: Option<Tensor<1>>,
    stencil: &DeviceStencil,
    normalize: bool,
) -> Tensor<2> {
    let [kz, ky, kx, cin, cout] = kernel.dims();
    let mut out = conv_taps(features, kernel.reshape([kz * ky * kx, cin, cout]), stencil);
    if normalize {
        out = out * stencil.inv_importance();
    }
    match bias {
        Some(b) => out + b.unsqueeze_dim(0),
        None => out,
    }
}
