//! The k-d tree candidate finder (kiddo): a tree over only the axes on which the points differ,
//! so a 1D or 2D scene is searched in 1D or 2D.

use kiddo::ImmutableKdTree;
use kiddo::SquaredEuclidean;

use super::error::NeighborError;
use super::points::Point;

/// A k-d tree over the `K` axes `axes` of the data points only.
pub(super) struct AxisTree<const K: usize> {
    tree: ImmutableKdTree<f32, K>,
    axes: [usize; K],
}

impl<const K: usize> AxisTree<K> {
    pub(super) fn new(data: &[Point], axes: [usize; K]) -> Result<Self, NeighborError> {
        let pts: Vec<[f32; K]> = data.iter().map(|p| axes.map(|a| p[a])).collect();
        let tree = ImmutableKdTree::new_from_slice(&pts).map_err(|e| NeighborError::Tree(format!("{e:?}")))?;
        Ok(AxisTree { tree, axes })
    }

    /// Appends to `out` every data point within `r2` of `x` (in the tree's own arithmetic).
    fn find(&self, x: &Point, r2: f32, out: &mut Vec<u32>) {
        let q = self.axes.map(|a| x[a]);
        // The visitor form: no result vector per query.
        self.tree.query(&q).within::<SquaredEuclidean<f32>>(r2).unsorted().visit(|n| out.push(n.item));
    }
}

/// Candidate finder over the non-flat axes (none: every point is a candidate).
pub(super) enum Finder {
    All(u32),
    D1(AxisTree<1>),
    D2(AxisTree<2>),
    D3(AxisTree<3>),
}

impl Finder {
    pub(super) fn find(&self, x: &Point, r2: f32, out: &mut Vec<u32>) {
        match self {
            Finder::All(m) => out.extend(0..*m),
            Finder::D1(t) => t.find(x, r2, out),
            Finder::D2(t) => t.find(x, r2, out),
            Finder::D3(t) => t.find(x, r2, out),
        }
    }
}
