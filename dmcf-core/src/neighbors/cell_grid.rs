//! Uniform cell grid for fixed-radius search with many neighbours per query.
//!
//! The data points are counting-sorted into cubic cells of edge `R / SUBDIVISION` over the
//! data's bounding box (the x index runs fastest), so the candidates of a query are a few
//! contiguous runs of points: one per (y, z) row of cells touching the query's ball, each
//! spanning the row's x range. Candidates are tested with the exact rule of the k-d tree path
//! (`neighbors::rel_and_dist2` against `R²` in f32, after widening the cell range by a few
//! ulps), so both finders return the same sets.
//!
//! Why: the coarse levels of the 3D network search ~270 neighbours per point; the k-d tree's
//! per-result cost dominated a network step (see `benches`/`bench_search`), while the grid's
//! runs are contiguous memory and candidate tests are a few flops.

use super::points::{bbox, Point};

/// Cells per search radius along each axis. With 2, a query's ball of radius R touches at
/// most 5 cells per axis (a box of 2.5 R … 3 R) instead of 3 (3 R … 4 R) with 1.
pub const SUBDIVISION: f32 = 2.0;

/// Data points sorted into cells for one search radius.
/// The exact inclusion rule: `|p − x|² ≤ r2` in f32 (as [`crate::neighbors::rel_and_dist2`])
/// and, with `ignore_query_point`, `p ≠ x`.
#[inline(always)]
fn accepts(p: &Point, x: &Point, r2: f32, ignore_query_point: bool) -> bool {
    let d = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    (d2 <= r2) & !(ignore_query_point & (p == x))
}

#[derive(Debug)]
pub struct CellGrid {
    /// Radius the grid was built for, metres.
    pub radius: f32,
    /// Lower corner of cell (0, 0, 0), metres.
    origin: [f32; 3],
    /// `1 / cell edge`, 1/m.
    inv_cell: f32,
    /// Cells per axis (1 on flat axes).
    dims: [usize; 3],
    /// `[cells + 1]` start of each cell's run in `points` / `ids`.
    start: Vec<u32>,
    /// `[M]` data positions in cell order.
    points: Vec<Point>,
    /// `[M]` original data row of each sorted point.
    ids: Vec<u32>,
}

