//! The layer data path: neighbour CSR → per-edge interpolation taps → accumulate → GEMM.
//!
//! A [`Stencil`] is one neighbour list seen through one filter geometry and window: for every
//! (query `i`, neighbour `j`) edge and every kernel cell `k` the edge touches, a *tap* of weight
//! `window(|d|²/R²) · interp_k(d)`. Taps depend only on geometry (positions carry no gradient),
//! so a stencil is built once per step per (neighbour list, filter geometry, window) and shared
//! by every layer with that geometry. Building one is cheap: it holds the list and the
//! per-query window sums; the taps themselves are
//! - computed on the fly, edge by edge, inside the fused kernel ([`crate::conv::kernel`], the
//!   NdArray path), or
//! - materialised once as a [`TapList`] (four `[T]` arrays) for the generic tensor-op paths.
//!
//! A [`DeviceStencil`] prepares a stencil for one device. The generic convolution
//! ([`generic_conv_taps`], which [`crate::conv::conv_taps`] calls on non-fused modes) is written in plain Burn tensor ops so it runs and
//! differentiates on every backend:
//! - *im2col* (`Cin ≤ Cout`): `A[i·K + k, :] += w · f[j, :]`, then `out = A[N, K·Cin] · W[K·Cin, Cout]`;
//! - *transposed* (`Cin > Cout`): `H = f · W'[Cin, K·Cout]`, then `out[i, :] += w · H[j·K + k, :]`.
//!
//! Both do the same GEMM; the per-tap work and the intermediate scale with `min(Cin, Cout)`.

use std::cell::OnceCell;
use std::sync::{Arc, OnceLock};

use burn::tensor::{DType, Device, IndexingUpdateOp, Int, Tensor, TensorData};
use rayon::prelude::*;

use super::layout::{layout_for, TapLayout};
use crate::filter::{FilterGeometry, TapBatch, Taps, Window, LANES};
use crate::neighbors::{NeighborList, NeighborSearch, Point};

/// One neighbour list under one filter geometry and window (CPU).
#[derive(Debug)]
pub struct Stencil {
    /// Number of query (output) points N.
    pub num_queries: usize,
    /// Number of data (input) points M.
    pub num_sources: usize,
    /// Number of kernel cells K = Kz·Ky·Kx.
    pub kernel_volume: usize,
    /// The edges.
    pub neighbors: Arc<NeighborList>,
    pub geometry: FilterGeometry,
    pub window: Window,
    /// Edges `(i, j)` with `j < i` use the point reflection of the taps of `(j, i)`
    /// (see [`Stencil::new_mirrored`]).
    pub mirrored: bool,
    /// Row of this stencil's first query in the full query set (a chunk's offset; else 0).
    pub query_offset: usize,
    /// Set for a chunked stencil: its edges are searched per chunk of queries and dropped
    /// after use (`neighbors` is then empty).
    chunks: Option<Chunks>,
    importance_sum: OnceLock<Vec<f32>>,
    taps: OnceLock<TapList>,
    reverse: OnceLock<ReverseEdges>,
}

/// Where a chunked stencil's edges come from: a tree over the data set, queried `rows` queries
/// at a time, so that peak memory holds one chunk's edges, not the scene's. Inference only
/// (the gradients need every edge at once).
#[derive(Clone)]
pub struct Chunks {
    pub search: Arc<NeighborSearch>,
    pub data: Arc<Vec<Point>>,
    pub queries: Arc<Vec<Point>>,
    pub radius: f32,
    pub ignore_query_point: bool,
    /// Queries per chunk.
    pub rows: usize,
}

impl std::fmt::Debug for Chunks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Chunks {{ {} queries in chunks of {}, radius {} }}", self.queries.len(), self.rows, self.radius)
    }
}

/// Iterator of [`Stencil::tap_batches`]. A plain struct (not a closure) so that `next`
/// inlines into callers compiled with wider vector instructions.
pub struct TapBatches<'a> {
    stencil: &'a Stencil,
    query: usize,
    next: usize,
    end: usize,
}

