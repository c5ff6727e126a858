//! Fixed-radius neighbour search (docs/method.md §2).
//!
//! Positions are `[N, 3]` rows (`[f32; 3]`, metres). A 1D or 2D problem leaves the unused
//! coordinates at exactly 0: the layers' kernels have size 1 along the unused axes, and the
//! search leaves axes on which all points agree out of its k-d tree (same result, less work).
//! This keeps one code path for every dimension.
//!
//! The result is a compact CSR structure ([`NeighborList`]) that every layer using the same
//! (data set, query set, radius) shares: offsets per query, neighbour indices, relative
//! positions `d = p − x` (neighbour minus centre) and `|d|²`.

use std::sync::{Arc, Mutex};

use rayon::prelude::*;

pub mod cell_grid;
mod error;
mod kd_tree;
mod points;

use cell_grid::CellGrid;
pub use error::NeighborError;
use kd_tree::{AxisTree, Finder};
pub use points::{bbox, Point};

/// Neighbours of every query point within a fixed radius, in CSR layout.
///
/// For query `i` the neighbours are `indices[offsets[i]..offsets[i + 1]]`, sorted by data
/// index (so the summation order of a layer does not depend on the tree's traversal).
#[derive(Debug, Clone, PartialEq)]
pub struct NeighborList {
    /// Search radius R, metres. Neighbours satisfy `|p − x|² ≤ R²` (inclusive).
    pub radius: f32,
    /// Whether data points at exactly the query's coordinates were dropped.
    pub ignore_query_point: bool,
    /// Number of data points M (the rows the indices address).
    pub num_data: usize,
    /// `[Nq + 1]` start of each query's neighbour run.
    pub offsets: Vec<usize>,
    /// `[E]` data-point index of each neighbour.
    pub indices: Vec<u32>,
    /// `[E]` relative position `d = p − x`, metres.
    pub rel: Vec<Point>,
    /// `[E]` squared distance `|d|²`, m².
    pub dist2: Vec<f32>,
}

impl NeighborList {
    /// Number of query points Nq.
    pub fn num_queries(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Total number of (query, neighbour) pairs E.
    pub fn num_edges(&self) -> usize {
        self.indices.len()
    }

    /// Range of edge ids of query `i`.
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// Neighbour count per query, `[Nq]`.
    pub fn counts(&self) -> Vec<usize> {
        self.offsets.windows(2).map(|w| w[1] - w[0]).collect()
    }
}

/// Squared distance exactly as the layers see it: `d = p − x` in f32, `dx² + dy² + dz²`.
#[inline]
pub fn rel_and_dist2(p: &Point, x: &Point) -> (Point, f32) {
    let d = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
    (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
}

fn check_finite(set: &'static str, pts: &[Point]) -> Result<(), NeighborError> {
    match pts.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(index) => Err(NeighborError::NonFinite { set, index, value: pts[index] }),
        None => Ok(()),
    }
}

/// A positive finite radius, finite coordinates, and few enough points for `u32` indices.
pub(crate) fn check_inputs(data: &[Point], queries: &[Point], radius: f32) -> Result<(), NeighborError> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(NeighborError::BadRadius(radius));
    }
    if data.len() > u32::MAX as usize {
        return Err(NeighborError::TooManyPoints(data.len()));
    }
    check_finite("data", data)?;
    check_finite("query", queries)
}

/// Axes on which every point of `data` and `queries` has exactly the same coordinate (a 1D
/// or 2D problem's unused axes): they add exactly 0 to every distance.
pub fn flat_axes(data: &[Point], queries: &[Point]) -> [bool; 3] {
    let mut all = data.iter().chain(queries);
    let Some(first) = all.next() else { return [true; 3] };
    let mut flat = [true; 3];
    for p in all {
        for a in 0..3 {
            flat[a] &= p[a] == first[a];
        }
    }
    flat
}

/// One block of queries' search results: counts, indices, relative positions, squared distances.
type Block = (Vec<usize>, Vec<u32>, Vec<Point>, Vec<f32>);

/// Fixed-radius search of `data` around every point of `queries`.
///
/// A k-d tree over `data` is queried in parallel over queries with a radius inflated by a few
/// ulps; each candidate is then tested with [`rel_and_dist2`] against `R²` computed in f32, so
/// ties at exactly R are decided by the same arithmetic the layers use (and symmetric:
/// `j ∈ N(i) ⇔ i ∈ N(j)` when data = queries). With `ignore_query_point`, every data point whose
/// coordinates equal the query's exactly is dropped (not only the point with the same index).
/// Axes that are flat in both sets ([`flat_axes`]) are left out of the tree: a 1D or 2D scene
/// is searched in 1D or 2D, with the identical result.
pub fn fixed_radius_search(
    data: &[Point],
    queries: &[Point],
    radius: f32,
    ignore_query_point: bool,
) -> Result<NeighborList, NeighborError> {
    fixed_radius_search_in(data, queries, radius, ignore_query_point, true)
}

