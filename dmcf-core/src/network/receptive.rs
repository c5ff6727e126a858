//! The rows each layer of the hierarchical network must compute for the fluid's output (the
//! unused-rows skip, [`crate::network::skips::Skips::unused_rows`]).
//!
//! Only the fluid rows of the output layer are used. Walking back from the rows the output layer
//! reads, a hidden layer's output is needed at a point of level `l` only where a convolution of
//! the next layer reaches it from one of that layer's needed points (within its radius), or where
//! the next layer's dense and residual read the same row. Everything else — walls far from the
//! fluid, most of a large box — is left out, layer by layer.
//!
//! The skip is exact: a kept row's neighbour list holds the same edges in the same order as the
//! whole level's list (the lists of a subset are cut from, or searched like, the whole one), so
//! each of its sums is the same.

use crate::graph::StepGraph;
use crate::neighbors::NeighborError;

/// One hidden convolution's reach: its output level reads `in_level` within `radius`
/// (coincident points left out where `ignore_query_point`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    pub out_level: usize,
    pub in_level: usize,
    pub radius: f32,
    pub ignore_query_point: bool,
}

/// `rows[layer][level]`: the graph set of the rows layer `layer` computes at `level` (layer 0
/// is the input stage, on level 0), a subset of `levels[level]` or the whole level.
///
/// - `levels`: the graph sets of the levels;
/// - `widths[layer]`: how many levels layer `layer` has;
/// - `reaches[layer - 1]`: the convolutions of hidden layer `layer` (1-based);
/// - `last_rows`: the rows the output layer reads on level 0, the last layer's level-0 rows.
///
/// A subset is made only where it leaves out at least a quarter of its level (its lists are
/// extra searches or copies, worth it where the convolutions they save are a real share);
/// otherwise the layer keeps the whole level.
pub fn layer_rows(
    graph: &mut StepGraph,
    levels: &[usize],
    widths: &[usize],
    reaches: &[Vec<Reach>],
    last_rows: usize,
) -> Result<Vec<Vec<usize>>, NeighborError> {
    assert_eq!(reaches.len() + 1, widths.len(), "one list of convolutions per hidden layer");
    let last = widths.len() - 1;
    let mut rows = whole_levels(levels, widths, Some(last_rows));
    for layer in (1..=last).rev() {
        for l in 0..widths[layer - 1] {
            let n = graph.set(levels[l]).len();
            let mut read = vec![false; n];
            for reach in reaches[layer - 1].iter().filter(|r| r.in_level == l) {
                let queries = rows[layer][reach.out_level];
                let whole = levels[reach.out_level];
                // Where an earlier layer reads the same level onto the same level, it will ask
                // for a list onto more of it (its rows hold these): for a third of the level or
                // more, search the whole level's list once and cut both from it.
                let earlier = reaches[..layer - 1].iter().flatten().any(|r| {
                    (r.in_level, r.out_level, r.radius.to_bits(), r.ignore_query_point)
                        == (l, reach.out_level, reach.radius.to_bits(), reach.ignore_query_point)
                });
                if earlier && queries != whole && 3 * graph.set(queries).len() >= graph.set(whole).len() {
                    graph.neighbors(levels[l], whole, reach.radius, reach.ignore_query_point)?;
                }
                let nl = graph.neighbors(levels[l], queries, reach.radius, reach.ignore_query_point)?;
                for &j in &nl.indices {
                    read[j as usize] = true;
                }
                // The dense and the residual read the query's own row.
                if reach.out_level == l {
                    match graph.subset_rows(queries) {
                        Some((_, own)) => own.iter().for_each(|&i| read[i as usize] = true),
                        None => read.iter_mut().for_each(|r| *r = true),
                    }
                }
            }
            let kept: Vec<u32> = (0..n as u32).filter(|&j| read[j as usize]).collect();
            if 4 * kept.len() <= 3 * n {
                rows[layer - 1][l] = graph.add_subset(levels[l], kept);
            }
        }
    }
    Ok(rows)
}

