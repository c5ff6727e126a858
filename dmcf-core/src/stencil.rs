//! The layer data path: neighbour CSR → per-edge interpolation taps → accumulate → GEMM.
//!
//! A [`Stencil`] is the CPU-side list of *taps*: for every (query `i`, neighbour `j`) edge and
//! every kernel cell `k` the edge touches, the weight `window(|d|²/R²) · interp_k(d)`. It
//! depends only on geometry (positions carry no gradient), so it is built once per step per
//! (neighbour list, filter geometry, window) and shared by every layer with that geometry.
//! A [`DeviceStencil`] holds the same taps as Burn tensors on one device.
//!
//! The convolution itself ([`conv_taps`]) is written in plain Burn tensor ops so it runs and
//! differentiates on every backend:
//! - *im2col* (`Cin ≤ Cout`): `A[i·K + k, :] += w · f[j, :]`, then `out = A[N, K·Cin] · W[K·Cin, Cout]`;
//! - *transposed* (`Cin > Cout`): `H = f · W'[Cin, K·Cout]`, then `out[i, :] += w · H[j·K + k, :]`.
//!
//! Both do the same GEMM; the per-tap work and the intermediate scale with `min(Cin, Cout)`.

use std::cell::OnceCell;
use std::sync::{Arc, OnceLock};

use burn::tensor::{DType, Device, IndexingUpdateOp, Int, Tensor, TensorData};
use rayon::prelude::*;

use crate::filter::{FilterGeometry, Window};
use crate::neighbors::NeighborList;
use crate::taps::{TapLayout, TapOperator};

/// Interpolation taps of one neighbour list under one filter geometry (CPU).
#[derive(Debug, Clone)]
pub struct Stencil {
    /// Number of query (output) points N.
    pub num_queries: usize,
    /// Number of data (input) points M.
    pub num_sources: usize,
    /// Number of kernel cells K = Kz·Ky·Kx.
    pub kernel_volume: usize,
    /// `[T]` query row of each tap (taps are grouped by query, ascending).
    pub query: Vec<u32>,
    /// `[T]` data row of each tap.
    pub source: Vec<u32>,
    /// `[T]` flat kernel cell of each tap.
    pub cell: Vec<u32>,
    /// `[T]` window · interpolation weight.
    pub weight: Vec<f32>,
    /// `[N]` sum of the window over each query's neighbours (the `normalize` divisor).
    pub importance_sum: Vec<f32>,
    /// The fused operators of the two layouts, built on first use.
    operators: [OnceLock<Arc<TapOperator>>; 2],
}

impl PartialEq for Stencil {
    fn eq(&self, o: &Self) -> bool {
        (self.num_queries, self.num_sources, self.kernel_volume) == (o.num_queries, o.num_sources, o.kernel_volume)
            && self.query == o.query
            && self.source == o.source
            && self.cell == o.cell
            && self.weight == o.weight
            && self.importance_sum == o.importance_sum
    }
}

impl Stencil {
    /// Taps of every edge of `neighbors` under `geometry`, weighted by `window(|d|² / R²)` with R
    /// the search radius. Parallel over queries.
    pub fn new(neighbors: &NeighborList, geometry: &FilterGeometry, window: Window) -> Self {
        Self::build(neighbors, geometry, window, false)
    }

    /// Like [`Stencil::new`] for a point set with itself, with the taps of every edge `(i, j)`,
    /// `j < i`, set to the point reflection of the taps of `(j, i)`: cell `k` ↦ `K − 1 − k`,
    /// same weight. For an odd mapping and linear interpolation this is what exact arithmetic
    /// gives anyway; doing it explicitly makes an antisymmetric kernel see `G(d_ji) = −G(d_ij)`
    /// bit for bit, so the ASCC's momentum error is summation round-off only.
    pub fn new_mirrored(neighbors: &NeighborList, geometry: &FilterGeometry, window: Window) -> Self {
        assert_eq!(neighbors.num_data, neighbors.num_queries(), "a mirrored stencil needs one point set");
        Self::build(neighbors, geometry, window, true)
    }

