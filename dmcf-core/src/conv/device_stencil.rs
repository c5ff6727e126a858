//! A [`Stencil`] made ready for one device and float dtype: the mode that runs its convolutions
//! ([`IndexMode`]), and for the generic path the tap tensors, the per-cell sums and the chunking
//! of queries that keeps every buffer below a driver's limit.

use std::cell::OnceCell;
use std::sync::Arc;

use burn::tensor::{DType, Device, IndexingUpdateOp, Int, Tensor, TensorData};

use super::layout::TapLayout;
use super::stencil::Stencil;

/// How the per-tap gather and scatter-add are executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndexMode {
    /// The fused kernel behind [`crate::conv::fused`]. On the host CPU backends (NdArray, Flex)
    /// [`crate::conv::fused::kernel`]: taps computed edge by edge inside the kernel, one GEMM
    /// per block of queries, no tap arrays and no `[T, C]` intermediate. On wgpu
    /// (`--features wgpu`) CubeCL kernels over the taps uploaded once per stencil. The default
    /// on both.
    Fused,
    /// `select` / `select_assign(Add)` with 1D indices, in plain tensor ops.
    Select,
    /// `gather` / `scatter(Add)` with indices expanded over channels: used on GPU backends,
    /// where `select_assign(Add)` with repeated indices was measured wrong from ~100k rows.
    GatherScatter,
}

impl IndexMode {
    /// The mode for a device: [`IndexMode::Fused`] where the fused kernel runs (the host CPU
    /// backends, and wgpu with `--features wgpu`), [`IndexMode::GatherScatter`] elsewhere.
    pub fn for_device(device: &Device) -> Self {
        if crate::device::has_fused_kernel(device) {
            IndexMode::Fused
        } else {
            IndexMode::GatherScatter
        }
    }
}

/// Elements of the largest intermediate the generic path builds in one piece: the gathered
/// `[T, C]` values with their `[T, C]` `i64` index tensor, and an im2col block `[n·K, C]`.
/// GPU drivers cap a single buffer (Mesa's lavapipe at 128 MiB; wgpu's default storage binding
/// limit is the same), so [`generic_conv_taps`] runs over chunks of queries that stay below this
/// (every buffer ≤ 32 MiB). A query whose own taps exceed it is a chunk by itself.
pub const GENERIC_CHUNK_ELEMENTS: usize = 1 << 23;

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
    /// `[N + 1]` first tap of each query (taps are sorted by query).
    offsets: Vec<usize>,
}

/// Queries `q0..q1` and their taps `t0..t1`: one piece of a chunked generic convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct QueryChunk {
    pub(super) q0: usize,
    pub(super) q1: usize,
    pub(super) t0: usize,
    pub(super) t1: usize,
}

/// Splits the queries into consecutive chunks of at most `max_elements` per chunk, counting
/// `per_tap` elements for each tap and `per_query` for each query (`offsets`: `[N + 1]`
/// first tap of each query). A query over the limit by itself is one chunk.
fn query_chunks(offsets: &[usize], per_tap: usize, per_query: usize, max_elements: usize) -> Vec<QueryChunk> {
    let n = offsets.len() - 1;
    let mut chunks = Vec::new();
    let mut q0 = 0;
    while q0 < n {
        let mut q1 = q0 + 1;
        while q1 < n && (offsets[q1 + 1] - offsets[q0]) * per_tap + (q1 + 1 - q0) * per_query <= max_elements {
            q1 += 1;
        }
        chunks.push(QueryChunk { q0, q1, t0: offsets[q0], t1: offsets[q1] });
        q0 = q1;
    }
    chunks
}

