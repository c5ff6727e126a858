//! Slabs of space along one axis, one per process: slab k is `[cut_{k−1}, cut_k)` (the first
//! and last are open to −∞ and +∞, so every point has exactly one owner).

use crate::neighbors::Point;

/// A split of space into slabs along `axis`.
#[derive(Debug, Clone, PartialEq)]
pub struct Slabs {
    /// The axis across which the slabs are cut (0 = x).
    pub axis: usize,
    /// The `parts − 1` cut coordinates, ascending, metres.
    pub cuts: Vec<f32>,
}

impl Slabs {
    /// `parts` slabs across the widest of `axes` of `points`, with equally many points in each
    /// (cuts at the coordinate quantiles; points on a cut go to the upper slab).
    pub fn balanced(points: &[Point], axes: &[usize], parts: usize) -> Slabs {
        let (lo, hi) = crate::neighbors::bbox(points);
        let axis = axes.iter().copied().max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
        let mut x: Vec<f32> = points.iter().map(|p| p[axis]).filter(|v| v.is_finite()).collect();
        x.sort_by(f32::total_cmp);
        let parts = parts.max(1);
        let cuts =
            (1..parts).map(|k| if x.is_empty() { 0.0 } else { x[(k * x.len() / parts).min(x.len() - 1)] }).collect();
        Slabs { axis, cuts }
    }

    /// Number of slabs.
    pub fn parts(&self) -> usize {
        self.cuts.len() + 1
    }

    /// The slab that owns `p`.
    pub fn owner(&self, p: &Point) -> usize {
        self.cuts.partition_point(|&c| c <= p[self.axis])
    }

    /// Lower and upper bound of slab `part` along the axis.
    pub fn bounds(&self, part: usize) -> (f32, f32) {
        let lo = if part == 0 { f32::NEG_INFINITY } else { self.cuts[part - 1] };
        let hi = self.cuts.get(part).copied().unwrap_or(f32::INFINITY);
        (lo, hi)
    }

    /// Whether `p` lies in slab `part` widened by `halo` on both sides.
    pub fn near(&self, part: usize, p: &Point, halo: f32) -> bool {
        let (lo, hi) = self.bounds(part);
        p[self.axis] >= lo - halo && p[self.axis] < hi + halo
    }

    /// Whether `p` (owned by `part`) is in any other slab widened by `halo`: what `part`
    /// sends to the others.
    pub fn needed_elsewhere(&self, part: usize, p: &Point, halo: f32) -> bool {
        let (lo, hi) = self.bounds(part);
        let x = p[self.axis];
        self.owner(p) != part || (part > 0 && x < lo + halo) || (part + 1 < self.parts() && x >= hi - halo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{rng, uniform};

    #[test]
    fn balanced_slabs_split_the_points_evenly_across_the_widest_axis() {
        let mut r = rng(1);
        let pts: Vec<Point> = uniform(&mut r, 1000, 3, 1.0).iter().map(|p| [p[0] * 0.5, p[1] * 3.0, p[2]]).collect();
        let s = Slabs::balanced(&pts, &[0, 1, 2], 4);
        assert_eq!((s.axis, s.parts()), (1, 4));
        let mut n = [0; 4];
        pts.iter().for_each(|p| n[s.owner(p)] += 1);
        assert_eq!(n, [250; 4]);
    }

    /// A point is sent to exactly the slabs whose widened range holds it (and its owner's).
    #[test]
    fn what_a_slab_sends_is_what_the_others_need() {
        let mut r = rng(2);
        let pts = uniform(&mut r, 2000, 2, 1.0);
        let s = Slabs { axis: 0, cuts: vec![0.2, 0.25, 0.7] };
        let halo = 0.1;
        for p in &pts {
            let own = s.owner(p);
            assert!(s.near(own, p, 0.0));
            let others = (0..4).filter(|&k| k != own && s.near(k, p, halo)).count();
            assert_eq!(s.needed_elsewhere(own, p, halo), others > 0, "{p:?}");
            for k in 0..4 {
                if k != own && s.near(k, p, halo) {
                    assert!(s.needed_elsewhere(own, p, halo));
                }
            }
        }
    }
}