    fn build(neighbors: &NeighborList, geometry: &FilterGeometry, window: Window, mirrored: bool) -> Self {
        let r2 = neighbors.radius * neighbors.radius;
        let last_cell = geometry.volume() as u32 - 1;
        let n = neighbors.num_queries();
        const BLOCK: usize = 512;
        let blocks: Vec<_> = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let mut out = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
                for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
                    let mut sum = 0.0f32;
                    for e in neighbors.range(i) {
                        let importance = window.eval(neighbors.dist2[e] / r2);
                        sum += importance;
                        let j = neighbors.indices[e];
                        let d = neighbors.rel[e];
                        let mirror = mirrored && (j as usize) < i;
                        let taps = if mirror {
                            geometry.taps([-d[0], -d[1], -d[2]], importance)
                        } else {
                            geometry.taps(d, importance)
                        };
                        for (cell, w) in taps.iter() {
                            out.0.push(i as u32);
                            out.1.push(j);
                            out.2.push(if mirror { last_cell - cell } else { cell });
                            out.3.push(w);
                        }
                    }
                    out.4.push(sum);
                }
                out
            })
            .collect();
        let total: usize = blocks.iter().map(|b| b.0.len()).sum();
        let mut s = Stencil {
            num_queries: n,
            num_sources: neighbors.num_data,
            kernel_volume: geometry.volume(),
            query: Vec::with_capacity(total),
            source: Vec::with_capacity(total),
            cell: Vec::with_capacity(total),
            weight: Vec::with_capacity(total),
            importance_sum: Vec::with_capacity(n),
            operators: Default::default(),
        };
        for (q, src, cell, w, imp) in blocks {
            s.query.extend(q);
            s.source.extend(src);
            s.cell.extend(cell);
            s.weight.extend(w);
            s.importance_sum.extend(imp);
        }
        s
    }

    /// Number of taps T.
    pub fn num_taps(&self) -> usize {
        self.weight.len()
    }

    /// The fused host operator of these taps in `layout` (built once, then shared).
    pub fn operator(&self, layout: TapLayout) -> Arc<TapOperator> {
        let slot = match layout {
            TapLayout::Im2col => &self.operators[0],
            TapLayout::Transposed => &self.operators[1],
        };
        slot.get_or_init(|| Arc::new(TapOperator::new(self, layout))).clone()
    }

    /// `[N, K]` row-major: per query, the sum of its taps' weights in each kernel cell
    /// (`Σ_j a_ij · interp(d_ij)`, the geometry of the ASCC centre term).
    pub fn cell_sums(&self) -> Vec<f32> {
        let k = self.kernel_volume;
        let mut out = vec![0.0f32; self.num_queries * k];
        for t in 0..self.num_taps() {
            out[self.query[t] as usize * k + self.cell[t] as usize] += self.weight[t];
        }
        out
    }
}

/// How the per-tap gather and scatter-add are executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndexMode {
    /// The fused host kernel ([`crate::fused`]): one pass over the taps, no `[T, C]`
    /// intermediate. NdArray only; the default there.
    Fused,
    /// `select` / `select_assign(Add)` with 1D indices, in plain tensor ops.
    Select,
    /// `gather` / `scatter(Add)` with indices expanded over channels: used on GPU backends,
    /// where `select_assign(Add)` with repeated indices was measured wrong from ~100k rows.
    GatherScatter,
}

impl IndexMode {
    /// The mode for a device: [`IndexMode::Fused`] on NdArray, [`IndexMode::GatherScatter`]
    /// elsewhere.
    pub fn for_device(device: &Device) -> Self {
        if crate::device::is_ndarray(device) {
            IndexMode::Fused
        } else {
            IndexMode::GatherScatter
        }
    }
}

/// The taps as tensors, for the generic (tensor-op) paths.
#[derive(Debug)]
struct TapTensors {
    /// `[T]` query row of each tap.
    query: Tensor<1, Int>,
    /// `[T]` data row of each tap.
    source: Tensor<1, Int>,
    /// `[T]` kernel cell of each tap.
    cell: Tensor<1, Int>,
    /// `[T, 1]` tap weight.
    weight: Tensor<2>,
}

