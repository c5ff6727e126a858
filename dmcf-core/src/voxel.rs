//! Voxel resampling of a point set: the coarse levels of the hierarchy (docs/method.md §5).
//!
//! O(N) replacement of farthest-point sampling, as DMCF's `grid_pos`: relative to the centroid c
//! (`centralize`), each point p gives two cells, `floor((p − c)/v − h)` and `floor((p − c)/v + h)`
//! (hysteresis h = 0.1 cell: a point near a cell border marks both sides, so the sample set does
//! not flicker as particles cross borders), and each of those marks the `2^D` lattice nodes
//! `cell + {0, 1}^D` (D = active axes; `pad` widens this to `{−pad … 1 + pad}`). The samples are
//! the distinct nodes, `node · v + c`, in order of first occurrence. An axis with voxel size 0
//! (below 1e-5) is collapsed onto the centroid.

use std::collections::HashMap;

use crate::neighbors::Point;

/// Settings of [`voxel_sample`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelGrid {
    /// Voxel edge per axis, metres (0 collapses the axis).
    pub voxel: [f32; 3],
    /// Hysteresis in cells.
    pub hysteresis: f32,
    /// Lattice relative to the centroid (DMCF `centralize`); otherwise nodes sit at cell centres.
    pub centralize: bool,
    /// Extra nodes on each side.
    pub pad: i32,
}

/// Voxel sizes below this collapse the axis (DMCF's threshold).
pub const MIN_VOXEL: f32 = 1e-5;

/// The centroid of `points` (accumulated in f64, rounded to f32).
pub fn centroid(points: &[Point]) -> Point {
    let mut s = [0.0f64; 3];
    for p in points {
        for a in 0..3 {
            s[a] += p[a] as f64;
        }
    }
    let n = points.len().max(1) as f64;
    [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
}

/// Resamples `points` `[N, 3]` (metres) onto the lattice of `grid`; returns the sample points
/// `[M, 3]`. Empty input gives an empty set.
pub fn voxel_sample(points: &[Point], grid: &VoxelGrid) -> Vec<Point> {
    let centre = if grid.centralize { centroid(points) } else { [0.0; 3] };
    voxel_sample_about(points, grid, centre)
}

/// [`voxel_sample`] with the lattice about `centre` (used with `centralize`; the centroid of a
/// whole scene of which `points` are a part, see [`crate::network::frame`]).
pub fn voxel_sample_about(points: &[Point], grid: &VoxelGrid, centre: Point) -> Vec<Point> {
    if points.is_empty() {
        return Vec::new();
    }
    let active: [bool; 3] = std::array::from_fn(|a| grid.voxel[a] >= MIN_VOXEL);
    let div: [f32; 3] = std::array::from_fn(|a| grid.voxel[a].max(MIN_VOXEL));
    let hyst: [f32; 3] = std::array::from_fn(|a| if active[a] { grid.hysteresis } else { 0.0 });
    let range = |a: usize| if active[a] { -grid.pad..=1 + grid.pad } else { 0..=0 };
    let offsets: Vec<[i64; 3]> = range(0)
        .flat_map(|x| range(1).flat_map(move |y| range(2).map(move |z| [x as i64, y as i64, z as i64])))
        .collect();

    let cell = |p: &Point, sign: f32| -> [i64; 3] {
        std::array::from_fn(|a| {
            let rel = if grid.centralize { p[a] - centre[a] } else { p[a] };
            (rel / div[a] + sign * hyst[a]).floor() as i64
        })
    };
    let mut seen: HashMap<[i64; 3], ()> = HashMap::with_capacity(points.len() * 2);
    let mut nodes: Vec<[i64; 3]> = Vec::new();
    // DMCF lists all "−h" cells first, then all "+h" cells.
    for sign in [-1.0f32, 1.0] {
        for p in points {
            let c = cell(p, sign);
            for o in &offsets {
                let node = [c[0] + o[0], c[1] + o[1], c[2] + o[2]];
                if seen.insert(node, ()).is_none() {
                    nodes.push(node);
                }
            }
        }
    }
    nodes
        .into_iter()
        .map(|n| {
            std::array::from_fn(|a| {
                let v = grid.voxel[a];
                if grid.centralize {
                    n[a] as f32 * v + centre[a]
                } else {
                    n[a] as f32 * v + v / 2.0
                }
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{rng, uniform};

    fn grid(v: [f32; 3]) -> VoxelGrid {
        VoxelGrid { voxel: v, hysteresis: 0.1, centralize: true, pad: 0 }
    }

    #[test]
    fn single_point_gives_the_corners_of_its_cell() {
        let s = voxel_sample(&[[0.3, 0.7, 0.0]], &grid([0.1, 0.1, 0.0]));
        // The centroid is the point: cells floor(∓0.1) = (−1, −1) and (0, 0), each marking
        // its 4 corners; they share (0, 0).
        assert_eq!(s.len(), 7);
        for p in &s {
            assert_eq!(p[2], 0.0);
        }
    }

    #[test]
    fn samples_cover_every_point_within_one_voxel() {
        let mut r = rng(3);
        for dims in 1..=3 {
            let pts = uniform(&mut r, 500, dims, 1.0);
            let mut v = [0.0; 3];
            for &a in crate::testing::active_axes(dims) {
                v[a] = 0.07;
            }
            let s = voxel_sample(&pts, &grid(v));
            assert!(!s.is_empty());
            for p in &pts {
                let near = s.iter().any(|q| (0..3).all(|a| (p[a] - q[a]).abs() <= v[a] + 1e-6));
                assert!(near, "{dims}D: point {p:?} has no sample within one voxel");
            }
            // No duplicates.
            let mut keys: Vec<_> = s.iter().map(|q| q.map(f32::to_bits)).collect();
            keys.sort_unstable();
            keys.dedup();
            assert_eq!(keys.len(), s.len());
        }
    }

    #[test]
    fn translation_moves_the_samples() {
        let mut r = rng(4);
        let pts = uniform(&mut r, 300, 3, 1.0);
        let g = grid([0.1; 3]);
        let a = voxel_sample(&pts, &g);
        let shift = [0.25f32, -0.5, 0.125];
        let moved: Vec<Point> = pts.iter().map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]).collect();
        let b = voxel_sample(&moved, &g);
        assert_eq!(a.len(), b.len(), "the centred lattice moves with the points");
        for (p, q) in a.iter().zip(&b) {
            for k in 0..3 {
                assert!((p[k] + shift[k] - q[k]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn empty_input_gives_no_samples() {
        assert!(voxel_sample(&[], &grid([0.1; 3])).is_empty());
    }
}