impl Iterator for TapBatches<'_> {
    type Item = (usize, usize, TapBatch);

    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.end {
            return None;
        }
        let (e0, n) = (self.next, LANES.min(self.end - self.next));
        self.next += n;
        let mut edge = [e0; LANES];
        for (l, e) in edge.iter_mut().enumerate().take(n) {
            *e = e0 + l;
        }
        Some((e0, n, self.stencil.taps_batch(&[self.query; LANES], &edge, n)))
    }
}

/// Every tap of a stencil as flat arrays (the generic paths' input), grouped by query.
#[derive(Debug, Clone, PartialEq)]
pub struct TapList {
    /// `[T]` query row of each tap (ascending).
    pub query: Vec<u32>,
    /// `[T]` data row of each tap.
    pub source: Vec<u32>,
    /// `[T]` flat kernel cell of each tap.
    pub cell: Vec<u32>,
    /// `[T]` window · interpolation weight.
    pub weight: Vec<f32>,
}

/// The edges grouped by data point (a CSR transpose), for gradients gathered per source row.
#[derive(Debug, Clone, PartialEq)]
pub struct ReverseEdges {
    /// `[M + 1]` start of each data point's run.
    pub offsets: Vec<usize>,
    /// `[E]` query of each edge (ascending within a run).
    pub query: Vec<u32>,
    /// `[E]` edge id in the forward list.
    pub edge: Vec<u32>,
}

impl PartialEq for Stencil {
    fn eq(&self, o: &Self) -> bool {
        (self.num_queries, self.num_sources, self.kernel_volume, self.mirrored)
            == (o.num_queries, o.num_sources, o.kernel_volume, o.mirrored)
            && self.geometry == o.geometry
            && self.window == o.window
            && self.query_offset == o.query_offset
            && match (&self.chunks, &o.chunks) {
                (None, None) => Arc::ptr_eq(&self.neighbors, &o.neighbors) || self.neighbors == o.neighbors,
                (Some(a), Some(b)) => Arc::ptr_eq(&a.queries, &b.queries) && Arc::ptr_eq(&a.data, &b.data),
                _ => false,
            }
    }
}

/// Lets tests and small callers pass a borrowed list (copied once).
impl From<&NeighborList> for Arc<NeighborList> {
    fn from(nl: &NeighborList) -> Self {
        Arc::new(nl.clone())
    }
}

impl Stencil {
    /// The stencil of every edge of `neighbors` under `geometry`, weighted by
    /// `window(|d|² / R²)` with R the search radius.
    pub fn new(neighbors: impl Into<Arc<NeighborList>>, geometry: &FilterGeometry, window: Window) -> Self {
        Self::build(neighbors.into(), geometry, window, false)
    }

    /// Like [`Stencil::new`] for a point set with itself, with the taps of every edge `(i, j)`,
    /// `j < i`, set to the point reflection of the taps of `(j, i)`: cell `k` ↦ `K − 1 − k`,
    /// same weight. For an odd mapping and linear interpolation this is what exact arithmetic
    /// gives anyway; doing it explicitly makes an antisymmetric kernel see `G(d_ji) = −G(d_ij)`
    /// bit for bit, so the ASCC's momentum error is summation round-off only.
    pub fn new_mirrored(neighbors: impl Into<Arc<NeighborList>>, geometry: &FilterGeometry, window: Window) -> Self {
        let neighbors = neighbors.into();
        assert_eq!(neighbors.num_data, neighbors.num_queries(), "a mirrored stencil needs one point set");
        Self::build(neighbors, geometry, window, true)
    }

    fn build(neighbors: Arc<NeighborList>, geometry: &FilterGeometry, window: Window, mirrored: bool) -> Self {
        Stencil {
            num_queries: neighbors.num_queries(),
            num_sources: neighbors.num_data,
            kernel_volume: geometry.volume(),
            neighbors,
            geometry: *geometry,
            window,
            mirrored,
            query_offset: 0,
            chunks: None,
            importance_sum: OnceLock::new(),
            taps: OnceLock::new(),
            reverse: OnceLock::new(),
        }
    }