/// A [`Stencil`] made ready for one device and float dtype. What a layer needs is built on first
/// use and kept: the tap tensors and the ASCC's per-cell sums (generic paths only; the fused
/// kernel reads the host stencil directly).
#[derive(Debug)]
pub struct DeviceStencil {
    pub num_queries: usize,
    pub num_sources: usize,
    pub kernel_volume: usize,
    pub index_mode: IndexMode,
    host: Arc<Stencil>,
    tensors: OnceCell<TapTensors>,
    /// `[N, 1]` `1 / importance_sum` (1 where the sum is 0: the output is 0 there anyway),
    /// built on first use (only normalising layers need it).
    inv_importance: OnceCell<Tensor<2>>,
    cell_sums: OnceCell<Tensor<2>>,
    dtype: DType,
    device: Device,
    /// Element bound of one piece of the generic path ([`GENERIC_CHUNK_ELEMENTS`]).
    pub(super) chunk_elements: usize,
}

/// A `[len]` Int tensor of `v` (row indices for `select`/`gather`).
pub(crate) fn int_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i64> = v.iter().map(|&x| x as i64).collect();
    Tensor::from_data(TensorData::new(data, [v.len()]), device)
}

fn float_tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device, dtype: DType) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (device, dtype))
}

impl DeviceStencil {
    /// Prepares `stencil` for `device` with float tensors of `dtype` (F32, or F64 for checks).
    /// Pass an `Arc<Stencil>` to share one stencil (and whatever it built) between devices.
    pub fn new(stencil: impl Into<Arc<Stencil>>, device: &Device, dtype: DType) -> Self {
        let stencil: Arc<Stencil> = stencil.into();
        DeviceStencil {
            num_queries: stencil.num_queries,
            num_sources: stencil.num_sources,
            kernel_volume: stencil.kernel_volume,
            index_mode: IndexMode::for_device(device),
            tensors: OnceCell::new(),
            inv_importance: OnceCell::new(),
            cell_sums: OnceCell::new(),
            dtype,
            device: device.clone(),
            host: stencil,
            chunk_elements: GENERIC_CHUNK_ELEMENTS,
        }
    }

    /// Overrides the element bound of one piece of the generic path (tests use small bounds
    /// to check that the chunked result equals the whole one).
    pub fn with_chunk_elements(mut self, elements: usize) -> Self {
        self.chunk_elements = elements.max(1);
        self
    }

    /// Overrides the index mode (to compare the paths on one backend).
    ///
    /// # Panics
    /// If `Fused` is asked for on a device without the fused kernel.
    pub fn with_index_mode(mut self, mode: IndexMode) -> Self {
        assert!(
            mode != IndexMode::Fused || crate::device::has_fused_kernel(&self.device),
            "the fused tap kernel runs on the host CPU backends (NdArray, Flex) and on wgpu only"
        );
        self.index_mode = mode;
        self
    }

    /// Number of edges E.
    pub fn num_edges(&self) -> usize {
        self.host.num_edges()
    }

    /// The host stencil.
    pub fn host(&self) -> &Arc<Stencil> {
        &self.host
    }

