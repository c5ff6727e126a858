//! The tap accumulation as a sparse linear operator on the host: `out[r_out] += w · x[r_in]`
//! over all taps, and its adjoint. Grouped so that each group owns a contiguous block of output
//! rows, which lets rayon write the output in parallel without atomics.
//!
//! For a stencil with N queries, M sources and K kernel cells there are two layouts
//! ([`TapLayout`]): *im2col* maps `[M, C]` features to `[N·K, C]` (row `i·K + k`), *transposed*
//! maps `[M·K, C]` per-cell products to `[N, C]`. Each has a forward grouping (by query) and an
//! adjoint grouping (by source, built by a counting sort).

use std::sync::OnceLock;

use rayon::prelude::*;

use crate::stencil::Stencil;

/// Which rows the taps connect (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TapLayout {
    /// `[M, C] → [N·K, C]`: `A[i·K + k] += w · f[j]`.
    Im2col,
    /// `[M·K, C] → [N, C]`: `out[i] += w · H[j·K + k]`.
    Transposed,
}

/// Taps grouped by the owner of their output rows.
#[derive(Debug, Clone)]
pub struct TapGroups {
    /// Output rows owned by each group (a contiguous block).
    pub rows_per_group: usize,
    /// `[G + 1]` tap range of each group.
    pub offsets: Vec<usize>,
    /// `[T]` output row within the group's block.
    pub local_row: Vec<u32>,
    /// `[T]` input row.
    pub in_row: Vec<u32>,
    /// `[T]` weight.
    pub weight: Vec<f32>,
}