    /// A chunked stencil (see [`Chunks`]); `mirrored` as in [`Stencil::new_mirrored`].
    pub fn chunked(chunks: Chunks, geometry: &FilterGeometry, window: Window, mirrored: bool) -> Self {
        assert!(chunks.rows > 0, "chunks need at least one query each");
        assert!(!mirrored || Arc::ptr_eq(&chunks.data, &chunks.queries), "a mirrored stencil needs one point set");
        let empty = NeighborList {
            radius: chunks.radius,
            ignore_query_point: chunks.ignore_query_point,
            num_data: chunks.data.len(),
            offsets: vec![0],
            indices: vec![],
            rel: vec![],
            dist2: vec![],
        };
        let mut s = Self::build(Arc::new(empty), geometry, window, mirrored);
        s.num_queries = chunks.queries.len();
        s.chunks = Some(chunks);
        s
    }

    /// Whether the edges are searched chunk by chunk.
    pub fn is_chunked(&self) -> bool {
        self.chunks.is_some()
    }

    /// Calls `f` with stencils that together cover every query: `self`, or for a chunked
    /// stencil one stencil per chunk (its `query_offset` saying where its rows go), each
    /// dropped before the next chunk is searched.
    pub fn for_each_part(&self, mut f: impl FnMut(&Stencil)) {
        let Some(c) = &self.chunks else {
            return f(self);
        };
        for start in (0..c.queries.len()).step_by(c.rows) {
            let end = (start + c.rows).min(c.queries.len());
            let nl = c.search.search(&c.data, &c.queries[start..end], c.radius, c.ignore_query_point);
            let mut part = Self::build(Arc::new(nl), &self.geometry, self.window, self.mirrored);
            part.query_offset = start;
            f(&part);
        }
    }

    /// Number of edges E held (0 for a chunked stencil, whose edges exist one chunk at a time).
    pub fn num_edges(&self) -> usize {
        self.neighbors.num_edges()
    }

    /// Whether any query can have a neighbour.
    pub fn has_edges(&self) -> bool {
        match &self.chunks {
            None => self.neighbors.num_edges() > 0,
            Some(c) => !c.data.is_empty() && !c.queries.is_empty(),
        }
    }

    /// `[N]` sum of the window over each query's neighbours (the `normalize` divisor), built
    /// on first use.
    pub fn importance_sum(&self) -> &[f32] {
        self.importance_sum.get_or_init(|| {
            let mut out = Vec::with_capacity(self.num_queries);
            self.for_each_part(|p| {
                let nl = &*p.neighbors;
                let r2 = nl.radius * nl.radius;
                let part: Vec<f32> = (0..nl.num_queries())
                    .into_par_iter()
                    .with_min_len(256)
                    .map(|i| nl.range(i).map(|e| self.window.eval(nl.dist2[e] / r2)).sum())
                    .collect();
                out.extend(part);
            });
            out
        })
    }

    fn assert_whole(&self, what: &str) {
        assert!(self.chunks.is_none(), "{what} needs every edge at once: not available on a chunked stencil");
    }

    /// The taps of edge `e` of query `i`, weights times the window.
    #[inline(always)]
    pub fn edge_taps(&self, i: usize, e: usize) -> Taps {
        let nl = &*self.neighbors;
        let r = nl.radius;
        let importance = self.window.eval(nl.dist2[e] / (r * r));
        let d = nl.rel[e];
        if self.mirrored && (nl.indices[e] as usize) < self.query_offset + i {
            let mut t = self.geometry.taps([-d[0], -d[1], -d[2]], importance);
            let last = self.kernel_volume as u32 - 1;
            for c in &mut t.cell[..t.len] {
                *c = last - *c;
            }
            t
        } else {
            self.geometry.taps(d, importance)
        }
    }

    /// The taps of up to [`LANES`] edges `(query[l], edge[l])`, `l < n`, at once (lane-parallel;
    /// each lane equal to [`Stencil::edge_taps`] bit for bit, zero weights kept).
    #[inline(always)]
    pub fn taps_batch(&self, query: &[usize; LANES], edge: &[usize; LANES], n: usize) -> TapBatch {
        let nl = &*self.neighbors;
        let r = nl.radius;
        let mut d = [[0.0f32; 3]; LANES];
        let mut scale = [0.0f32; LANES];
        let mut mirror = [false; LANES];
        for l in 0..n {
            let e = edge[l];
            scale[l] = self.window.eval(nl.dist2[e] / (r * r));
            mirror[l] = self.mirrored && (nl.indices[e] as usize) < self.query_offset + query[l];
            let v = nl.rel[e];
            d[l] = if mirror[l] { [-v[0], -v[1], -v[2]] } else { v };
        }
        let mut b = self.geometry.taps_batch(&d, &scale);
        if self.mirrored {
            let last = self.kernel_volume as u32 - 1;
            for t in 0..b.corners {
                for l in 0..LANES {
                    if mirror[l] {
                        b.cell[t][l] = last - b.cell[t][l];
                    }
                }
            }
        }
        b
    }

