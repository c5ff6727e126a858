//! The neighbour lists and stencils of one network step, built once per (point set, point set,
//! radius) and (list, filter) and shared by every layer that uses them (method.md §2).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use burn::tensor::{DType, Device};

use crate::ascc::AsccConfig;
use crate::cconv::CConvConfig;
use crate::filter::{FilterGeometry, Window};
use crate::neighbors::{check_inputs, flat_axes, FinderKind, NeighborError, NeighborList, NeighborSearch, Point};
use crate::stencil::Chunks;
use crate::stencil::{DeviceStencil, Stencil};

/// Key of a neighbour list: data set, query set, radius bits, ignore_query_point.
type ListKey = (usize, usize, u32, bool);

/// Time spent building the step's graph.
#[derive(Debug, Clone, Copy, Default)]
pub struct GraphTimings {
    pub search: Duration,
    pub stencils: Duration,
}

/// The point sets of a step (`[N_k, 3]`, metres) and the lists and stencils built on them.
pub struct StepGraph {
    sets: Vec<Arc<Vec<Point>>>,
    device: Device,
    lists: HashMap<ListKey, Arc<NeighborList>>,
    stencils: HashMap<String, Arc<DeviceStencil>>,
    pub timings: GraphTimings,
    /// Search without the axes all points agree on (see [`crate::neighbors::fixed_radius_search_in`]).
    pub reduce_flat_axes: bool,
    /// With `Some(rows)`, a stencil over more than `rows` queries is chunked: its edges are
    /// searched `rows` queries at a time inside each layer and dropped after use, so peak
    /// memory holds one chunk's edges instead of the scene's (inference only; the search then
    /// counts as layer time, once per layer instead of once per step).
    pub chunk_rows: Option<usize>,
    /// Candidate finder of the searches (identical lists; see [`FinderKind`]).
    pub finder: FinderKind,
    searches: HashMap<(usize, usize), Arc<NeighborSearch>>,
}

impl StepGraph {
    pub fn new(device: &Device) -> Self {
        StepGraph {
            sets: Vec::new(),
            device: device.clone(),
            lists: HashMap::new(),
            stencils: HashMap::new(),
            timings: GraphTimings::default(),
            reduce_flat_axes: true,
            chunk_rows: None,
            finder: FinderKind::Auto,
            searches: HashMap::new(),
        }
    }

    /// Adds a point set; returns its id.
    pub fn add_set(&mut self, points: Vec<Point>) -> usize {
        self.sets.push(Arc::new(points));
        self.sets.len() - 1
    }

