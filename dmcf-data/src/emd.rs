//! Exact earth mover's distance between equal-size point sets (docs/method.md §7): the optimal
//! bijection φ minimising `Σ_i |x_i − y_φ(i)|²`, solved as a linear assignment problem with
//! the Jonker–Volgenant algorithm (column reduction, reduction transfer, augmenting row
//! reduction, then shortest augmenting paths). Costs are evaluated on the fly in f64 from the
//! points, so memory is O(N), not O(N²).
//!
//! Reference: R. Jonker, A. Volgenant, "A shortest augmenting path algorithm for dense and
//! sparse linear assignment problems", Computing 38 (1987) 325–340.

/// Result of an assignment.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `row_to_col[i]` = the column assigned to row i.
    pub row_to_col: Vec<usize>,
    /// Total cost `Σ_i c(i, row_to_col[i])`.
    pub cost: f64,
}

/// Minimum-cost perfect matching of an `n × n` dense cost `c(i, j)` (row i, column j).
pub fn linear_assignment(n: usize, c: impl Fn(usize, usize) -> f64) -> Assignment {
    if n == 0 {
        return Assignment { row_to_col: Vec::new(), cost: 0.0 };
    }
    const NONE: usize = usize::MAX;
    let mut rowsol = vec![NONE; n];
    let mut colsol = vec![NONE; n];
    let mut v = vec![0.0f64; n];

    // Column reduction: each column's price is its minimum cost; a row that is the minimum of
    // several columns keeps the cheapest of them.
    let mut matches = vec![0u32; n];
    for j in (0..n).rev() {
        let (mut imin, mut min) = (0, c(0, j));
        for i in 1..n {
            let h = c(i, j);
            if h < min {
                min = h;
                imin = i;
            }
        }
        v[j] = min;
        matches[imin] += 1;
        if matches[imin] == 1 {
            rowsol[imin] = j;
            colsol[j] = imin;
        } else if v[j] < v[rowsol[imin]] {
            colsol[rowsol[imin]] = NONE;
            rowsol[imin] = j;
            colsol[j] = imin;
        }
    }

    // Reduction transfer: a row with exactly one column lowers that column's price by its
    // advantage over the next best column.
    let mut free: Vec<usize> = Vec::with_capacity(n);
    for i in 0..n {
        if matches[i] == 0 {
            free.push(i);
        } else if matches[i] == 1 && rowsol[i] != NONE {
            let j1 = rowsol[i];
            let mut min = f64::INFINITY;
            for j in 0..n {
                if j != j1 {
                    min = min.min(c(i, j) - v[j]);
                }
            }
            if min.is_finite() {
                v[j1] -= min;
            }
        }
    }

    // Augmenting row reduction, twice. Each step keeps every assigned row on a column of
    // minimum reduced cost, so it may stop at any point. It is capped at ~N steps of O(N) each:
    // past that, the shortest-path phase finishes the remaining rows faster (docs/performance.md,
    // *Why the code is shaped so*), and the cap also guards against
    // the cycling that float ties can cause.
    let mut budget = n + 1024;
    for _ in 0..2 {
        let prev = std::mem::take(&mut free);
        let mut queue: std::collections::VecDeque<usize> = prev.into();
        while let Some(i) = queue.pop_front() {
            if budget == 0 {
                free.push(i);
                continue;
            }
            budget -= 1;
            let (mut umin, mut j1) = (c(i, 0) - v[0], 0usize);
            let (mut usubmin, mut j2) = (f64::INFINITY, NONE);
            for j in 1..n {
                let h = c(i, j) - v[j];
                if h < usubmin {
                    if h >= umin {
                        usubmin = h;
                        j2 = j;
                    } else {
                        usubmin = umin;
                        umin = h;
                        j2 = j1;
                        j1 = j;
                    }
                }
            }
            let mut i0 = colsol[j1];
            let strict = umin < usubmin;
            if strict {
                if usubmin.is_finite() {
                    v[j1] -= usubmin - umin;
                }
            } else if i0 != NONE && j2 != NONE {
                j1 = j2;
                i0 = colsol[j2];
            }
            if rowsol[i] != NONE {
                colsol[rowsol[i]] = NONE;
            }
            rowsol[i] = j1;
            colsol[j1] = i;
            if i0 != NONE {
                rowsol[i0] = NONE;
                if strict {
                    queue.push_front(i0);
                } else {
                    free.push(i0);
                }
            }
        }
    }

    // Augmentation: a shortest augmenting path from each remaining free row (Dijkstra on
    // reduced costs with lazy minimum sets).
    let mut d = vec![0.0f64; n];
    let mut pred = vec![0usize; n];
    let mut collist: Vec<usize> = (0..n).collect();
    for &f in &free {
        for j in 0..n {
            d[j] = c(f, j) - v[j];
            pred[j] = f;
            collist[j] = j;
        }
        let (mut low, mut up) = (0usize, 0usize);
        #[allow(unused_assignments)]
        let mut last = 0usize;
        let mut min = 0.0f64;
        let endofpath;
        'search: loop {
            if up == low {
                last = low;
                min = d[collist[up]];
                up += 1;
                // The scan starts at the `up` of loop entry while `up` moves inside (as in the
                // original algorithm): the range is fixed on purpose.
                #[allow(clippy::mut_range_bound)]
                for k in up..n {
                    let j = collist[k];
                    let h = d[j];
                    if h <= min {
                        if h < min {
                            up = low;
                            min = h;
                        }
                        collist[k] = collist[up];
                        collist[up] = j;
                        up += 1;
                    }
                }
                for &j in &collist[low..up] {
                    if colsol[j] == NONE {
                        endofpath = j;
                        break 'search;
                    }
                }
            }
            let j1 = collist[low];
            low += 1;
            let i = colsol[j1];
            let h = c(i, j1) - v[j1] - min;
            let mut k = up;
            while k < n {
                let j = collist[k];
                let v2 = c(i, j) - v[j] - h;
                if v2 < d[j] {
                    pred[j] = i;
                    d[j] = v2;
                    if v2 == min {
                        if colsol[j] == NONE {
                            endofpath = j;
                            // Columns scanned so far get their prices updated below.
                            last = low;
                            break 'search;
                        }
                        collist[k] = collist[up];
                        collist[up] = j;
                        up += 1;
                    }
                }
                k += 1;
            }
        }
        // Price update of the scanned columns.
        for &j1 in &collist[..last] {
            v[j1] += d[j1] - min;
        }
        // Augment along the path.
        let mut j = endofpath;
        loop {
            let i = pred[j];
            colsol[j] = i;
            let prev = rowsol[i];
            rowsol[i] = j;
            if i == f {
                break;
            }
            j = prev;
        }
    }

    let cost = (0..n).map(|i| c(i, rowsol[i])).sum();
    Assignment { row_to_col: rowsol, cost }
}