impl CellGrid {
    /// The grid of `data` for radius `radius`, or `None` when it would need more than
    /// `max_cells` cells (sparse data in a large box: the k-d tree is the better finder).
    /// Axes marked in `flat` (every point agrees on them) get a single cell.
    pub fn new(data: &[Point], radius: f32, flat: [bool; 3], max_cells: usize) -> Option<Self> {
        if data.is_empty() || !(radius > 0.0 && radius.is_finite()) {
            return None;
        }
        let cell = radius / SUBDIVISION;
        let inv_cell = 1.0 / cell;
        let (lo, hi) = bbox(data);
        let mut dims = [1usize; 3];
        let mut cells = 1usize;
        for a in 0..3 {
            if !flat[a] {
                let n = (((hi[a] - lo[a]) * inv_cell).floor() as f64 + 1.0).max(1.0);
                if n > max_cells as f64 {
                    return None;
                }
                dims[a] = n as usize;
                cells = cells.checked_mul(dims[a])?;
            }
        }
        if cells > max_cells {
            return None;
        }
        let grid =
            CellGrid { radius, origin: lo, inv_cell, dims, start: Vec::new(), points: Vec::new(), ids: Vec::new() };
        let cell_of: Vec<u32> = data.iter().map(|p| grid.cell_index(p) as u32).collect();
        let mut start = vec![0u32; cells + 1];
        for &c in &cell_of {
            start[c as usize + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut next = start.clone();
        let mut points = vec![[0.0f32; 3]; data.len()];
        let mut ids = vec![0u32; data.len()];
        // Stable: within a cell, points keep their data order.
        for (j, (&c, p)) in cell_of.iter().zip(data).enumerate() {
            let slot = next[c as usize] as usize;
            next[c as usize] += 1;
            points[slot] = *p;
            ids[slot] = j as u32;
        }
        Some(CellGrid { start, points, ids, ..grid })
    }

    /// Cell coordinate of `v` on axis `a`, clamped into the grid.
    #[inline]
    fn axis_cell(&self, v: f32, a: usize) -> usize {
        let c = ((v - self.origin[a]) * self.inv_cell).floor();
        if c <= 0.0 {
            0
        } else {
            (c as usize).min(self.dims[a] - 1)
        }
    }

    #[inline]
    fn cell_index(&self, p: &Point) -> usize {
        let [cx, cy, cz] = [0, 1, 2].map(|a| self.axis_cell(p[a], a));
        (cz * self.dims[1] + cy) * self.dims[0] + cx
    }

    /// Inclusive cell range on axis `a` touched by `[v − r, v + r]`, or `None` outside the grid.
    #[inline]
    fn axis_range(&self, v: f32, r: f32, a: usize) -> Option<(usize, usize)> {
        if self.dims[a] == 1 {
            return Some((0, 0));
        }
        let lo = ((v - r - self.origin[a]) * self.inv_cell).floor();
        let hi = ((v + r - self.origin[a]) * self.inv_cell).floor();
        if hi < 0.0 || lo > (self.dims[a] - 1) as f32 {
            return None;
        }
        Some((lo.max(0.0) as usize, (hi as usize).min(self.dims[a] - 1)))
    }

    /// Appends to `out` the original rows of the data points `p` with `|p − x|² ≤ r2` (f32, as
    /// [`crate::neighbors::rel_and_dist2`]) and, with `ignore_query_point`, `p ≠ x`; in cell
    /// order. `r2` must not exceed this grid's radius squared.
    pub fn find(&self, x: &Point, r2: f32, ignore_query_point: bool, out: &mut Vec<u32>) {
        self.visit(x, r2, ignore_query_point, |id| out.push(id));
    }

    /// How many points [`CellGrid::find`] would return.
    pub fn count(&self, x: &Point, r2: f32, ignore_query_point: bool) -> usize {
        let mut n = 0;
        for (a, b) in self.runs(x, r2) {
            for p in &self.points[a..b] {
                // Branch-free: about a quarter of the candidates are hits, in no pattern a
                // branch predictor finds.
                n += usize::from(accepts(p, x, r2, ignore_query_point));
            }
        }
        n
    }

    /// The original rows that [`CellGrid::find`] returns, in its order, written into `buf`
    /// (grown to the query's candidate count where shorter). Branch-free: every candidate is
    /// written, and the next one overwrites it unless it was a hit.
    pub fn fill<'b>(&self, x: &Point, r2: f32, ignore_query_point: bool, buf: &'b mut Vec<u32>) -> &'b [u32] {
        let candidates: usize = self.runs(x, r2).map(|(a, b)| b - a).sum();
        if buf.len() < candidates {
            buf.resize(candidates, 0);
        }
        let mut n = 0;
        for (a, b) in self.runs(x, r2) {
            for (p, &id) in self.points[a..b].iter().zip(&self.ids[a..b]) {
                buf[n] = id;
                n += usize::from(accepts(p, x, r2, ignore_query_point));
            }
        }
        &buf[..n]
    }

    /// Calls `f` with the original row of every point [`CellGrid::find`] returns, in its order.
    #[inline]
    pub fn visit(&self, x: &Point, r2: f32, ignore_query_point: bool, mut f: impl FnMut(u32)) {
        for (a, b) in self.runs(x, r2) {
            for (p, &id) in self.points[a..b].iter().zip(&self.ids[a..b]) {
                if accepts(p, x, r2, ignore_query_point) {
                    f(id);
                }
            }
        }
    }

