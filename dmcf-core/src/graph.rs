//! The neighbour lists and stencils of one network step, built once per (point set, point set,
//! radius) and (list, filter) and shared by every layer that uses them (method.md §2).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use burn::tensor::{DType, Device};

use crate::ascc::AsccConfig;
use crate::cconv::CConvConfig;
use crate::neighbors::{fixed_radius_search_in, NeighborError, NeighborList, Point};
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
    /// Search without the axes all points agree on (see [`fixed_radius_search_in`]).
    pub reduce_flat_axes: bool,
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
        let t0 = Instant::now();
        let nl = Arc::new(fixed_radius_search_in(
            &self.sets[data],
            &self.sets[queries],
            radius,
            ignore_query_point,
            self.reduce_flat_axes,
        )?);
        self.timings.search += t0.elapsed();
        self.lists.insert(key, nl.clone());
        Ok(nl)
    }

    fn stencil_with(
        &mut self,
        key: String,
        build: impl FnOnce(Arc<NeighborList>) -> Stencil,
        list: (usize, usize, f32, bool),
    ) -> Result<Arc<DeviceStencil>, NeighborError> {
        if let Some(s) = self.stencils.get(&key) {
            return Ok(s.clone());
        }
        let nl = self.neighbors(list.0, list.1, list.2, list.3)?;
        let t0 = Instant::now();
        let st = Arc::new(DeviceStencil::new(build(nl), &self.device, DType::F32));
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
        let c = cfg.clone();
        self.stencil_with(key, move |nl| c.stencil(nl), (data, queries, cfg.radius, cfg.ignore_query_point))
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
        let c = cfg.clone();
        self.stencil_with(key, move |nl| c.stencil(nl), (set, set, cfg.radius, true))
    }
}