/// [`fixed_radius_search`], with the flat-axis reduction on or off (`reduce_flat_axes`).
pub fn fixed_radius_search_in(
    data: &[Point],
    queries: &[Point],
    radius: f32,
    ignore_query_point: bool,
    reduce_flat_axes: bool,
) -> Result<NeighborList, NeighborError> {
    check_inputs(data, queries, radius)?;
    let flat = if reduce_flat_axes { flat_axes(data, queries) } else { [false; 3] };
    Ok(NeighborSearch::with_flat_axes(data, flat)?.search(data, queries, radius, ignore_query_point))
}

/// Which structure finds the candidates of a search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FinderKind {
    /// The cell grid where it can be built within its cell budget, else the k-d tree.
    #[default]
    Auto,
    /// Always the k-d tree.
    KdTree,
    /// The cell grid where it can be built (else the k-d tree).
    Grid,
}

/// Largest cell grid, in cells per data point (plus a floor for tiny sets): beyond it the data
/// is sparse for the radius and the k-d tree wins.
const GRID_CELLS_PER_POINT: usize = 8;

/// A search structure over one data set, queried as often as needed (e.g. chunk by chunk, so
/// that a large scene's edges never exist all at once): a k-d tree (kiddo) built once, and per
/// search radius a [`CellGrid`] built on first use. Axes marked flat are left out of both.
pub struct NeighborSearch {
    finder: Finder,
    kind: FinderKind,
    flat: [bool; 3],
    /// `(radius bits, grid)` of the radii searched so far (`None`: no grid within the budget).
    grids: Mutex<Vec<(u32, Option<Arc<CellGrid>>)>>,
}

impl NeighborSearch {
    /// The tree over `data` without the axes `flat` (all of `data` and every later query must
    /// agree on them: see [`flat_axes`]).
    pub fn with_flat_axes(data: &[Point], flat: [bool; 3]) -> Result<Self, NeighborError> {
        Self::with_finder(data, flat, FinderKind::Auto)
    }

    /// [`NeighborSearch::with_flat_axes`] with the candidate finder chosen by `kind` (both
    /// give identical lists; for benchmarks and tests).
    pub fn with_finder(data: &[Point], flat: [bool; 3], kind: FinderKind) -> Result<Self, NeighborError> {
        check_finite("data", data)?;
        if data.len() > u32::MAX as usize {
            return Err(NeighborError::TooManyPoints(data.len()));
        }
        let axes: Vec<usize> = (0..3).filter(|&a| !flat[a]).collect();
        let finder = match axes[..] {
            _ if data.is_empty() => Finder::All(0),
            [] => Finder::All(data.len() as u32),
            [a] => Finder::D1(AxisTree::new(data, [a])?),
            [a, b] => Finder::D2(AxisTree::new(data, [a, b])?),
            _ => Finder::D3(AxisTree::new(data, [0, 1, 2])?),
        };
        Ok(NeighborSearch { finder, kind, flat, grids: Mutex::new(Vec::new()) })
    }