/// Every layer on its whole levels (`rows[layer][level] = levels[level]`), the last layer's
/// level 0 on `last_rows` where given: the rows without the walk back.
pub fn whole_levels(levels: &[usize], widths: &[usize], last_rows: Option<usize>) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = widths.iter().map(|&w| levels[..w].to_vec()).collect();
    if let (Some(r), Some(last)) = (last_rows, rows.last_mut()) {
        last[0] = r;
    }
    rows
}

/// Positions of the rows of set `sub` inside set `sup`, both the rows of one level (subsets of
/// `level` or the level itself, `sub`'s rows all in `sup`); `None` where they are the same set.
pub fn positions_in(graph: &StepGraph, sub: usize, sup: usize, level: usize) -> Option<Vec<u32>> {
    if sub == sup {
        return None;
    }
    let rows_of = |set: usize| -> Vec<u32> {
        match graph.subset_rows(set) {
            Some((parent, rows)) => {
                assert_eq!(parent, level, "set {set} is not a subset of level set {level}");
                rows.to_vec()
            }
            None => (0..graph.set(set).len() as u32).collect(),
        }
    };
    let (a, b) = (rows_of(sub), rows_of(sup));
    // Both ascending: one merge.
    let mut k = 0;
    Some(
        a.iter()
            .map(|&r| {
                while b[k] < r {
                    k += 1;
                }
                assert_eq!(b[k], r, "row {r} of set {sub} is not in set {sup}");
                k as u32
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    /// A chain of points along x, 0.1 apart: two layers with reach 0.15 from the rows {0}
    /// keep rows 0..=1 for the middle layer and 0..=2 for the first (each list searched for
    /// its own rows: two lists).
    #[test]
    fn rows_grow_by_each_layers_reach() {
        #[allow(deprecated)]
        let device = Device::ndarray();
        let mut g = StepGraph::new(&device);
        let level = g.add_set((0..20).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect());
        let first = g.add_subset(level, vec![0]);
        let reach = Reach { out_level: 0, in_level: 0, radius: 0.15, ignore_query_point: false };
        let rows = layer_rows(&mut g, &[level], &[1, 1, 1], &[vec![reach], vec![reach]], first).unwrap();
        let of = |g: &StepGraph, s: usize| g.subset_rows(s).map(|(_, r)| r.to_vec());
        assert_eq!(rows[2][0], first);
        assert_eq!(g.num_lists(), 2);
        assert_eq!(of(&g, rows[1][0]), Some(vec![0, 1]));
        assert_eq!(of(&g, rows[0][0]), Some(vec![0, 1, 2]));
        assert_eq!(positions_in(&g, rows[2][0], rows[0][0], level), Some(vec![0]));
        assert_eq!(positions_in(&g, rows[1][0], level, level), Some(vec![0, 1]));
        assert_eq!(positions_in(&g, level, level, level), None);
        // Rows of a third of the level or more, which an earlier layer also reads onto: the
        // whole level's list is searched once, both layers' lists are cut from it.
        let mut g = StepGraph::new(&device);
        let level = g.add_set((0..20).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect());
        let first = g.add_subset(level, (0..8).collect());
        let rows = layer_rows(&mut g, &[level], &[1, 1, 1], &[vec![reach], vec![reach]], first).unwrap();
        assert_eq!(of(&g, rows[1][0]), Some((0..9).collect()));
        assert_eq!(of(&g, rows[0][0]), Some((0..10).collect()));
        assert_eq!(g.num_lists(), 3, "the whole level's list and the two cut from it");
        // Reaching three quarters of the level or more keeps the whole level.
        let wide = Reach { radius: 1.6, ..reach };
        let first = g.add_subset(level, vec![0]);
        let rows = layer_rows(&mut g, &[level], &[1, 1], &[vec![wide]], first).unwrap();
        assert_eq!(rows[0][0], level);
    }
}
