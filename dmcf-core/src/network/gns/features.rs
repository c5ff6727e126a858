//! The graph a GNS step runs on, built on the host (pure functions): which wall particles are
//! nodes, the directed edges within the connectivity radius, and their features.

use crate::neighbors::{NeighborList, Point};

/// Rows of `walls` within `reach` (per active axis) of the fluid's bounding box: every wall
/// particle a chain of `M` edges of length ≤ R can reach from a fluid particle lies there when
/// `reach = M · R`, so the walls outside cannot change the fluid's output.
pub fn walls_within(fluid: &[Point], walls: &[Point], reach: f32, axes: &[usize]) -> Vec<u32> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in fluid {
        for &a in axes {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (0..walls.len() as u32)
        .filter(|&i| {
            let w = &walls[i as usize];
            axes.iter().all(|&a| w[a] >= lo[a] - reach && w[a] <= hi[a] + reach)
        })
        .collect()
}

/// Directed edges of a graph: sender `j` → receiver `i` for every neighbour `j ≠ i` of `i`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Edges {
    /// `[E]` sender node of each edge.
    pub senders: Vec<u32>,
    /// `[E]` receiver node of each edge (ascending).
    pub receivers: Vec<u32>,
    /// `[E, dims + 1]` row-major: `(x_j − x_i) / R` on the active axes, then `|x_j − x_i| / R`.
    pub features: Vec<f32>,
}

impl Edges {
    pub fn len(&self) -> usize {
        self.senders.len()
    }

    pub fn is_empty(&self) -> bool {
        self.senders.is_empty()
    }
}

/// The edges of the list of a node set against itself (self pairs dropped: a node's own state
/// enters its update directly), with features relative to the connectivity radius `radius`.
pub fn edges(list: &NeighborList, radius: f32, axes: &[usize]) -> Edges {
    let mut e = Edges::default();
    let width = axes.len() + 1;
    e.features.reserve(list.num_edges() * width);
    for i in 0..list.num_queries() {
        for k in list.range(i) {
            let j = list.indices[k];
            if j as usize == i {
                continue;
            }
            e.senders.push(j);
            e.receivers.push(i as u32);
            let d = list.rel[k];
            for &a in axes {
                e.features.push(d[a] / radius);
            }
            e.features.push(list.dist2[k].sqrt() / radius);
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::fixed_radius_search;

    #[test]
    fn walls_beyond_the_reach_drop_out() {
        let fluid = [[0.0, 0.0, 5.0], [1.0, 1.0, -5.0]];
        let walls = [[-0.5, 0.5, 0.0], [1.6, 0.0, 0.0], [0.5, -0.4, 9.0], [0.5, 1.5, 0.0]];
        // 2D: z is not looked at.
        assert_eq!(walls_within(&fluid, &walls, 0.5, &[0, 1]), vec![0, 2, 3]);
        assert_eq!(walls_within(&fluid, &walls, 0.6, &[0, 1]), vec![0, 1, 2, 3]);
        assert_eq!(walls_within(&fluid, &walls, 0.5, &[0, 1, 2]), vec![0, 3]);
    }

    #[test]
    fn edges_leave_out_self_pairs_and_scale_by_the_radius() {
        let pts = [[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [2.0, 0.0, 0.0]];
        let list = fixed_radius_search(&pts, &pts, 1.0, false).unwrap();
        let e = edges(&list, 1.0, &[0, 1]);
        assert_eq!((e.senders.clone(), e.receivers.clone()), (vec![1, 0], vec![0, 1]));
        let want = [0.3, 0.4, 0.5, -0.3, -0.4, 0.5];
        for (a, b) in e.features.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{:?}", e.features);
        }
        let e = edges(&list, 2.0, &[0, 1]);
        assert!((e.features[2] - 0.25).abs() < 1e-6, "features are relative to R");
    }
}
