//! The layer data path: neighbour CSR → per-edge interpolation taps → accumulate → GEMM.
//!
//! A [`Stencil`] is one neighbour list seen through one filter geometry and window: for every
//! (query `i`, neighbour `j`) edge and every kernel cell `k` the edge touches, a *tap* of weight
//! `window(|d|²/R²) · interp_k(d)`. Taps depend only on geometry (positions carry no gradient),
//! so a stencil is built once per step per (neighbour list, filter geometry, window) and shared
//! by every layer with that geometry. Building one is cheap: it holds the list and the
//! per-query window sums; the taps themselves are
//! - computed on the fly, edge by edge, inside the fused kernel ([`crate::conv::fused::kernel`], the
//!   NdArray path), or
//! - materialised once as a [`TapList`] (four `[T]` arrays) for the generic tensor-op paths.
//!
//! This file is host-only: no tensors. [`super::device_stencil::DeviceStencil`] prepares a
//! stencil for one device, and [`super::generic`] convolves with it in plain tensor ops.

use std::any::Any;
use std::sync::{Arc, Mutex, OnceLock};

use rayon::prelude::*;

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
    /// What a device kernel derived from this stencil (see [`Stencil::device_cache`]).
    device_data: Mutex<Vec<Arc<dyn Any + Send + Sync>>>,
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
            device_data: Mutex::new(Vec::new()),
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
        self.taps.get_or_init(|| self.build_tap_list())
    }

    /// Every tap as flat arrays, built now and not kept (for a device kernel that uploads them).
    pub fn build_tap_list(&self) -> TapList {
        self.assert_whole("the tap list");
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
    }

    /// Data derived from this stencil for one device (a GPU kernel's uploaded taps): the kept
    /// entry of type `T` that `matches` accepts, else `build()`, kept while the stencil lives.
    /// The stencil itself stays device-agnostic: it holds the entries without knowing them.
    pub fn device_cache<T: Any + Send + Sync>(
        &self,
        matches: impl Fn(&T) -> bool,
        build: impl FnOnce() -> T,
    ) -> Arc<T> {
        let mut cache = self.device_data.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(hit) = cache.iter().find_map(|a| a.clone().downcast::<T>().ok().filter(|t| matches(t))) {
            return hit;
        }
        let entry = Arc::new(build());
        cache.push(entry.clone());
        entry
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::fixed_radius_search;
    use crate::testing::{rng, side_for, uniform};

    /// A device entry is built once per key and found again; another key or type builds its own;
    /// the uncached tap list equals the cached one.
    #[test]
    fn device_cache_builds_each_entry_once() {
        let mut r = rng(4);
        let pts = uniform(&mut r, 50, 3, side_for(50, 3, 0.1, 10.0));
        let geom = FilterGeometry { kernel_size: [4, 4, 4], extent: 0.2, ..crate::testing::geometry_6() };
        let st = Stencil::new(fixed_radius_search(&pts, &pts, 0.1, false).unwrap(), &geom, Window::Poly6);
        let builds = std::cell::Cell::new(0);
        let get = |key: u32| {
            st.device_cache(
                |v: &(u32, usize)| v.0 == key,
                || {
                    builds.set(builds.get() + 1);
                    (key, builds.get())
                },
            )
        };
        assert_eq!(*get(1), (1, 1));
        assert_eq!(*get(2), (2, 2));
        assert_eq!(*get(1), (1, 1), "the first entry is found again, not rebuilt");
        assert_eq!(*st.device_cache(|_: &String| true, || "other type".to_string()), "other type");
        assert_eq!(builds.get(), 2);
        assert_eq!(&st.build_tap_list(), st.tap_list());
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
        let direct = Stencil::new(&nl, &crate::testing::geometry_6(), Window::Peak);
        let mirrored = Stencil::new_mirrored(&nl, &crate::testing::geometry_6(), Window::Peak);
        let k = crate::testing::geometry_6().volume() as u32;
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