/// A [`Stencil`] made ready for one device and float dtype. What a layer needs is built on first
/// use and kept: the fused operators (NdArray) or the tap tensors (generic paths), and the ASCC's
/// per-cell sums.
#[derive(Debug)]
pub struct DeviceStencil {
    pub num_queries: usize,
    pub num_sources: usize,
    pub kernel_volume: usize,
    pub index_mode: IndexMode,
    host: Arc<Stencil>,
    tensors: OnceCell<TapTensors>,
    /// `[N, 1]` `1 / importance_sum` (1 where the sum is 0: the output is 0 there anyway).
    inv_importance: Tensor<2>,
    cell_sums: OnceCell<Tensor<2>>,
    dtype: DType,
    device: Device,
}

fn int_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i64> = v.iter().map(|&x| x as i64).collect();
    Tensor::from_data(TensorData::new(data, [v.len()]), device)
}

fn float_tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device, dtype: DType) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (device, dtype))
}

impl DeviceStencil {
    /// Prepares `stencil` for `device` with float tensors of `dtype` (F32, or F64 for checks).
    /// Pass an `Arc<Stencil>` to share the taps (and their fused operators) between devices.
    pub fn new(stencil: impl Into<Arc<Stencil>>, device: &Device, dtype: DType) -> Self {
        let stencil: Arc<Stencil> = stencil.into();
        let inv: Vec<f32> = stencil.importance_sum.iter().map(|&s| if s != 0.0 { 1.0 / s } else { 1.0 }).collect();
        DeviceStencil {
            num_queries: stencil.num_queries,
            num_sources: stencil.num_sources,
            kernel_volume: stencil.kernel_volume,
            index_mode: IndexMode::for_device(device),
            tensors: OnceCell::new(),
            inv_importance: float_tensor(inv, [stencil.num_queries, 1], device, dtype),
            cell_sums: OnceCell::new(),
            dtype,
            device: device.clone(),
            host: stencil,
        }
    }

    /// Overrides the index mode (to compare the paths on one backend).
    ///
    /// # Panics
    /// If `Fused` is asked for on a device without the fused kernel.
    pub fn with_index_mode(mut self, mode: IndexMode) -> Self {
        assert!(
            mode != IndexMode::Fused || crate::device::is_ndarray(&self.device),
            "the fused tap kernel runs on NdArray only"
        );
        self.index_mode = mode;
        self
    }

    /// Number of taps T.
    pub fn num_taps(&self) -> usize {
        self.host.num_taps()
    }

    /// The device the layer runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// `[N, 1]` reciprocal of the per-query window sum.
    pub fn inv_importance(&self) -> Tensor<2> {
        self.inv_importance.clone()
    }

    /// `[N, K]` per-query, per-cell tap weight sums (see [`Stencil::cell_sums`]).
    pub fn cell_sums(&self) -> Tensor<2> {
        self.cell_sums
            .get_or_init(|| {
                float_tensor(self.host.cell_sums(), [self.num_queries, self.kernel_volume], &self.device, self.dtype)
            })
            .clone()
    }

    /// Builds now what a layer with `cin → cout` channels will use (otherwise built on first
    /// use), so that timings of the first forward measure the convolution alone.
    pub fn prepare(&self, cin: usize, cout: usize) {
        match self.index_mode {
            IndexMode::Fused => {
                let op = self.operator(layout_for(cin, cout));
                if self.device.is_autodiff() {
                    // Gradients run through the adjoint.
                    op.groups(true);
                }
            }
            _ => {
                self.tensors();
            }
        }
    }

    fn tensors(&self) -> &TapTensors {
        self.tensors.get_or_init(|| TapTensors {
            query: int_tensor(&self.host.query, &self.device),
            source: int_tensor(&self.host.source, &self.device),
            cell: int_tensor(&self.host.cell, &self.device),
            weight: float_tensor(self.host.weight.clone(), [self.num_taps(), 1], &self.device, self.dtype),
        })
    }

    fn operator(&self, layout: TapLayout) -> Arc<TapOperator> {
        self.host.operator(layout)
    }