    /// The cell grid of `data` for `radius`, built on first use; `None` where the k-d tree is used.
    fn grid(&self, data: &[Point], radius: f32) -> Option<Arc<CellGrid>> {
        if self.kind == FinderKind::KdTree || matches!(self.finder, Finder::All(_)) {
            return None;
        }
        let mut grids = self.grids.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, g)) = grids.iter().find(|(bits, _)| *bits == radius.to_bits()) {
            return g.clone();
        }
        let budget = GRID_CELLS_PER_POINT * data.len() + 4096;
        let g = CellGrid::new(data, radius, self.flat, budget).map(Arc::new);
        grids.push((radius.to_bits(), g.clone()));
        g
    }

    /// The neighbours in `data` (the set the tree was built on) of every point of `queries`;
    /// see [`fixed_radius_search`] for the inclusion rule. Queries must be finite.
    pub fn search(&self, data: &[Point], queries: &[Point], radius: f32, ignore_query_point: bool) -> NeighborList {
        let r2 = radius * radius;
        // The tree computes distances its own way; widen its radius so that no point our exact
        // test accepts is missed, then filter exactly below.
        let r2_wide = r2 * (1.0 + 1e-5) + f32::MIN_POSITIVE;
        if let Some(g) = self.grid(data, radius) {
            return search_grid(&g, data, queries, radius, ignore_query_point);
        }
        let finder = &self.finder;
        // Blocks of queries in parallel, each writing its own flat runs (no per-query vectors
        // survive), then one concatenation.
        const BLOCK: usize = 512;
        let blocks: Vec<Block> = queries
            .par_chunks(BLOCK)
            .map(|block| {
                let (mut counts, mut indices, mut rel, mut dist2) =
                    (Vec::with_capacity(block.len()), vec![], vec![], vec![]);
                let mut found = Vec::new();
                for x in block {
                    found.clear();
                    finder.find(x, r2_wide, &mut found);
                    found.retain(|&j| {
                        let p = &data[j as usize];
                        !(ignore_query_point && p == x) && rel_and_dist2(p, x).1 <= r2
                    });
                    found.sort_unstable();
                    for &j in &found {
                        let (d, d2) = rel_and_dist2(&data[j as usize], x);
                        rel.push(d);
                        dist2.push(d2);
                    }
                    indices.extend_from_slice(&found);
                    counts.push(found.len());
                }
                (counts, indices, rel, dist2)
            })
            .collect();
        let offsets = offsets_of(blocks.iter().flat_map(|b| b.0.iter().copied()), queries.len());
        let total = *offsets.last().unwrap();
        // Copy the blocks into their places in parallel: the lists of a large scene are GBs,
        // and first-touching fresh pages sequentially is slow (docs/performance.md, *Why the
        // code is shaped so*).
        let (mut indices, mut rel, mut dist2) = (vec![0u32; total], vec![[0.0f32; 3]; total], vec![0.0f32; total]);
        let parts = split_runs(&mut indices, &mut rel, &mut dist2, blocks.iter().map(|b| b.1.len()));
        parts.into_par_iter().zip(blocks.par_iter()).for_each(|((a, b, c), (_, idx, r, d2))| {
            a.copy_from_slice(idx);
            b.copy_from_slice(r);
            c.copy_from_slice(d2);
        });
        let nl = NeighborList { radius, ignore_query_point, num_data: data.len(), offsets, indices, rel, dist2 };
        nl
    }
}

/// [`NeighborSearch::search`] through a cell grid, in two passes: count every query's
/// neighbours, then write each query's run straight into its place in the final arrays (in
/// parallel over blocks of queries). No per-block buffers are grown and copied (what that cost:
/// docs/performance.md, *Why the code is shaped so*).
fn search_grid(grid: &CellGrid, data: &[Point], queries: &[Point], radius: f32, ignore: bool) -> NeighborList {
    let r2 = radius * radius;
    let counts: Vec<usize> = queries.par_iter().map(|x| grid.count(x, r2, ignore)).collect();
    let offsets = offsets_of(counts, queries.len());
    let total = *offsets.last().unwrap();
    let (mut indices, mut rel, mut dist2) = (vec![0u32; total], vec![[0.0f32; 3]; total], vec![0.0f32; total]);
    // Fresh zero pages, not yet touched: the fill below faults them in (see `huge_pages`).
    crate::huge_pages::advise_slice(&indices);
    crate::huge_pages::advise_slice(&rel);
    crate::huge_pages::advise_slice(&dist2);
    const BLOCK: usize = 256;
    let ranges: Vec<_> = (0..queries.len()).step_by(BLOCK).map(|q0| q0..(q0 + BLOCK).min(queries.len())).collect();
    let runs = split_runs(&mut indices, &mut rel, &mut dist2, ranges.iter().map(|q| offsets[q.end] - offsets[q.start]));
    ranges.into_par_iter().zip(runs).for_each_init(Vec::new, |buf, (range, (idx, rel, d2))| {
        let base = offsets[range.start];
        for i in range {
            let x = &queries[i];
            let run = offsets[i] - base..offsets[i + 1] - base;
            let slot = &mut idx[run.clone()];
            slot.copy_from_slice(grid.fill(x, r2, ignore, buf));
            slot.sort_unstable();
            for ((&j, d), dd) in slot.iter().zip(&mut rel[run.clone()]).zip(&mut d2[run]) {
                (*d, *dd) = rel_and_dist2(&data[j as usize], x);
            }
        }
    });
    NeighborList { radius, ignore_query_point: ignore, num_data: data.len(), offsets, indices, rel, dist2 }
}