/// Squared Euclidean distance in f64.
#[inline]
fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    let dx = a[0] as f64 - b[0] as f64;
    let dy = a[1] as f64 - b[1] as f64;
    let dz = a[2] as f64 - b[2] as f64;
    dx * dx + dy * dy + dz * dz
}

/// Exact EMD with squared distances: `min_φ (1/N) Σ_i |x_i − y_φ(i)|²` over bijections φ.
/// The `1/N` makes it equal to POT's `ot.emd2(a, b, M)` with uniform weights and
/// `M_ij = |x_i − y_j|²`. Returns 0 for empty sets.
///
/// # Panics
/// If the sets differ in size.
pub fn emd_squared(x: &[[f32; 3]], y: &[[f32; 3]]) -> f64 {
    assert_eq!(x.len(), y.len(), "EMD needs equal-size point sets");
    if x.is_empty() {
        return 0.0;
    }
    // f64 copies once, so the cost is three subtractions and three multiply-adds per call.
    let (xs, ys) = (to_f64(x), to_f64(y));
    linear_assignment(x.len(), |i, j| {
        let (a, b) = (&xs[i], &ys[j]);
        let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        dx * dx + dy * dy + dz * dz
    })
    .cost
        / x.len() as f64
}

fn to_f64(p: &[[f32; 3]]) -> Vec<[f64; 4]> {
    p.iter().map(|q| [q[0] as f64, q[1] as f64, q[2] as f64, 0.0]).collect()
}

/// The DMCF-code variant: `(1/N) Σ_i |x_i − y_φ(i)|` under the bijection that is optimal for
/// the *unsquared* distance (the reference code used an approximate matcher; we solve exactly).
pub fn emd_unsquared(x: &[[f32; 3]], y: &[[f32; 3]]) -> f64 {
    assert_eq!(x.len(), y.len(), "EMD needs equal-size point sets");
    if x.is_empty() {
        return 0.0;
    }
    linear_assignment(x.len(), |i, j| dist2(&x[i], &y[j]).sqrt()).cost / x.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn brute_force(n: usize, c: &dyn Fn(usize, usize) -> f64) -> f64 {
        fn rec(i: usize, n: usize, used: &mut Vec<bool>, c: &dyn Fn(usize, usize) -> f64) -> f64 {
            if i == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..n {
                if !used[j] {
                    used[j] = true;
                    best = best.min(c(i, j) + rec(i + 1, n, used, c));
                    used[j] = false;
                }
            }
            best
        }
        rec(0, n, &mut vec![false; n], c)
    }

    #[test]
    fn optimal_on_small_random_and_degenerate_problems() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for trial in 0..400 {
            let n = 1 + trial % 8;
            // Integer costs from a small range produce many ties (the hard case for LAPJV).
            let range = if trial % 2 == 0 { 4 } else { 1000 };
            let m: Vec<f64> = (0..n * n).map(|_| rng.gen_range(0..range) as f64).collect();
            let c = |i: usize, j: usize| m[i * n + j];
            let a = linear_assignment(n, c);
            let mut seen = vec![false; n];
            for &j in &a.row_to_col {
                assert!(!seen[j], "not a permutation: {:?}", a.row_to_col);
                seen[j] = true;
            }
            let best = brute_force(n, &c);
            assert!((a.cost - best).abs() < 1e-9, "trial {trial}: {} vs optimum {best}", a.cost);
        }
    }

    #[test]
    fn identical_and_shifted_sets() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let x: Vec<[f32; 3]> = (0..500).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
        let mut y = x.clone();
        y.reverse();
        assert_eq!(emd_squared(&x, &y), 0.0);
        // A small translation: the identity matching stays optimal, EMD = |t|².
        let t = [1e-3f32, 0.0, 0.0];
        let z: Vec<[f32; 3]> = x.iter().map(|p| [p[0] + t[0], p[1], p[2]]).collect();
        let e = emd_squared(&x, &z);
        assert!((e - 1e-6).abs() < 1e-9, "{e}");
        assert_eq!(emd_squared(&[], &[]), 0.0);
    }
}