    /// The points of set `id`.
    pub fn set(&self, id: usize) -> &[Point] {
        &self.sets[id]
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Number of distinct neighbour lists built so far.
    pub fn num_lists(&self) -> usize {
        self.lists.len()
    }

    /// Neighbours in set `data` of every point of set `queries` within `radius`.
    pub fn neighbors(
        &mut self,
        data: usize,
        queries: usize,
        radius: f32,
        ignore_query_point: bool,
    ) -> Result<Arc<NeighborList>, NeighborError> {
        let key = (data, queries, radius.to_bits(), ignore_query_point);
        if let Some(nl) = self.lists.get(&key) {
            return Ok(nl.clone());
        }
        let search = self.search(data, queries, radius)?;
        let t0 = Instant::now();
        let nl = Arc::new(search.search(&self.sets[data], &self.sets[queries], radius, ignore_query_point));
        self.timings.search += t0.elapsed();
        self.lists.insert(key, nl.clone());
        Ok(nl)
    }

    /// Chunk size for a stencil over set `queries`, if it is to be chunked.
    fn chunking(&self, queries: usize) -> Option<usize> {
        // A chunk of 0 rows means 1 (a chunk must hold a query).
        self.chunk_rows.map(|rows| rows.max(1)).filter(|&rows| self.sets[queries].len() > rows)
    }

    /// The search structure over set `data` for queries from set `queries` within `radius`
    /// (built once per pair of sets, its grids once per radius; the inputs are checked as by a
    /// whole search).
    fn search(&mut self, data: usize, queries: usize, radius: f32) -> Result<Arc<NeighborSearch>, NeighborError> {
        let (d, q) = (&self.sets[data], &self.sets[queries]);
        check_inputs(d, q, radius)?;
        if let Some(s) = self.searches.get(&(data, queries)) {
            return Ok(s.clone());
        }
        let t0 = Instant::now();
        let flat = if self.reduce_flat_axes { flat_axes(d, q) } else { [false; 3] };
        let s = Arc::new(NeighborSearch::with_finder(d, flat, self.finder)?);
        self.timings.search += t0.elapsed();
        self.searches.insert((data, queries), s.clone());
        Ok(s)
    }

    /// Neighbour count per query of set `queries` in set `data` within `radius` (chunked
    /// without keeping edges when the graph chunks that set).
    pub fn counts(
        &mut self,
        data: usize,
        queries: usize,
        radius: f32,
        ignore_query_point: bool,
    ) -> Result<Vec<usize>, NeighborError> {
        let Some(rows) = self.chunking(queries) else {
            return Ok(self.neighbors(data, queries, radius, ignore_query_point)?.counts());
        };
        let search = self.search(data, queries, radius)?;
        let t0 = Instant::now();
        let (d, q) = (&self.sets[data], &self.sets[queries]);
        let mut counts = Vec::with_capacity(q.len());
        for chunk in q.chunks(rows) {
            counts.extend(search.search(d, chunk, radius, ignore_query_point).counts());
        }
        self.timings.search += t0.elapsed();
        Ok(counts)
    }

    fn stencil_with(
        &mut self,
        key: String,
        (geometry, window, mirrored): (FilterGeometry, Window, bool),
        (data, queries, radius, ignore): (usize, usize, f32, bool),
    ) -> Result<Arc<DeviceStencil>, NeighborError> {
        if let Some(s) = self.stencils.get(&key) {
            return Ok(s.clone());
        }
        let host = match self.chunking(queries) {
            Some(rows) => {
                let search = self.search(data, queries, radius)?;
                let chunks = Chunks {
                    search,
                    data: self.sets[data].clone(),
                    queries: self.sets[queries].clone(),
                    radius,
                    ignore_query_point: ignore,
                    rows,
                };
                Stencil::chunked(chunks, &geometry, window, mirrored)
            }
            None => {
                let nl = self.neighbors(data, queries, radius, ignore)?;
                if mirrored {
                    Stencil::new_mirrored(nl, &geometry, window)
                } else {
                    Stencil::new(nl, &geometry, window)
                }
            }
        };
        let t0 = Instant::now();
        let st = Arc::new(DeviceStencil::new(host, &self.device, DType::F32));
        self.timings.stencils += t0.elapsed();
        self.stencils.insert(key, st.clone());
        Ok(st)
    }

    /// The stencil of a CConv from set `data` to set `queries`.
    pub fn cconv(
        &mut self,
        cfg: &CConvConfig,
        data: usize,
        queries: usize,
    ) -> Result<Arc<DeviceStencil>, NeighborError> {
        let key = format!(
            "c{data}/{queries}/{}/{}/{:?}/{:?}/{:?}/{:?}/{}/{:?}",
            cfg.radius.to_bits(),
            cfg.ignore_query_point,
            cfg.kernel_size,
            cfg.window,
            cfg.coordinate_mapping,
            cfg.interpolation,
            cfg.align_corners,
            cfg.offset.map(f32::to_bits)
        );
        self.stencil_with(key, (cfg.geometry(), cfg.window, false), (data, queries, cfg.radius, cfg.ignore_query_point))
    }

    /// The stencil of an ASCC on set `set` (self excluded).
    pub fn ascc(&mut self, cfg: &AsccConfig, set: usize) -> Result<Arc<DeviceStencil>, NeighborError> {
        let key = format!(
            "a{set}/{}/{:?}/{:?}/{:?}/{:?}/{}",
            cfg.radius.to_bits(),
            cfg.kernel_size,
            cfg.window,
            cfg.coordinate_mapping,
            cfg.interpolation,
            cfg.align_corners
        );
        self.stencil_with(key, (cfg.geometry(), cfg.window, true), (set, set, cfg.radius, true))
    }
}
