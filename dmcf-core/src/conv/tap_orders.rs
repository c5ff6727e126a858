//! The taps of a stencil grouped three ways, for kernels in which every output element is one
//! thread that sums its own taps (no atomics, so every sum has one fixed order):
//! - by query (the [`TapList`]'s own order): the forward, one thread per output `(i, o)`;
//! - by source: `∂features`, one thread per `(j, c)` over the taps that read row `j`;
//! - by kernel cell: `∂kernel`, threads per `(k, c, o)` over the taps of cell `k`.
//!
//! Host-only (plain arrays, counting sorts); [`crate::conv::fused::cube`] uploads them.

use super::stencil::TapList;

/// CSR offsets and a permutation of tap ids grouped by one key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TapGroups {
    /// `[groups + 1]` first position of each group in `taps`.
    pub offsets: Vec<u32>,
    /// `[T]` tap ids, ascending within a group.
    pub taps: Vec<u32>,
}

/// A stencil's taps with their three groupings.
#[derive(Debug, Clone, PartialEq)]
pub struct TapOrders {
    /// `[N + 1]` first tap of each query (the taps are sorted by query).
    pub query_offsets: Vec<u32>,
    /// `[T]` query row of each tap.
    pub query: Vec<u32>,
    /// `[T]` data row of each tap.
    pub source: Vec<u32>,
    /// `[T]` flat kernel cell of each tap.
    pub cell: Vec<u32>,
    /// `[T]` tap weight (window · interpolation).
    pub weight: Vec<f32>,
    /// Taps grouped by data row (`[M + 1]` offsets).
    pub by_source: TapGroups,
    /// Taps grouped by kernel cell (`[K + 1]` offsets).
    pub by_cell: TapGroups,
}

/// Tap ids `0..keys.len()` grouped by `keys[t] < groups` (a stable counting sort).
pub fn group_by(keys: &[u32], groups: usize) -> TapGroups {
    let mut offsets = vec![0u32; groups + 1];
    for &k in keys {
        offsets[k as usize + 1] += 1;
    }
    for g in 0..groups {
        offsets[g + 1] += offsets[g];
    }
    let mut next = offsets.clone();
    let mut taps = vec![0u32; keys.len()];
    for (t, &k) in keys.iter().enumerate() {
        taps[next[k as usize] as usize] = t as u32;
        next[k as usize] += 1;
    }
    TapGroups { offsets, taps }
}

/// Why the taps cannot be addressed by a kernel's 32-bit indices.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{taps} taps exceed the 32-bit indices of the GPU kernel (2^31 − 1): chunk the queries")]
pub struct TooManyTaps {
    pub taps: usize,
}

impl TapOrders {
    /// The three orders of `taps` (sorted by query, as [`Stencil::build_tap_list`] gives them) of a
    /// stencil with `num_queries` queries, `num_sources` data rows and `kernel_volume` cells.
    ///
    /// [`Stencil::build_tap_list`]: super::stencil::Stencil::build_tap_list
    pub fn new(
        taps: TapList,
        num_queries: usize,
        num_sources: usize,
        kernel_volume: usize,
    ) -> Result<Self, TooManyTaps> {
        let t = taps.query.len();
        // The kernels read indices as signed 32-bit integers (Burn's int tensors on wgpu).
        if t > i32::MAX as usize || num_sources > i32::MAX as usize {
            return Err(TooManyTaps { taps: t });
        }
        debug_assert!(taps.query.windows(2).all(|w| w[0] <= w[1]), "taps are sorted by query");
        let by_query = group_by(&taps.query, num_queries);
        let (by_source, by_cell) = (group_by(&taps.source, num_sources), group_by(&taps.cell, kernel_volume));
        Ok(TapOrders {
            query_offsets: by_query.offsets,
            query: taps.query,
            source: taps.source,
            cell: taps.cell,
            weight: taps.weight,
            by_source,
            by_cell,
        })
    }

    /// Number of taps T.
    pub fn len(&self) -> usize {
        self.query.len()
    }

    /// Whether there are no taps.
    pub fn is_empty(&self) -> bool {
        self.query.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;

    #[test]
    fn groups_hold_every_tap_once_in_ascending_order() {
        let mut r = crate::testing::rng(3);
        for (n, groups) in [(0, 4), (1, 1), (500, 7), (2000, 64)] {
            let keys: Vec<u32> = (0..n).map(|_| r.gen_range(0..groups as u32)).collect();
            let g = group_by(&keys, groups);
            assert_eq!(g.offsets.len(), groups + 1);
            assert_eq!((g.offsets[0], g.offsets[groups] as usize), (0, n));
            let mut seen = vec![false; n];
            for k in 0..groups {
                let run = &g.taps[g.offsets[k] as usize..g.offsets[k + 1] as usize];
                assert!(run.windows(2).all(|w| w[0] < w[1]), "group {k} not ascending");
                for &t in run {
                    assert_eq!(keys[t as usize], k as u32, "tap {t} in the wrong group");
                    assert!(!std::mem::replace(&mut seen[t as usize], true), "tap {t} twice");
                }
            }
            assert!(seen.iter().all(|&s| s), "a tap is missing");
        }
    }

    #[test]
    fn orders_of_a_stencil_agree_with_its_tap_list() {
        use crate::filter::{FilterGeometry, Window};
        let mut r = crate::testing::rng(8);
        let radius = 0.1;
        let side = crate::testing::side_for(300, 3, radius, 20.0);
        let (data, queries) =
            (crate::testing::uniform(&mut r, 300, 3, side), crate::testing::uniform(&mut r, 200, 3, side));
        let nl = crate::neighbors::fixed_radius_search(&data, &queries, radius, false).unwrap();
        let geom = FilterGeometry { kernel_size: [4, 4, 4], extent: 2.0 * radius, ..crate::testing::geometry_6() };
        let st = super::super::Stencil::new(nl, &geom, Window::Poly6);
        let list = st.tap_list();
        let o = TapOrders::new(list.clone(), 200, 300, 64).unwrap();
        assert_eq!(o.len(), list.query.len());
        assert!(!o.is_empty());
        for i in 0..200 {
            for t in o.query_offsets[i]..o.query_offsets[i + 1] {
                assert_eq!(o.query[t as usize], i as u32);
            }
        }
        for j in 0..300 {
            for p in o.by_source.offsets[j]..o.by_source.offsets[j + 1] {
                assert_eq!(o.source[o.by_source.taps[p as usize] as usize], j as u32);
            }
        }
        for k in 0..64 {
            for p in o.by_cell.offsets[k]..o.by_cell.offsets[k + 1] {
                assert_eq!(o.cell[o.by_cell.taps[p as usize] as usize], k as u32);
            }
        }
    }
}
