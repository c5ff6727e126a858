//! The neighbour lists and stencils of one network step, built once per (point set, point set,
//! radius) and (list, filter) and shared by every layer that uses them (docs/method.md §2).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use burn::tensor::{DType, Device};

use crate::ascc::AsccConfig;
use crate::cconv::CConvConfig;
use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use rayon::prelude::*;

use crate::conv::stencil::Chunks;
use crate::conv::{DeviceStencil, Stencil};
use crate::neighbors::{
    check_inputs, flat_axes, offsets_of, split_runs, FinderKind, NeighborError, NeighborList, NeighborSearch, Point,
};

/// Key of a neighbour list: data set, query set, radius bits, ignore_query_point.
type ListKey = (usize, usize, u32, bool);

/// Key of a stencil: its neighbour list and everything that decides its taps (the geometry with
/// its floats as bits, the window, and whether the taps are mirrored for an ASCC).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct StencilKey {
    list: ListKey,
    kernel_size: [usize; 3],
    extent: u32,
    mapping: CoordinateMapping,
    interpolation: Interpolation,
    align_corners: bool,
    offset: [u32; 3],
    window: Window,
    mirrored: bool,
}

impl StencilKey {
    fn new(list: ListKey, g: &FilterGeometry, window: Window, mirrored: bool) -> Self {
        StencilKey {
            list,
            kernel_size: g.kernel_size,
            extent: g.extent.to_bits(),
            mapping: g.mapping,
            interpolation: g.interpolation,
            align_corners: g.align_corners,
            offset: g.offset.map(f32::to_bits),
            window,
            mirrored,
        }
    }
}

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
    stencils: HashMap<StencilKey, Arc<DeviceStencil>>,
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
    /// Search structures by data set and the axes left out (a structure depends on nothing
    /// else, so queries from several sets share one).
    searches: HashMap<(usize, [bool; 3]), Arc<NeighborSearch>>,
    /// Sets that are rows of another set: id → (parent id, ascending parent rows).
    subsets: HashMap<usize, (usize, Arc<Vec<u32>>)>,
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
            subsets: HashMap::new(),
        }
    }

    /// Adds a point set; returns its id.
    pub fn add_set(&mut self, points: Vec<Point>) -> usize {
        self.sets.push(Arc::new(points));
        self.sets.len() - 1
    }

    /// Adds the set of rows `rows` (ascending) of set `parent`; returns its id. Its lists are
    /// cut from the parent's lists where those exist (the same lists a search returns). The same
    /// rows of the same parent added again are the same set (its lists are shared, not searched
    /// again).
    ///
    /// # Panics
    /// When `rows` is not ascending or addresses a row the parent lacks (a caller's bug).
    pub fn add_subset(&mut self, parent: usize, rows: Vec<u32>) -> usize {
        let of = &self.sets[parent];
        assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows.last().is_none_or(|&r| (r as usize) < of.len()));
        if let Some((&id, _)) = self.subsets.iter().find(|(_, (p, r))| *p == parent && **r == rows) {
            return id;
        }
        let points = rows.iter().map(|&r| of[r as usize]).collect();
        let id = self.add_set(points);
        self.subsets.insert(id, (parent, Arc::new(rows)));
        id
    }

    /// The list of (`data`, `queries`) cut from a list on their parent sets, when `queries`,
    /// `data` or both are subsets and the list of the parents (or of the data's parent onto
    /// `queries` themselves) exists with the same radius and
    /// rule, or without dropping coincident points (they are dropped here): each query's run
    /// in the parent's order, data rows outside a data subset left out and the rest renumbered
    /// in ascending order — exactly the searched list.
    fn cut_from_parent(&self, data: usize, queries: usize, radius: f32, ignore: bool) -> Option<NeighborList> {
        let d_sub = self.subsets.get(&data);
        let d_parent = d_sub.map_or(data, |s| s.0);
        let find =
            |q: usize| [ignore, false].iter().find_map(|&ig| self.lists.get(&(d_parent, q, radius.to_bits(), ig)));
        // The queries' parent's list, or (data a subset) the list of the whole data set onto the
        // same queries, every query row kept.
        let whole;
        let (parent, q_rows) = match self.subsets.get(&queries).and_then(|(p, rows)| Some((find(*p)?, rows))) {
            Some(found) => found,
            None => {
                d_sub?;
                whole = Arc::new((0..self.sets[queries].len() as u32).collect::<Vec<u32>>());
                (find(queries)?, &whole)
            }
        };
        // Parent data row → row of the data subset (u32::MAX: not in it).
        let renumber: Option<Vec<u32>> = d_sub.map(|(_, rows)| {
            let mut map = vec![u32::MAX; parent.num_data];
            rows.iter().enumerate().for_each(|(k, &r)| map[r as usize] = k as u32);
            map
        });
        let (dpts, qpts) = (&self.sets[data], &self.sets[queries]);
        // The parent's edge e of query q, renumbered, if it stays.
        let keep = |q: usize, e: usize| -> Option<u32> {
            let j = renumber.as_ref().map_or(parent.indices[e], |m| m[parent.indices[e] as usize]);
            (j != u32::MAX && !(ignore && dpts[j as usize] == qpts[q])).then_some(j)
        };
        let all_stay = renumber.is_none() && (parent.ignore_query_point || !ignore);
        let counts: Vec<usize> = q_rows
            .par_iter()
            .enumerate()
            .map(|(q, &r)| {
                let run = parent.range(r as usize);
                if all_stay {
                    run.len()
                } else {
                    run.filter(|&e| keep(q, e).is_some()).count()
                }
            })
            .collect();
        let offsets = offsets_of(counts, q_rows.len());
        let total = *offsets.last().unwrap();
        let (mut indices, mut rel, mut dist2) = (vec![0u32; total], vec![[0.0f32; 3]; total], vec![0.0f32; total]);
        const BLOCK: usize = 256;
        let blocks: Vec<_> = (0..q_rows.len()).step_by(BLOCK).map(|q0| q0..(q0 + BLOCK).min(q_rows.len())).collect();
        let runs =
            split_runs(&mut indices, &mut rel, &mut dist2, blocks.iter().map(|b| offsets[b.end] - offsets[b.start]));
        blocks.into_par_iter().zip(runs).for_each(|(block, (idx, rl, d2))| {
            let mut k = 0;
            for q in block {
                for e in parent.range(q_rows[q] as usize) {
                    if let Some(j) = keep(q, e) {
                        (idx[k], rl[k], d2[k]) = (j, parent.rel[e], parent.dist2[e]);
                        k += 1;
                    }
                }
            }
        });
        let nl =
            NeighborList { radius, ignore_query_point: ignore, num_data: dpts.len(), offsets, indices, rel, dist2 };
        Some(nl)
    }

    /// The points of set `id`.
    pub fn set(&self, id: usize) -> &[Point] {
        &self.sets[id]
    }

    /// The rows of set `id` in its parent set (ascending), when it was added as a subset.
    pub fn subset_rows(&self, id: usize) -> Option<(usize, &[u32])> {
        self.subsets.get(&id).map(|(parent, rows)| (*parent, &rows[..]))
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
        if let Some(nl) = self.cut_from_parent(data, queries, radius, ignore_query_point) {
            let nl = Arc::new(nl);
            self.timings.search += t0.elapsed();
            self.lists.insert(key, nl.clone());
            return Ok(nl);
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
        let t0 = Instant::now();
        let flat = if self.reduce_flat_axes { flat_axes(d, q) } else { [false; 3] };
        if let Some(s) = self.searches.get(&(data, flat)) {
            self.timings.search += t0.elapsed();
            return Ok(s.clone());
        }
        let s = Arc::new(NeighborSearch::with_finder(d, flat, self.finder)?);
        self.timings.search += t0.elapsed();
        self.searches.insert((data, flat), s.clone());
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
        (geometry, window, mirrored): (FilterGeometry, Window, bool),
        (data, queries, radius, ignore): (usize, usize, f32, bool),
    ) -> Result<Arc<DeviceStencil>, NeighborError> {
        let key = StencilKey::new((data, queries, radius.to_bits(), ignore), &geometry, window, mirrored);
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
        self.stencil_with((cfg.geometry(), cfg.window, false), (data, queries, cfg.radius, cfg.ignore_query_point))
    }

    /// The stencil of an ASCC on set `set` (self excluded).
    pub fn ascc(&mut self, cfg: &AsccConfig, set: usize) -> Result<Arc<DeviceStencil>, NeighborError> {
        self.stencil_with((cfg.geometry(), cfg.window, true), (set, set, cfg.radius, true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::fixed_radius_search;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Lists of a subset, cut from the parent set's lists, equal the searched lists: queries a
    /// subset (data the parent or another set), data and queries the same subset, data a subset
    /// and queries a whole set, with the
    /// parent's rule or dropping coincident points the parent kept; without a parent list the
    /// subset is searched.
    #[test]
    fn subset_lists_equal_their_search() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts = |n: usize| -> Vec<Point> { (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect() };
        let (mut a, b) = (pts(600), pts(150));
        // Coincident points inside the parent set and the subset.
        a[7] = a[3];
        a.extend_from_slice(&b[..5]);
        let rows: Vec<u32> = (0..a.len() as u32).filter(|r| r % 3 != 1).collect();
        let sub: Vec<Point> = rows.iter().map(|&r| a[r as usize]).collect();
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut g = StepGraph::new(&device);
        let (sa, sb) = (g.add_set(a.clone()), g.add_set(b.clone()));
        let ss = g.add_subset(sa, rows.clone());
        assert_eq!(g.set(ss), &sub[..]);
        assert_eq!(g.add_subset(sa, rows.clone()), ss, "the same rows again are the same set");
        assert_ne!(g.add_subset(sa, rows[1..].to_vec()), ss);
        // Without parent lists: searched.
        assert_eq!(*g.neighbors(sb, ss, 0.15, false).unwrap(), fixed_radius_search(&b, &sub, 0.15, false).unwrap());
        for r in [0.1f32, 0.2] {
            g.neighbors(sa, sa, r, false).unwrap();
            g.neighbors(sb, sa, r, false).unwrap();
            for ignore in [false, true] {
                let cut = g.neighbors(sa, ss, r, ignore).unwrap();
                assert_eq!(*cut, fixed_radius_search(&a, &sub, r, ignore).unwrap(), "r {r} ignore {ignore}");
                let cut = g.neighbors(ss, ss, r, ignore).unwrap();
                assert_eq!(*cut, fixed_radius_search(&sub, &sub, r, ignore).unwrap(), "r {r} ignore {ignore}");
            }
            let cut = g.neighbors(sb, ss, r, false).unwrap();
            assert_eq!(*cut, fixed_radius_search(&b, &sub, r, false).unwrap(), "r {r}");
            // Data the subset, queries a whole set.
            g.neighbors(sa, sb, r, false).unwrap();
            for ignore in [false, true] {
                let cut = g.neighbors(ss, sb, r, ignore).unwrap();
                assert_eq!(*cut, fixed_radius_search(&sub, &b, r, ignore).unwrap(), "r {r} ignore {ignore}");
            }
            // Cut, not searched: no search structure was built for the subset as data.
            assert!(!g.searches.keys().any(|k| k.0 == ss));
        }
    }
}