/// CSR offsets `[n + 1]` of consecutive runs of `counts` edges (`n` runs).
pub(crate) fn offsets_of(counts: impl IntoIterator<Item = usize>, n: usize) -> Vec<usize> {
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    for c in counts {
        offsets.push(offsets.last().unwrap() + c);
    }
    offsets
}

/// One run of a list's edge arrays: indices, relative positions, squared distances.
pub(crate) type EdgeRun<'a> = (&'a mut [u32], &'a mut [Point], &'a mut [f32]);

/// The edge arrays split into consecutive disjoint runs of `lens` edges (to fill in parallel).
pub(crate) fn split_runs<'a>(
    indices: &'a mut [u32],
    rel: &'a mut [Point],
    dist2: &'a mut [f32],
    lens: impl Iterator<Item = usize>,
) -> Vec<EdgeRun<'a>> {
    let (mut ri, mut rr, mut rd) = (indices, rel, dist2);
    lens.map(|k| {
        let (a, rest_i) = std::mem::take(&mut ri).split_at_mut(k);
        let (b, rest_r) = std::mem::take(&mut rr).split_at_mut(k);
        let (c, rest_d) = std::mem::take(&mut rd).split_at_mut(k);
        (ri, rr, rd) = (rest_i, rest_r, rest_d);
        (a, b, c)
    })
    .collect()
}

/// O(N·M) reference search with the same inclusion test; for tests and tiny sets.
pub fn brute_force_search(
    data: &[Point],
    queries: &[Point],
    radius: f32,
    ignore_query_point: bool,
) -> Result<NeighborList, NeighborError> {
    check_inputs(data, queries, radius)?;
    let r2 = radius * radius;
    let per_query = queries
        .iter()
        .map(|x| {
            (0..data.len() as u32)
                .filter(|&j| {
                    let p = &data[j as usize];
                    !(ignore_query_point && p == x) && rel_and_dist2(p, x).1 <= r2
                })
                .collect()
        })
        .collect();
    Ok(assemble(data, queries, radius, ignore_query_point, per_query))
}