    /// Applies the taps in `layout` to `src`: im2col `[M, C] → [N·K, C]`, transposed
    /// `[M·K, C] → [N, C]` (see [`crate::taps`]).
    fn accumulate(&self, src: Tensor<2>, layout: TapLayout) -> Tensor<2> {
        if self.index_mode == IndexMode::Fused {
            return crate::fused::taps_apply(src, self.operator(layout), false);
        }
        let t = self.tensors();
        let k = self.kernel_volume as i64;
        let (src_idx, dst_idx, rows) = match layout {
            TapLayout::Im2col => (
                t.source.clone(),
                t.query.clone().mul_scalar(k) + t.cell.clone(),
                self.num_queries * self.kernel_volume,
            ),
            TapLayout::Transposed => {
                (t.source.clone().mul_scalar(k) + t.cell.clone(), t.query.clone(), self.num_queries)
            }
        };
        let channels = src.dims()[1];
        let zeros = Tensor::<2>::zeros([rows, channels], (&src.device(), src.dtype()));
        match self.index_mode {
            IndexMode::GatherScatter => {
                let n = self.num_taps();
                let expand = |idx: Tensor<1, Int>| idx.reshape([n, 1]).repeat_dim(1, channels);
                let vals = src.gather(0, expand(src_idx)) * t.weight.clone();
                zeros.scatter(0, expand(dst_idx), vals, IndexingUpdateOp::Add)
            }
            _ => {
                let vals = src.select(0, src_idx) * t.weight.clone();
                zeros.select_assign(0, dst_idx, vals, IndexingUpdateOp::Add)
            }
        }
    }
}

/// The cheaper layout for `cin → cout` channels: the per-tap work scales with the channels of
/// the tensor the taps move (`cin` for im2col, `cout` for transposed).
pub fn layout_for(cin: usize, cout: usize) -> TapLayout {
    if cin <= cout {
        TapLayout::Im2col
    } else {
        TapLayout::Transposed
    }
}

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
    let n = stencil.num_queries;
    if stencil.num_taps() == 0 {
        return Tensor::zeros([n, cout], (&features.device(), features.dtype()));
    }
    if layout_for(cin, cout) == TapLayout::Im2col {
        // im2col: A[i·K + k, :] += w · f[j, :], then one GEMM.
        let a = stencil.accumulate(features, TapLayout::Im2col);
        a.reshape([n, kv * cin]).matmul(kernel.reshape([kv * cin, cout]))
    } else {
        // transposed: H[j·K + k, :] = W[k]ᵀ f_j, then out[i, :] += w · H[j·K + k, :]
        let w_t = kernel.swap_dims(0, 1).reshape([cin, kv * cout]);
        let h = features.matmul(w_t).reshape([m * kv, cout]);
        stencil.accumulate(h, TapLayout::Transposed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::{CoordinateMapping, Interpolation};
    use crate::neighbors::fixed_radius_search;
    use crate::testing::{rng, side_for, uniform};

    fn geometry() -> FilterGeometry {
        FilterGeometry {
            kernel_size: [6, 6, 6],
            extent: 0.2,
            mapping: CoordinateMapping::BallToCubeVolumePreserving,
            interpolation: Interpolation::Linear,
            align_corners: true,
            offset: [0.0; 3],
        }
    }

    /// Taps of edge (i, j) as a sorted list of (cell, weight bits).
    fn taps_of(s: &Stencil, i: u32, j: u32) -> Vec<(u32, u32)> {
        let mut v: Vec<_> = (0..s.num_taps())
            .filter(|&t| s.query[t] == i && s.source[t] == j)
            .map(|t| (s.cell[t], s.weight[t].to_bits()))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn mirrored_taps_are_exact_reflections_and_close_to_direct_ones() {
        let mut r = rng(3);
        let pts = uniform(&mut r, 300, 3, side_for(300, 3, 0.1, 20.0));
        let nl = fixed_radius_search(&pts, &pts, 0.1, true).unwrap();
        let direct = Stencil::new(&nl, &geometry(), Window::Peak);
        let mirrored = Stencil::new_mirrored(&nl, &geometry(), Window::Peak);
        let k = geometry().volume() as u32;
        let mut checked = 0;
        for i in 0..pts.len() as u32 {
            for &j in &nl.indices[nl.range(i as usize)] {
                if j < i {
                    let mut reflected: Vec<_> = taps_of(&mirrored, j, i).iter().map(|&(c, w)| (k - 1 - c, w)).collect();
                    reflected.sort();
                    assert_eq!(taps_of(&mirrored, i, j), reflected);
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000);
        // Cell sums of both agree to float round-off.
        let (a, b) = (direct.cell_sums(), mirrored.cell_sums());
        let err = a.iter().zip(&b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(err < 1e-5, "{err}");
    }
}