    /// The runs `(start, end)` of sorted points that hold every candidate of a query at `x`
    /// within `√r2`: one per (y, z) row of cells its ball touches.
    #[inline]
    fn runs(&self, x: &Point, r2: f32) -> impl Iterator<Item = (usize, usize)> + '_ {
        debug_assert!(r2 <= self.radius * self.radius * (1.0 + 1e-4));
        // Widened so that rounding in the cell arithmetic cannot drop a point the exact test
        // accepts.
        let reach = r2.sqrt() * (1.0 + 1e-5) + f32::MIN_POSITIVE;
        let ranges =
            match (self.axis_range(x[0], reach, 0), self.axis_range(x[1], reach, 1), self.axis_range(x[2], reach, 2)) {
                (Some(rx), Some(ry), Some(rz)) => Some((rx, ry, rz)),
                _ => None,
            };
        ranges.into_iter().flat_map(move |((x0, x1), (y0, y1), (z0, z1))| {
            (z0..=z1).flat_map(move |cz| {
                (y0..=y1).map(move |cy| {
                    let row = (cz * self.dims[1] + cy) * self.dims[0];
                    (self.start[row + x0] as usize, self.start[row + x1 + 1] as usize)
                })
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::brute_force_search;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn sorted_find(g: &CellGrid, x: &Point, r: f32, ignore: bool) -> Vec<u32> {
        let mut out = Vec::new();
        g.find(x, r * r, ignore, &mut out);
        out.sort_unstable();
        out
    }

    /// Random 3D, 2D (z flat) and 1D (only y) sets, queries inside and outside the data's box,
    /// radii from a tenth to twice the box: the grid finds exactly the brute-force sets.
    #[test]
    fn equals_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for dims in [3usize, 2, 1] {
            for &r in &[0.05f32, 0.2, 0.7, 2.0] {
                let pt = |rng: &mut ChaCha8Rng, side: f32| -> Point {
                    let mut p = [0.0f32; 3];
                    for (a, c) in p.iter_mut().enumerate() {
                        let active = match dims {
                            1 => a == 1,
                            2 => a < 2,
                            _ => true,
                        };
                        if active {
                            *c = rng.gen_range(-side..side);
                        }
                    }
                    p
                };
                let data: Vec<Point> = (0..400).map(|_| pt(&mut rng, 1.0)).collect();
                let mut queries: Vec<Point> = (0..100).map(|_| pt(&mut rng, 1.5)).collect();
                queries.extend_from_slice(&data[..20]);
                let flat = crate::neighbors::flat_axes(&data, &queries);
                let g = CellGrid::new(&data, r, flat, 1 << 20).unwrap();
                for ignore in [false, true] {
                    let bf = brute_force_search(&data, &queries, r, ignore).unwrap();
                    for (i, x) in queries.iter().enumerate() {
                        let want: Vec<u32> = bf.indices[bf.range(i)].to_vec();
                        assert_eq!(sorted_find(&g, x, r, ignore), want, "{dims}D r {r} query {i}");
                    }
                }
            }
        }
    }

    /// Points exactly at distance R on the axes are included, as by the exact rule.
    #[test]
    fn ties_at_exactly_r_are_included() {
        let r = 0.25f32;
        let data: Vec<Point> = vec![[0.0; 3], [r, 0.0, 0.0], [0.0, -r, 0.0], [0.0, 0.0, r], [r, r, 0.0]];
        let g = CellGrid::new(&data, r, [false; 3], 1 << 16).unwrap();
        assert_eq!(sorted_find(&g, &[0.0; 3], r, false), vec![0, 1, 2, 3]);
        assert_eq!(sorted_find(&g, &[0.0; 3], r, true), vec![1, 2, 3]);
    }

    /// A grid that would need more cells than allowed is refused, not allocated.
    #[test]
    fn too_many_cells_is_refused() {
        let data: Vec<Point> = vec![[0.0; 3], [1000.0, 1000.0, 1000.0]];
        assert!(CellGrid::new(&data, 0.01, [false; 3], 1 << 20).is_none());
        assert!(CellGrid::new(&data, 1000.0, [false; 3], 1 << 20).is_some());
    }
}
