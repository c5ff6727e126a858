//! Uniform-grid neighbour search for the solver: cells of the kernel's support radius, points
//! sorted by cell, `3^D` cells visited per query.

use std::collections::HashMap;

type Cell = (i32, i32, i32);

/// Points bucketed into cubic cells of edge `h`.
#[derive(Debug, Clone)]
pub struct Grid {
    h: f64,
    order: Vec<u32>,
    cells: HashMap<Cell, (u32, u32)>,
}

fn cell_of(p: &[f64; 3], h: f64) -> Cell {
    ((p[0] / h).floor() as i32, (p[1] / h).floor() as i32, (p[2] / h).floor() as i32)
}

impl Grid {
    /// Buckets `points` (metres) into cells of edge `h`.
    pub fn new(points: &[[f64; 3]], h: f64) -> Self {
        let mut keyed: Vec<(Cell, u32)> = points.iter().enumerate().map(|(i, p)| (cell_of(p, h), i as u32)).collect();
        keyed.sort_unstable();
        let mut cells = HashMap::with_capacity(keyed.len() / 4 + 1);
        let mut start = 0;
        while start < keyed.len() {
            let c = keyed[start].0;
            let mut end = start;
            while end < keyed.len() && keyed[end].0 == c {
                end += 1;
            }
            cells.insert(c, (start as u32, end as u32));
            start = end;
        }
        Grid { h, order: keyed.into_iter().map(|(_, i)| i).collect(), cells }
    }

    /// Calls `f(j)` for every point j in the cells around `x` (a superset of the points within
    /// `h`; the caller tests the distance).
    #[inline]
    /// `active[a]` says whether points vary along axis a (1D problems live on y, 2D on x, y).
    pub fn for_candidates(&self, x: &[f64; 3], active: [bool; 3], mut f: impl FnMut(usize)) {
        let (cx, cy, cz) = cell_of(x, self.h);
        let r = |a: bool| if a { -1..=1 } else { 0..=0 };
        for dx in r(active[0]) {
            for dy in r(active[1]) {
                for dz in r(active[2]) {
                    if let Some(&(s, e)) = self.cells.get(&(cx + dx, cy + dy, cz + dz)) {
                        for &j in &self.order[s as usize..e as usize] {
                            f(j as usize);
                        }
                    }
                }
            }
        }
    }
}
