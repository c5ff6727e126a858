//! Continuous convolution (CConv), equal to Open3D's `ContinuousConv` (docs/method.md §3).
//!
//! `out(x_i) = Σ_{j ∈ N(i)} w(|d_ij|²/R²) · Σ_corners t_c · W[c]ᵀ f_j (+ bias)`, with
//! `d_ij = p_j − x_i`, optionally divided by `Σ_j w(…)` (`normalize`).

use std::sync::Arc;

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};

use crate::conv::{conv_taps, DeviceStencil, Stencil};
use crate::error::ConfigError;
use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use crate::neighbors::NeighborList;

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
        FilterGeometry::of_ball(
            self.kernel_size,
            self.radius,
            self.coordinate_mapping,
            self.interpolation,
            self.align_corners,
            self.offset,
        )
    }

    /// Taps of this layer's filter on a neighbour list.
    pub fn stencil(&self, neighbors: impl Into<Arc<NeighborList>>) -> Stencil {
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
            return Err(ConfigError::new(
                "kernel",
                format!("shape {:?} does not match the config's {want:?}", kernel.dims()),
            ));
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
        cconv(features, self.kernel.val(), self.bias.as_ref().map(|b| b.val()), stencil, self.config.normalize)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::IndexMode;
    use crate::neighbors::{fixed_radius_search, Point};
    use crate::testing::*;
    use burn::tensor::DType;
    use rand::Rng;

    fn kernel_for(dims: usize) -> [usize; 3] {
        match dims {
            1 => [1, 8, 1],
            2 => [1, 8, 8],
            _ => [4, 4, 4],
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = rng(10);
        for dims in 1..=3 {
            for &(cin, cout) in &[(2, 4), (5, 2)] {
                for &normalize in &[false, true] {
                    for mode in [IndexMode::Fused, IndexMode::Select, IndexMode::GatherScatter] {
                        let r = 0.1;
                        let side = side_for(60, dims, r, 12.0);
                        let data = uniform(&mut rng, 60, dims, side);
                        let queries = uniform(&mut rng, 40, dims, side);
                        let mut cfg = CConvConfig::new(cin, cout, r);
                        cfg.kernel_size = kernel_for(dims);
                        cfg.normalize = normalize;
                        let nl = fixed_radius_search(&data, &queries, r, false).unwrap();
                        let st = std::sync::Arc::new(cfg.stencil(&nl));
                        let kv: usize = cfg.kernel_size.iter().product();
                        let [kz, ky, kx] = cfg.kernel_size;
                        let gen = |rng: &mut rand_chacha::ChaCha8Rng, n: usize| -> Vec<f64> {
                            (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
                        };
                        let inputs = vec![gen(&mut rng, 60 * cin), gen(&mut rng, kv * cin * cout), gen(&mut rng, cout)];
                        let forward = |dev: &Device, t: Vec<Tensor<1>>| {
                            let s = DeviceStencil::new(st.clone(), dev, DType::F64).with_index_mode(mode);
                            let [f, k, b]: [Tensor<1>; 3] = t.try_into().unwrap();
                            cconv(f.reshape([60, cin]), k.reshape([kz, ky, kx, cin, cout]), Some(b), &s, normalize)
                        };
                        let worst = gradient_check(&inputs, &forward, 12, 99);
                        assert!(
                            worst < 1e-8,
                            "dims {dims} {cin}->{cout} normalize {normalize} {mode:?}: gradient error {worst:e}"
                        );
                    }
                }
            }
        }
    }

    /// Output of a random CConv on (data, queries) with features `feats` `[M, Cin]`.
    fn run(layer: &CConv, data: &[Point], queries: &[Point], feats: Vec<f64>, device: &Device) -> Vec<f64> {
        let cin = layer.config.in_channels;
        let nl = fixed_radius_search(data, queries, layer.config.radius, false).unwrap();
        let st = DeviceStencil::new(layer.config.stencil(&nl), device, DType::F32);
        let f = from_values(feats, [data.len(), cin], device, DType::F32);
        values(layer.forward(f, &st))
    }

    #[test]
    fn translation_invariant_and_permutation_equivariant() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut rng = rng(11);
        for dims in 1..=3 {
            let (m, n, cin, cout, r) = (1500, 700, 3, 6, 0.05);
            let mut cfg = CConvConfig::new(cin, cout, r);
            cfg.kernel_size = kernel_for(dims);
            let layer = cfg.init(&device);
            let side = side_for(m, dims, r, 30.0);
            let data = uniform(&mut rng, m, dims, side);
            let queries = uniform(&mut rng, n, dims, side);
            let feats: Vec<f64> = (0..m * cin).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let base = run(&layer, &data, &queries, feats.clone(), &device);

            // Translation: every point moved by the same vector.
            let mut shift = [0.0f32; 3];
            for &a in active_axes(dims) {
                let s = &mut shift[a];
                *s = rng.gen_range(-3.0..3.0);
            }
            let mv = |p: &Point| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]];
            let data_t: Vec<Point> = data.iter().map(mv).collect();
            let queries_t: Vec<Point> = queries.iter().map(mv).collect();
            let moved = run(&layer, &data_t, &queries_t, feats.clone(), &device);
            let err = normwise(&moved, &base);
            assert!(err < 1e-4, "dims {dims}: translation changed the output by {err:e} (normwise)");

            // Permutation of both sets: outputs follow the query permutation.
            let mut pd: Vec<usize> = (0..m).collect();
            let mut pq: Vec<usize> = (0..n).collect();
            rand::seq::SliceRandom::shuffle(&mut pd[..], &mut rng);
            rand::seq::SliceRandom::shuffle(&mut pq[..], &mut rng);
            let data_p: Vec<Point> = pd.iter().map(|&i| data[i]).collect();
            let queries_p: Vec<Point> = pq.iter().map(|&i| queries[i]).collect();
            let feats_p: Vec<f64> = pd.iter().flat_map(|&i| feats[i * cin..(i + 1) * cin].to_vec()).collect();
            let permuted = run(&layer, &data_p, &queries_p, feats_p, &device);
            let expected: Vec<f64> = pq.iter().flat_map(|&i| base[i * cout..(i + 1) * cout].to_vec()).collect();
            let err = normwise(&permuted, &expected);
            assert!(err < 1e-5, "dims {dims}: permutation changed the output by {err:e} (normwise)");
        }
    }

    #[test]
    fn empty_neighbourhoods_give_the_bias() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        let cfg = CConvConfig::new(2, 3, 0.1);
        let layer = cfg.init(&device);
        let b = Tensor::<1>::from_floats([0.5, -1.0, 2.0], &device);
        let layer = CConv::from_tensors(cfg, layer.kernel.val(), Some(b)).unwrap();
        let out = run(&layer, &[[5.0, 5.0, 5.0]], &[[0.0; 3], [1.0, 0.0, 0.0]], vec![1.0, 1.0], &device);
        assert_eq!(out, vec![0.5, -1.0, 2.0, 0.5, -1.0, 2.0]);
        let out = run(&layer, &[], &[[0.0; 3]], vec![], &device);
        assert_eq!(out, vec![0.5, -1.0, 2.0]);
    }

    #[test]
    fn bad_config_names_the_field() {
        let mut cfg = CConvConfig::new(2, 3, 0.1);
        cfg.kernel_size = [0, 4, 4];
        assert_eq!(cfg.validate().unwrap_err().field, "kernel_size");
        let cfg = CConvConfig::new(2, 3, -1.0);
        assert_eq!(cfg.validate().unwrap_err().field, "radius");
        let e =
            toml::from_str::<CConvConfig>("in_channels = 1\nout_channels = 2\nradius = 0.1\nkernal_size = [4, 4, 4]\n")
                .unwrap_err();
        assert!(e.to_string().contains("kernal_size"), "{e}");
    }
}
