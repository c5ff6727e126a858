//! Plane polygons for the 2D obstacles: random star-shaped ones, inside tests, nearest edges.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A random star-shaped polygon around `centre` (vertices counter-clockwise, radii in
/// `[0.6, 1] · r`).
pub(super) fn random_polygon(rng: &mut ChaCha8Rng, centre: [f64; 2], r: f64) -> Vec<[f64; 2]> {
    let k = rng.gen_range(3..=7);
    let phase = rng.gen_range(0.0..std::f64::consts::TAU);
    (0..k)
        .map(|i| {
            let a = phase + (i as f64 + rng.gen_range(-0.3..0.3)) * std::f64::consts::TAU / k as f64;
            let rr = rng.gen_range(0.6..1.0) * r;
            [centre[0] + rr * a.cos(), centre[1] + rr * a.sin()]
        })
        .collect()
}

/// Even-odd point-in-polygon test.
pub(super) fn inside_polygon(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]) {
            inside = !inside;
        }
    }
    inside
}

/// Distance to the nearest edge and that edge's outward unit normal (counter-clockwise polygon).
pub(super) fn nearest_edge(p: [f64; 2], poly: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let mut best = (f64::INFINITY, [0.0, 1.0]);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let len2 = (e[0] * e[0] + e[1] * e[1]).max(1e-18);
        let t = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / len2).clamp(0.0, 1.0);
        let q = [a[0] + t * e[0] - p[0], a[1] + t * e[1] - p[1]];
        let d = (q[0] * q[0] + q[1] * q[1]).sqrt();
        if d < best.0 {
            let len = len2.sqrt();
            best = (d, [e[1] / len, -e[0] / len]);
        }
    }
    best
}