impl TapGroups {
    /// Number of groups G.
    pub fn num_groups(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of output rows `G · rows_per_group`.
    pub fn out_rows(&self) -> usize {
        self.num_groups() * self.rows_per_group
    }

    /// `out = Σ_taps w · x[in_row]` into each group's rows; `x` is `[_, c]` row-major.
    pub fn apply<T: Elem>(&self, x: &[T], c: usize) -> Vec<T> {
        let mut out = vec![T::default(); self.out_rows() * c];
        if c == 0 || self.rows_per_group == 0 {
            return out;
        }
        out.par_chunks_mut(self.rows_per_group * c).enumerate().with_min_len(64).for_each(|(g, block)| {
            for t in self.offsets[g]..self.offsets[g + 1] {
                let w = T::from_f32(self.weight[t]);
                let src = &x[self.in_row[t] as usize * c..][..c];
                let dst = &mut block[self.local_row[t] as usize * c..][..c];
                for (d, &s) in dst.iter_mut().zip(src) {
                    *d += w * s;
                }
            }
        });
        out
    }
}

/// Float element types the host operator runs in.
pub trait Elem: Copy + Default + Send + Sync + std::ops::AddAssign + std::ops::Mul<Output = Self> {
    fn from_f32(w: f32) -> Self;
}
impl Elem for f32 {
    #[inline]
    fn from_f32(w: f32) -> Self {
        w
    }
}
impl Elem for f64 {
    #[inline]
    fn from_f32(w: f32) -> Self {
        w as f64
    }
}

/// A tap operator and its adjoint.
#[derive(Debug)]
pub struct TapOperator {
    pub layout: TapLayout,
    /// Rows of the forward input.
    pub in_rows: usize,
    num_sources: usize,
    kernel_volume: usize,
    pub forward: TapGroups,
    adjoint: OnceLock<TapGroups>,
}

impl TapOperator {
    /// Builds the forward grouping of `stencil`'s taps in `layout` (the adjoint follows on first
    /// use).
    pub fn new(stencil: &Stencil, layout: TapLayout) -> Self {
        let (n, m, k) = (stencil.num_queries, stencil.num_sources, stencil.kernel_volume);
        let t = stencil.num_taps();
        // Forward: taps are already grouped by query, ascending.
        let mut offsets = vec![0usize; n + 1];
        for &q in &stencil.query {
            offsets[q as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let (fwd_rows, fwd_local, fwd_in): (usize, Vec<u32>, Vec<u32>) = match layout {
            TapLayout::Im2col => (k, stencil.cell.clone(), stencil.source.clone()),
            TapLayout::Transposed => {
                (1, vec![0; t], stencil.source.par_iter().zip(&stencil.cell).map(|(&j, &c)| j * k as u32 + c).collect())
            }
        };
        let forward = TapGroups {
            rows_per_group: fwd_rows,
            offsets,
            local_row: fwd_local,
            in_row: fwd_in,
            weight: stencil.weight.clone(),
        };

        let in_rows = match layout {
            TapLayout::Im2col => m,
            TapLayout::Transposed => m * k,
        };
        TapOperator { layout, in_rows, num_sources: m, kernel_volume: k, forward, adjoint: OnceLock::new() }
    }

    /// The adjoint grouping, derived from the forward one by a counting sort of the taps by
    /// source. Built on first use: inference never needs it.
    fn build_adjoint(&self) -> TapGroups {
        let (m, k) = (self.num_sources, self.kernel_volume as u32);
        let f = &self.forward;
        let t = f.weight.len();
        // Per tap: query (from the forward offsets), source and cell.
        let mut query = vec![0u32; t];
        for i in 0..f.num_groups() {
            query[f.offsets[i]..f.offsets[i + 1]].fill(i as u32);
        }
        let source_of = |tap: usize| match self.layout {
            TapLayout::Im2col => f.in_row[tap],
            TapLayout::Transposed => f.in_row[tap] / k,
        };
        let cell_of = |tap: usize| match self.layout {
            TapLayout::Im2col => f.local_row[tap],
            TapLayout::Transposed => f.in_row[tap] % k,
        };
        let mut offsets = vec![0usize; m + 1];
        for tap in 0..t {
            offsets[source_of(tap) as usize + 1] += 1;
        }
        for j in 0..m {
            offsets[j + 1] += offsets[j];
        }
        let mut next = offsets.clone();
        let mut order = vec![0u32; t];
        for tap in 0..t {
            let j = source_of(tap) as usize;
            order[next[j]] = tap as u32;
            next[j] += 1;
        }
        let weight = order.par_iter().map(|&tap| f.weight[tap as usize]).collect();
        let (rows_per_group, local_row, in_row) = match self.layout {
            TapLayout::Im2col => {
                (1, vec![0; t], order.par_iter().map(|&tap| query[tap as usize] * k + cell_of(tap as usize)).collect())
            }
            TapLayout::Transposed => (
                k as usize,
                order.par_iter().map(|&tap| cell_of(tap as usize)).collect(),
                order.par_iter().map(|&tap| query[tap as usize]).collect(),
            ),
        };
        TapGroups { rows_per_group, offsets, local_row, in_row, weight }
    }

    /// The grouping of one direction.
    pub fn groups(&self, adjoint: bool) -> &TapGroups {
        if adjoint {
            self.adjoint.get_or_init(|| self.build_adjoint())
        } else {
            &self.forward
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::{FilterGeometry, Window};
    use crate::neighbors::fixed_radius_search;
    use crate::testing::{rng, side_for, uniform};
    use rand::Rng;

    /// `<A x, y> = <x, Aᵀ y>` for random x, y, and the forward equals a direct loop over taps.
    #[test]
    fn adjoint_is_the_transpose_and_forward_is_the_tap_sum() {
        let mut r = rng(4);
        let data = uniform(&mut r, 200, 3, side_for(200, 3, 0.1, 15.0));
        let queries = uniform(&mut r, 150, 3, side_for(200, 3, 0.1, 15.0));
        let nl = fixed_radius_search(&data, &queries, 0.1, false).unwrap();
        let geom = FilterGeometry {
            kernel_size: [4, 4, 4],
            extent: 0.2,
            mapping: Default::default(),
            interpolation: Default::default(),
            align_corners: true,
            offset: [0.0; 3],
        };
        let st = Stencil::new(&nl, &geom, Window::Poly6);
        let (k, c) = (64usize, 3usize);
        for layout in [TapLayout::Im2col, TapLayout::Transposed] {
            let op = TapOperator::new(&st, layout);
            let x: Vec<f64> = (0..op.in_rows * c).map(|_| r.gen_range(-1.0..1.0)).collect();
            let ax = op.forward.apply(&x, c);
            let mut direct = vec![0.0f64; ax.len()];
            for t in 0..st.num_taps() {
                let (i, j, cell, w) =
                    (st.query[t] as usize, st.source[t] as usize, st.cell[t] as usize, st.weight[t] as f64);
                let (o, s) = match layout {
                    TapLayout::Im2col => (i * k + cell, j),
                    TapLayout::Transposed => (i, j * k + cell),
                };
                for ch in 0..c {
                    direct[o * c + ch] += w * x[s * c + ch];
                }
            }
            let err = ax.iter().zip(&direct).fold(0.0f64, |e, (a, b)| e.max((a - b).abs()));
            assert!(err < 1e-12, "{layout:?}: {err}");
            let y: Vec<f64> = (0..ax.len()).map(|_| r.gen_range(-1.0..1.0)).collect();
            let aty = op.groups(true).apply(&y, c);
            assert_eq!(aty.len(), x.len());
            let lhs: f64 = ax.iter().zip(&y).map(|(a, b)| a * b).sum();
            let rhs: f64 = x.iter().zip(&aty).map(|(a, b)| a * b).sum();
            assert!((lhs - rhs).abs() < 1e-10 * lhs.abs().max(1.0), "{layout:?}: {lhs} vs {rhs}");
        }
    }
}