    /// Query `i`'s edges in batches of [`LANES`]: `(first edge, lanes used, taps)`, in edge
    /// order (the same taps as [`Stencil::edge_taps`], zero weights kept).
    #[inline(always)]
    pub fn tap_batches(&self, i: usize) -> TapBatches<'_> {
        let range = self.neighbors.range(i);
        TapBatches { stencil: self, query: i, next: range.start, end: range.end }
    }

    /// Calls `f(e, cell, w)` for every tap of query `i`'s edges `e`, weight `w ≠ 0`, edges in
    /// order, taps of one edge in corner order.
    #[inline(always)]
    pub fn for_each_tap(&self, i: usize, mut f: impl FnMut(usize, u32, f32)) {
        for (e0, n, b) in self.tap_batches(i) {
            for l in 0..n {
                for t in 0..b.corners {
                    let w = b.weight[t][l];
                    if w != 0.0 {
                        f(e0 + l, b.cell[t][l], w);
                    }
                }
            }
        }
    }

    /// Calls `f(i, cell, w)` for every tap of the edges `(i, j)` ending at data point `j`
    /// (over [`Stencil::reverse`]), in the reversed list's order.
    #[inline(always)]
    pub fn for_each_tap_into(&self, j: usize, mut f: impl FnMut(usize, u32, f32)) {
        let rev = self.reverse();
        let (start, end) = (rev.offsets[j], rev.offsets[j + 1]);
        let mut r0 = start;
        while r0 < end {
            let n = LANES.min(end - r0);
            let (mut query, mut edge) = ([rev.query[r0] as usize; LANES], [rev.edge[r0] as usize; LANES]);
            for l in 1..n {
                query[l] = rev.query[r0 + l] as usize;
                edge[l] = rev.edge[r0 + l] as usize;
            }
            let b = self.taps_batch(&query, &edge, n);
            for l in 0..n {
                for t in 0..b.corners {
                    let w = b.weight[t][l];
                    if w != 0.0 {
                        f(query[l], b.cell[t][l], w);
                    }
                }
            }
            r0 += n;
        }
    }

    /// Every tap as flat arrays, built on first use (the generic paths need them; the fused
    /// kernel does not).
    pub fn tap_list(&self) -> &TapList {
        self.assert_whole("the tap list");
        self.taps.get_or_init(|| {
            const BLOCK: usize = 512;
            let n = self.num_queries;
            let blocks: Vec<TapList> = (0..n.div_ceil(BLOCK))
                .into_par_iter()
                .map(|b| {
                    let mut out = TapList { query: vec![], source: vec![], cell: vec![], weight: vec![] };
                    for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
                        for e in self.neighbors.range(i) {
                            for (cell, w) in self.edge_taps(i, e).iter() {
                                out.query.push(i as u32);
                                out.source.push(self.neighbors.indices[e]);
                                out.cell.push(cell);
                                out.weight.push(w);
                            }
                        }
                    }
                    out
                })
                .collect();
            let mut all = TapList { query: vec![], source: vec![], cell: vec![], weight: vec![] };
            for b in blocks {
                all.query.extend(b.query);
                all.source.extend(b.source);
                all.cell.extend(b.cell);
                all.weight.extend(b.weight);
            }
            all
        })
    }

    /// The edges grouped by data point, built on first use (a counting sort; gradients of the
    /// fused kernel's transposed layout need it).
    pub fn reverse(&self) -> &ReverseEdges {
        self.assert_whole("the reversed edge list");
        self.reverse.get_or_init(|| {
            let nl = &*self.neighbors;
            let m = self.num_sources;
            let mut offsets = vec![0usize; m + 1];
            for &j in &nl.indices {
                offsets[j as usize + 1] += 1;
            }
            for j in 0..m {
                offsets[j + 1] += offsets[j];
            }
            let mut next = offsets.clone();
            let (mut query, mut edge) = (vec![0u32; nl.num_edges()], vec![0u32; nl.num_edges()]);
            for i in 0..self.num_queries {
                for e in nl.range(i) {
                    let j = nl.indices[e] as usize;
                    query[next[j]] = i as u32;
                    edge[next[j]] = e as u32;
                    next[j] += 1;
                }
            }
            ReverseEdges { offsets, query, edge }
        })
    }

    /// `[N, K]` row-major: per query, the sum of its taps' weights in each kernel cell
    /// (`Σ_j a_ij · interp(d_ij)`, the geometry of the ASCC centre term on the generic path).
    pub fn cell_sums(&self) -> Vec<f32> {
        self.assert_whole("the generic ASCC path");
        let k = self.kernel_volume;
        let mut out = vec![0.0f32; self.num_queries * k];
        out.par_chunks_mut(k.max(1)).enumerate().with_min_len(64).for_each(|(i, row)| {
            for e in self.neighbors.range(i) {
                for (cell, w) in self.edge_taps(i, e).iter() {
                    row[cell as usize] += w;
                }
            }
        });
        out
    }
}

