//! The point type every part of the neighbour search shares, and its bounding box. It depends
//! on nothing else, so the k-d tree search and the cell grid can both use it.

/// A point position, metres. Unused dimensions are 0.
pub type Point = [f32; 3];

/// Componentwise bounding box `(min, max)` of `points` (`(+∞, −∞)` when empty).
pub fn bbox(points: &[Point]) -> (Point, Point) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}