fn assemble(
    data: &[Point],
    queries: &[Point],
    radius: f32,
    ignore_query_point: bool,
    per_query: Vec<Vec<u32>>,
) -> NeighborList {
    let total: usize = per_query.iter().map(Vec::len).sum();
    let mut offsets = Vec::with_capacity(queries.len() + 1);
    let mut indices = Vec::with_capacity(total);
    let mut rel = Vec::with_capacity(total);
    let mut dist2 = Vec::with_capacity(total);
    offsets.push(0);
    for (x, nbrs) in queries.iter().zip(per_query) {
        for j in nbrs {
            let (d, d2) = rel_and_dist2(&data[j as usize], x);
            indices.push(j);
            rel.push(d);
            dist2.push(d2);
        }
        offsets.push(indices.len());
    }
    NeighborList { radius, ignore_query_point, num_data: data.len(), offsets, indices, rel, dist2 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(rng: &mut ChaCha8Rng, n: usize, dims: usize, side: f32) -> Vec<Point> {
        (0..n)
            .map(|_| {
                let mut p = [0.0; 3];
                for c in p.iter_mut().take(dims) {
                    *c = rng.gen_range(0.0..side);
                }
                p
            })
            .collect()
    }

    /// The k-d tree and the cell grid give identical lists (order included), for radii with a
    /// handful to hundreds of neighbours, queries beyond the data, and every dimension.
    #[test]
    fn grid_and_tree_give_identical_lists() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for &(n, m, dims) in &[(2000, 700, 3), (1500, 400, 2), (300, 120, 1)] {
            let data = random_points(&mut rng, n, dims, 1.0);
            let mut queries = random_points(&mut rng, m, dims, 1.4);
            queries.extend_from_slice(&data[..50]);
            let flat = flat_axes(&data, &queries);
            let tree = NeighborSearch::with_finder(&data, flat, FinderKind::KdTree).unwrap();
            let grid = NeighborSearch::with_finder(&data, flat, FinderKind::Grid).unwrap();
            for &r in &[0.08f32, 0.15, 0.35] {
                assert!(grid.grid(&data, r).is_some(), "{dims}D r {r}: no grid");
                for ignore in [false, true] {
                    let a = tree.search(&data, &queries, r, ignore);
                    let b = grid.search(&data, &queries, r, ignore);
                    assert!(a.num_edges() > 0, "{dims}D r {r}: no edges");
                    assert_eq!(a, b, "{dims}D r {r} ignore {ignore}");
                }
            }
        }
    }

    #[test]
    fn equals_brute_force_on_random_sets() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for &(n, m, dims) in &[(300, 200, 3), (500, 500, 2), (200, 100, 1), (1, 5, 3), (0, 7, 3)] {
            let data = random_points(&mut rng, n, dims, 1.0);
            let queries = random_points(&mut rng, m, dims, 1.0);
            for &ignore in &[false, true] {
                let a = fixed_radius_search(&data, &queries, 0.15, ignore).unwrap();
                let b = brute_force_search(&data, &queries, 0.15, ignore).unwrap();
                assert_eq!(a, b, "n={n} m={m} dims={dims} ignore={ignore}");
            }
        }
    }

    /// The flat-axis skip: 1D, 2D (also on a constant non-zero plane) and single-point sets
    /// give exactly the lists of the full 3D search.
    #[test]
    fn flat_axes_are_searched_in_fewer_dimensions_with_the_same_result() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for dims in [1, 2] {
            let mut data = random_points(&mut rng, 400, dims, 1.0);
            let mut queries = random_points(&mut rng, 300, dims, 1.0);
            for p in data.iter_mut().chain(queries.iter_mut()) {
                p[2] = 0.3;
            }
            let flat = flat_axes(&data, &queries);
            assert_eq!(flat, [false, dims < 2, true]);
            for ignore in [false, true] {
                let reduced = fixed_radius_search_in(&data, &queries, 0.1, ignore, true).unwrap();
                let full = fixed_radius_search_in(&data, &queries, 0.1, ignore, false).unwrap();
                assert_eq!(reduced, full, "dims {dims}");
                assert!(reduced.num_edges() > 0);
            }
        }
        let one = [[0.5, 0.5, 0.5]];
        assert_eq!(flat_axes(&one, &one), [true; 3]);
        assert_eq!(
            fixed_radius_search_in(&one, &one, 0.1, false, true).unwrap(),
            fixed_radius_search_in(&one, &one, 0.1, false, false).unwrap()
        );
        // A query off the data's plane is not flat on that axis.
        assert_eq!(flat_axes(&[[0.0; 3]], &[[0.0, 0.0, 1.0]]), [true, true, false]);
    }

    #[test]
    fn ties_at_exactly_r_are_included() {
        // A lattice of spacing 0.25 and R = 0.5: the 2nd lattice neighbours lie at exactly R.
        let mut data = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                data.push([i as f32 * 0.25, j as f32 * 0.25, 0.0]);
            }
        }
        let a = fixed_radius_search(&data, &data, 0.5, false).unwrap();
        let b = brute_force_search(&data, &data, 0.5, false).unwrap();
        assert_eq!(a, b);
        // Point (1.0, 1.0) (index 4*6+4) sees (0.5, 1.0) at exactly R.
        let i = 4 * 6 + 4;
        let nb = &a.indices[a.range(i)];
        assert!(nb.contains(&(2 * 6 + 4)));
        assert!(a.dist2.iter().any(|&d2| d2 == 0.25));
    }

    #[test]
    fn ignore_query_point_drops_every_coincident_point() {
        let data = vec![[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0]];
        let queries = vec![[0.0, 0.0, 0.0]];
        let a = fixed_radius_search(&data, &queries, 0.2, true).unwrap();
        assert_eq!(a.indices, vec![2]);
        let b = fixed_radius_search(&data, &queries, 0.2, false).unwrap();
        assert_eq!(b.indices, vec![0, 1, 2]);
    }

    #[test]
    fn symmetric_on_one_set() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let pts = random_points(&mut rng, 800, 3, 1.0);
        let nl = fixed_radius_search(&pts, &pts, 0.12, true).unwrap();
        for i in 0..pts.len() {
            for &j in &nl.indices[nl.range(i)] {
                assert!(nl.indices[nl.range(j as usize)].contains(&(i as u32)));
            }
        }
    }

    #[test]
    fn coincident_cluster() {
        let pts = vec![[0.5f32, 0.5, 0.5]; 2000];
        let nl = fixed_radius_search(&pts, &pts, 0.1, false).unwrap();
        assert_eq!(nl.num_edges(), 2000 * 2000);
        let nl = fixed_radius_search(&pts, &pts, 0.1, true).unwrap();
        assert_eq!(nl.num_edges(), 0);
    }

    #[test]
    fn bad_input_is_an_error() {
        let pts = vec![[0.0, f32::NAN, 0.0]];
        assert!(matches!(
            fixed_radius_search(&pts, &[[0.0; 3]], 0.1, false),
            Err(NeighborError::NonFinite { set: "data", index: 0, .. })
        ));
        assert_eq!(fixed_radius_search(&[], &[], 0.0, false), Err(NeighborError::BadRadius(0.0)));
    }
}