/// How the per-tap gather and scatter-add are executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndexMode {
    /// The fused host kernel ([`crate::conv::kernel`] behind [`crate::conv::fused`]): taps computed
    /// edge by edge inside the kernel, one GEMM per block of queries, no tap arrays and no
    /// `[T, C]` intermediate. Host CPU backends only (NdArray, Flex); the default there.
    Fused,
    /// `select` / `select_assign(Add)` with 1D indices, in plain tensor ops.
    Select,
    /// `gather` / `scatter(Add)` with indices expanded over channels: used on GPU backends,
    /// where `select_assign(Add)` with repeated indices was measured wrong from ~100k rows.
    GatherScatter,
}

impl IndexMode {
    /// The mode for a device: [`IndexMode::Fused`] on the host CPU backends (NdArray, Flex),
    /// [`IndexMode::GatherScatter`] elsewhere.
    pub fn for_device(device: &Device) -> Self {
        if crate::device::is_host_cpu(device) {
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
struct QueryChunk {
    q0: usize,
    q1: usize,
    t0: usize,
    t1: usize,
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
    chunk_elements: usize,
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
            mode != IndexMode::Fused || crate::device::is_host_cpu(&self.device),
            "the fused tap kernel runs on the host CPU backends (NdArray, Flex) only"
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
    fn chunks(&self, channels: usize, per_query: usize) -> Vec<QueryChunk> {
        query_chunks(&self.tensors().offsets, 2 * channels, per_query, self.chunk_elements)
    }

    /// Applies the taps of the queries in `c` in `layout` to `src` with tensor ops: im2col
    /// `[M, C] → [n·K, C]`, transposed `[M·K, C] → [n, C]` (n = the chunk's queries).
    fn accumulate(&self, src: Tensor<2>, layout: TapLayout, c: QueryChunk) -> Tensor<2> {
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

/// The generic (tensor-op) path of [`crate::conv::conv_taps`], which checks the shapes and
/// dispatches: `out_i = Σ_{taps (i, j, k, w)} w · W[k]ᵀ f_j` with `features` `[M, Cin]`, `kernel`
/// `[K, Cin, Cout]`, returning `[N, Cout]`. Runs in chunks of queries that keep every buffer
/// below the stencil's chunk size.
pub fn generic_conv_taps(features: Tensor<2>, kernel: Tensor<3>, stencil: &DeviceStencil) -> Tensor<2> {
    let [m, cin] = features.dims();
    let [kv, _, cout] = kernel.dims();
    // The transposed layout's H covers every data point at once; where it would be larger
    // than a chunk, im2col (chunked over queries) keeps every buffer bounded.
    let transposed = layout_for(cin, cout) == TapLayout::Transposed && m * kv * cout <= stencil.chunk_elements;
    let pieces: Vec<Tensor<2>> = if !transposed {
        // im2col: A[i·K + k, :] += w · f[j, :], then one GEMM per chunk of queries.
        let w = kernel.reshape([kv * cin, cout]);
        stencil
            .chunks(cin, kv * cin)
            .into_iter()
            .map(|c| {
                let a = stencil.accumulate(features.clone(), TapLayout::Im2col, c);
                a.reshape([c.q1 - c.q0, kv * cin]).matmul(w.clone())
            })
            .collect()
    } else {
        // transposed: H[j·K + k, :] = W[k]ᵀ f_j, then out[i, :] += w · H[j·K + k, :]
        let w_t = kernel.swap_dims(0, 1).reshape([cin, kv * cout]);
        let h = features.matmul(w_t).reshape([m * kv, cout]);
        stencil.chunks(cout, 0).into_iter().map(|c| stencil.accumulate(h.clone(), TapLayout::Transposed, c)).collect()
    };
    if pieces.len() == 1 {
        pieces.into_iter().next().expect("one piece")
    } else {
        Tensor::cat(pieces, 0)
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
        let t = s.tap_list();
        let mut v: Vec<_> = (0..t.weight.len())
            .filter(|&k| t.query[k] == i && t.source[k] == j)
            .map(|k| (t.cell[k], t.weight[k].to_bits()))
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

    /// The generic path split into many query chunks (both layouts, and the transposed
    /// layout's fallback to im2col) gives the whole result: outputs and both gradients to
    /// 1e-12 in f64, in 1D, 2D and 3D.
    #[test]
    fn chunked_generic_path_equals_the_whole() {
        #[allow(deprecated)]
        let dev = Device::ndarray().autodiff();
        let mut r = rng(21);
        for dims in 1..=3 {
            let kernel_size = match dims {
                1 => [1, 8, 1],
                2 => [1, 8, 8],
                _ => [4, 4, 4],
            };
            let kv: usize = kernel_size.iter().product();
            let radius = 0.1;
            let (m, n) = (150, 90);
            let side = side_for(m, dims, radius, 20.0);
            let data = uniform(&mut r, m, dims, side);
            let queries = uniform(&mut r, n, dims, side);
            let nl = fixed_radius_search(&data, &queries, radius, false).unwrap();
            let geom = FilterGeometry { kernel_size, extent: 2.0 * radius, ..geometry() };
            let host = Arc::new(Stencil::new(nl, &geom, Window::Poly6));
            let taps = host.tap_list().weight.len();
            for (cin, cout) in [(3, 5), (5, 3)] {
                let feats = crate::testing::normal_tensor(&mut r, vec![m, cin], &dev, DType::F64);
                let kernel = crate::testing::normal_tensor(&mut r, vec![kv * cin, cout], &dev, DType::F64);
                let run = |elements: usize| {
                    let st = DeviceStencil::new(host.clone(), &dev, DType::F64)
                        .with_index_mode(IndexMode::GatherScatter)
                        .with_chunk_elements(elements);
                    let f = feats.clone().require_grad();
                    let k = kernel.clone().require_grad();
                    let out = generic_conv_taps(f.clone(), k.clone().reshape([kv, cin, cout]), &st);
                    let g = (out.clone() * out.clone()).sum().backward();
                    let transposed = layout_for(cin, cout) == TapLayout::Transposed && m * kv * cout <= elements;
                    let pieces = if transposed { st.chunks(cout, 0).len() } else { st.chunks(cin, kv * cin).len() };
                    let v = |t: Tensor<2>| crate::testing::values(t.inner());
                    (pieces, [v(out), v(f.grad(&g).unwrap()), v(k.grad(&g).unwrap())])
                };
                let (one, whole) = run(usize::MAX);
                assert_eq!(one, 1);
                // Small enough for many chunks; in between, the transposed layout keeps its H
                // (m·K·cout elements) while its taps are chunked.
                for elements in [64, m * kv * cout, taps] {
                    let (pieces, got) = run(elements);
                    assert!(pieces > 1, "dims {dims} {cin}->{cout}: {pieces} piece(s) at {elements}");
                    for (name, a, b) in
                        [("output", &got[0], &whole[0]), ("∂f", &got[1], &whole[1]), ("∂W", &got[2], &whole[2])]
                    {
                        let e = crate::testing::normwise(a, b);
                        assert!(e < 1e-12, "dims {dims} {cin}->{cout} at {elements}: {name} differs by {e:e}");
                    }
                }
            }
        }
    }
}
