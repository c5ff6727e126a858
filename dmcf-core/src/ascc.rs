//! Antisymmetric continuous convolution (ASCC), the momentum-conserving output layer
//! (docs/method.md §4).
//!
//! `out_i = Σ_{j ∈ N(i), j ≠ i} a(|d_ij|) · (f_i + f_j)ᵀ G(d_ij)` with `G(−d) = −G(d)`, so the
//! contribution of the pair (i, j) to `out_i` is exactly the negative of its contribution to
//! `out_j`, and `Σ_i out_i = 0` for any weights and any point set.
//!
//! `G` is built from a trainable half kernel `W_h` (size `K/2` along `sym_axis`) by point
//! reflection and negation: `G = concat([−flip_all(W_h), W_h], sym_axis)`. The layer is computed
//! as two convolutions sharing one stencil: `Σ_j a_ij f_jᵀ G(d_ij) + f_iᵀ Σ_j a_ij G(d_ij)`.

use std::sync::Arc;

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};

use crate::cconv::check_common;
use crate::conv::{DeviceStencil, Stencil};
use crate::error::ConfigError;
use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use crate::neighbors::NeighborList;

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

    /// The filter geometry (extent `2R`, centred).
    pub fn geometry(&self) -> FilterGeometry {
        FilterGeometry::of_ball(
            self.kernel_size,
            self.radius,
            self.coordinate_mapping,
            self.interpolation,
            self.align_corners,
            [0.0; 3],
        )
    }

    /// Shape of the trainable half kernel `[.., Cin, Cout]`.
    pub fn half_kernel_shape(&self) -> [usize; 5] {
        let mut k = self.kernel_size;
        k[self.sym_axis] /= 2;
        [k[0], k[1], k[2], self.in_channels, self.out_channels]
    }

    /// Taps of this layer's filter on a neighbour list. The list must be of one point set with
    /// itself, searched with `ignore_query_point` (self excluded).
    pub fn stencil(&self, neighbors: impl Into<Arc<NeighborList>>) -> Stencil {
        let neighbors = neighbors.into();
        assert!(neighbors.ignore_query_point, "ASCC needs a neighbour list that excludes the query point");
        Stencil::new_mirrored(neighbors, &self.geometry(), self.window)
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
    let [kz, ky, kx, cin, cout] = kernel.dims();
    crate::conv::ascc_taps(features, kernel.reshape([kz * ky * kx, cin, cout]), stencil)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::IndexMode;
    use crate::neighbors::{fixed_radius_search, Point};
    use crate::testing::*;
    use burn::tensor::DType;
    use rand::Rng;

    fn config(dims: usize, cin: usize, cout: usize, r: f32) -> AsccConfig {
        let mut cfg = AsccConfig::new(cin, cout, r);
        cfg.kernel_size = match dims {
            1 => [1, 8, 1],
            2 => [1, 8, 8],
            _ => [6, 6, 6],
        };
        cfg
    }

    /// Output `[N, Cout]` of a random ASCC (`W_h ~ U(−1, 1)`) on `pts` with N(0, 1) features.
    fn run(cfg: &AsccConfig, pts: &[Point], seed: u64, device: &Device) -> Vec<f64> {
        let mut rng = rng(seed);
        let half: Vec<f64> = (0..cfg.half_kernel_shape().iter().product()).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let layer = Ascc::from_half_kernel(cfg.clone(), from_values(half, cfg.half_kernel_shape(), device, DType::F32))
            .unwrap();
        let nl = fixed_radius_search(pts, pts, cfg.radius, true).unwrap();
        let st = DeviceStencil::new(cfg.stencil(&nl), device, DType::F32);
        let f = normal_tensor(&mut rng, vec![pts.len(), cfg.in_channels], device, DType::F32);
        values(layer.forward(f, &st))
    }

    /// max over channels of `|Σ_i out_i| / Σ_i |out_i|` (0 where the output is all zero).
    fn column_sum_ratio(out: &[f64], cout: usize) -> f64 {
        (0..cout)
            .map(|c| {
                let (s, a) = out.chunks_exact(cout).fold((0.0, 0.0), |(s, a), row| (s + row[c], a + row[c].abs()));
                if a == 0.0 {
                    assert_eq!(s, 0.0);
                    0.0
                } else {
                    s.abs() / a
                }
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn full_kernel_is_point_antisymmetric() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        for (k, axis) in [([6, 6, 6], 1), ([1, 8, 8], 1), ([1, 8, 1], 1), ([4, 4, 6], 2), ([2, 3, 3], 0)] {
            let mut cfg = AsccConfig::new(2, 3, 0.1);
            cfg.kernel_size = k;
            cfg.sym_axis = axis;
            let g = values(cfg.init(&device).kernel());
            let [kz, ky, kx] = k;
            let idx = |z: usize, y: usize, x: usize, c: usize| (((z * ky + y) * kx + x) * 6) + c;
            for z in 0..kz {
                for y in 0..ky {
                    for x in 0..kx {
                        for c in 0..6 {
                            assert_eq!(g[idx(z, y, x, c)], -g[idx(kz - 1 - z, ky - 1 - y, kx - 1 - x, c)]);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn momentum_is_conserved_on_random_sets() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut rng = rng(20);
        let mut seed = 100;
        for dims in 1..=3 {
            let r = 0.05;
            let cfg = config(dims, 4, 3, r);
            let mut sets: Vec<(String, Vec<Point>)> = Vec::new();
            for &n in &[2usize, 37, 3000, 100_000] {
                if n == 2 {
                    // Two points closer than R.
                    let mut p = [[0.0f32; 3]; 2];
                    for &a in active_axes(dims) {
                        p[1][a] = rng.gen_range(-0.02..0.02);
                    }
                    sets.push(("pair".into(), p.to_vec()));
                    continue;
                }
                sets.push((format!("uniform {n}"), uniform(&mut rng, n, dims, side_for(n, dims, r, 30.0))));
            }
            sets.push(("clustered 2000".into(), clustered(&mut rng, 2000, dims, 0.02)));
            sets.push(("coincident 500".into(), vec![[0.3, 0.2, 0.1]; 500]));
            let mut half_coincident = uniform(&mut rng, 400, dims, side_for(400, dims, r, 20.0));
            for i in 0..200 {
                half_coincident[i] = half_coincident[399 - i % 7];
            }
            sets.push(("half coincident 400".into(), half_coincident));
            for (name, pts) in sets {
                seed += 1;
                let out = run(&cfg, &pts, seed, &device);
                let ratio = column_sum_ratio(&out, 3);
                eprintln!("{dims}D {name}: column-sum ratio {ratio:e}");
                assert!(ratio <= 1e-6, "{dims}D {name}: |Σ out| / Σ |out| = {ratio:e}");
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = rng(21);
        for dims in 1..=3 {
            for &(cin, cout) in &[(3, 2), (2, 4)] {
                for mode in [IndexMode::Fused, IndexMode::Select, IndexMode::GatherScatter] {
                    let r = 0.1;
                    let n = 50;
                    let pts = uniform(&mut rng, n, dims, side_for(n, dims, r, 10.0));
                    let cfg = config(dims, cin, cout, r);
                    let nl = fixed_radius_search(&pts, &pts, r, true).unwrap();
                    let st = std::sync::Arc::new(cfg.stencil(&nl));
                    let hs = cfg.half_kernel_shape();
                    let gen = |rng: &mut rand_chacha::ChaCha8Rng, k: usize| -> Vec<f64> {
                        (0..k).map(|_| rng.gen_range(-1.0..1.0)).collect()
                    };
                    let inputs = vec![gen(&mut rng, n * cin), gen(&mut rng, hs.iter().product())];
                    let forward = |dev: &Device, t: Vec<Tensor<1>>| {
                        let s = DeviceStencil::new(st.clone(), dev, DType::F64).with_index_mode(mode);
                        let [f, h]: [Tensor<1>; 2] = t.try_into().unwrap();
                        ascc(f.reshape([n, cin]), antisymmetric_kernel(h.reshape(hs), cfg.sym_axis), &s)
                    };
                    let worst = gradient_check(&inputs, &forward, 12, 98);
                    assert!(worst < 1e-8, "{dims}D {cin}->{cout} {mode:?}: gradient error {worst:e}");
                }
            }
        }
    }

    #[test]
    fn translation_invariant_and_permutation_equivariant() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut rng = rng(22);
        for dims in 1..=3 {
            let (n, r) = (1200, 0.05);
            let cfg = config(dims, 5, 3, r);
            let pts = uniform(&mut rng, n, dims, side_for(n, dims, r, 30.0));
            let base = run(&cfg, &pts, 7, &device);
            let mut shift = [0.0f32; 3];
            for &a in active_axes(dims) {
                let s = &mut shift[a];
                *s = rng.gen_range(-3.0..3.0);
            }
            let moved: Vec<Point> = pts.iter().map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]).collect();
            let err = normwise(&run(&cfg, &moved, 7, &device), &base);
            assert!(err < 1e-4, "{dims}D: translation changed the output by {err:e}");

            // Permuting the points permutes the outputs (features permuted with them).
            let mut perm: Vec<usize> = (0..n).collect();
            rand::seq::SliceRandom::shuffle(&mut perm[..], &mut rng);
            let mut frng = crate::testing::rng(5);
            let feats = normal_tensor(&mut frng, vec![n, 5], &device, DType::F32);
            let fv = values(feats.clone());
            let layer = cfg.init(&device);
            let eval = |p: &[Point], f: Tensor<2>| {
                let nl = fixed_radius_search(p, p, r, true).unwrap();
                values(layer.forward(f, &DeviceStencil::new(cfg.stencil(&nl), &device, DType::F32)))
            };
            let out = eval(&pts, feats);
            let pts_p: Vec<Point> = perm.iter().map(|&i| pts[i]).collect();
            let fp: Vec<f64> = perm.iter().flat_map(|&i| fv[i * 5..(i + 1) * 5].to_vec()).collect();
            let out_p = eval(&pts_p, from_values(fp, [n, 5], &device, DType::F32));
            let expected: Vec<f64> = perm.iter().flat_map(|&i| out[i * 3..(i + 1) * 3].to_vec()).collect();
            let err = normwise(&out_p, &expected);
            assert!(err < 1e-5, "{dims}D: permutation changed the output by {err:e}");
        }
    }

    #[test]
    fn bad_config_names_the_field() {
        let mut cfg = AsccConfig::new(2, 3, 0.1);
        cfg.kernel_size = [5, 5, 5];
        assert_eq!(cfg.validate().unwrap_err().field, "kernel_size");
        cfg.kernel_size = [6, 6, 6];
        cfg.sym_axis = 3;
        assert_eq!(cfg.validate().unwrap_err().field, "sym_axis");
    }
}