    /// The device the layer runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// `[N, 1]` reciprocal of the per-query window sum.
    pub fn inv_importance(&self) -> Tensor<2> {
        self.inv_importance
            .get_or_init(|| {
                let inv: Vec<f32> =
                    self.host.importance_sum().iter().map(|&s| if s != 0.0 { 1.0 / s } else { 1.0 }).collect();
                float_tensor(inv, [self.num_queries, 1], &self.device, self.dtype)
            })
            .clone()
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
            // The GPU kernels read the taps in their three orders, uploaded once.
            IndexMode::Fused if !crate::device::is_host_cpu(&self.device) => {
                #[cfg(feature = "wgpu")]
                crate::conv::fused::upload_taps(&self.host, &self.device, self.dtype);
            }
            IndexMode::Fused => {
                if self.device.is_autodiff()
                    && super::layout::fused_layout(self.host.num_sources, self.host.kernel_volume, cin, cout)
                        == TapLayout::Transposed
                {
                    // Its gradients gather per source row.
                    self.host.reverse();
                }
            }
            _ => {
                self.tensors();
            }
        }
    }

    fn tensors(&self) -> &TapTensors {
        self.tensors.get_or_init(|| {
            let taps = self.host.tap_list();
            let mut offsets = vec![0usize; self.num_queries + 1];
            for &q in &taps.query {
                offsets[q as usize + 1] += 1;
            }
            for i in 0..self.num_queries {
                offsets[i + 1] += offsets[i];
            }
            TapTensors {
                query: int_tensor(&taps.query, &self.device),
                source: int_tensor(&taps.source, &self.device),
                cell: int_tensor(&taps.cell, &self.device),
                weight: float_tensor(taps.weight.clone(), [taps.weight.len(), 1], &self.device, self.dtype),
                offsets,
            }
        })
    }

    /// The query chunks of a generic convolution whose taps move `channels` channels, with
    /// `per_query` further elements per query (an im2col block's `K·C`).
    pub(super) fn chunks(&self, channels: usize, per_query: usize) -> Vec<QueryChunk> {
        query_chunks(&self.tensors().offsets, 2 * channels, per_query, self.chunk_elements)
    }

    /// Applies the taps of the queries in `c` in `layout` to `src` with tensor ops: im2col
    /// `[M, C] → [n·K, C]`, transposed `[M·K, C] → [n, C]` (n = the chunk's queries).
    pub(super) fn accumulate(&self, src: Tensor<2>, layout: TapLayout, c: QueryChunk) -> Tensor<2> {
        let t = self.tensors();
        let k = self.kernel_volume as i64;
        let taps = c.t0..c.t1;
        let source = t.source.clone().slice([taps.clone()]);
        let query = t.query.clone().slice([taps.clone()]).sub_scalar(c.q0 as i64);
        let cell = t.cell.clone().slice([taps.clone()]);
        let weight = t.weight.clone().slice([taps]);
        let (src_idx, dst_idx, rows) = match layout {
            TapLayout::Im2col => (source, query.mul_scalar(k) + cell, (c.q1 - c.q0) * self.kernel_volume),
            TapLayout::Transposed => (source.mul_scalar(k) + cell, query, c.q1 - c.q0),
        };
        let channels = src.dims()[1];
        let zeros = Tensor::<2>::zeros([rows, channels], (&src.device(), src.dtype()));
        match self.index_mode {
            IndexMode::GatherScatter => {
                let n = c.t1 - c.t0;
                let expand = |idx: Tensor<1, Int>| idx.reshape([n, 1]).repeat_dim(1, channels);
                let vals = src.gather(0, expand(src_idx)) * weight;
                zeros.scatter(0, expand(dst_idx), vals, IndexingUpdateOp::Add)
            }
            _ => {
                let vals = src.select(0, src_idx) * weight;
                zeros.select_assign(0, dst_idx, vals, IndexingUpdateOp::Add)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_chunks_cover_every_query_once_within_the_bound() {
        // Taps per query: 3, 0, 5, 1, 9, 2.
        let offsets = [0, 3, 3, 8, 9, 18, 20];
        for (per_tap, per_query, max) in [(1, 0, 6), (2, 1, 11), (1, 0, 1000), (1, 4, 4)] {
            let chunks = query_chunks(&offsets, per_tap, per_query, max);
            assert_eq!(chunks.first().unwrap().q0, 0);
            assert_eq!(chunks.last().unwrap().q1, 6);
            for w in chunks.windows(2) {
                assert_eq!(w[0].q1, w[1].q0);
            }
            for c in &chunks {
                assert!(c.q1 > c.q0);
                assert_eq!((c.t0, c.t1), (offsets[c.q0], offsets[c.q1]));
                let size = (c.t1 - c.t0) * per_tap + (c.q1 - c.q0) * per_query;
                assert!(size <= max || c.q1 == c.q0 + 1, "{c:?}: {size} > {max}");
            }
        }
        assert_eq!(query_chunks(&offsets, 1, 0, 1000).len(), 1);
        // [3, 0] [5, 1] [9] [2]: the 9-tap query over the bound is a chunk by itself.
        assert_eq!(query_chunks(&offsets, 1, 0, 6).len(), 4);
    }
}
