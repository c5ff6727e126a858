//! Particle sampling of fluid blocks and box walls for the solver.

/// Particle centres on a lattice of spacing `d` filling `[min, max]` along the active axes
/// (centres at `min + (k + ½) d`); inactive axes are 0.
pub fn lattice_block(min: [f64; 3], max: [f64; 3], d: f64, active: [bool; 3]) -> Vec<[f64; 3]> {
    let count = |a: usize| if active[a] { (((max[a] - min[a]) / d) + 1e-9).floor().max(0.0) as usize } else { 1 };
    let (nx, ny, nz) = (count(0), count(1), count(2));
    let coord = |a: usize, k: usize| if active[a] { min[a] + (k as f64 + 0.5) * d } else { 0.0 };
    let mut out = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                out.push([coord(0, i), coord(1, j), coord(2, k)]);
            }
        }
    }
    out
}

/// Boundary particles of the closed box `[min, max]` (the fluid domain): `layers` layers of
/// spacing `d` just outside every face of the active axes, with inward unit normals. In 1D the
/// box is the segment `[min.y, max.y]` with particles below and above it.
pub fn box_boundary(
    min: [f64; 3],
    max: [f64; 3],
    d: f64,
    layers: usize,
    active: [bool; 3],
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let lo: Vec<f64> = (0..3).map(|a| if active[a] { min[a] - layers as f64 * d } else { 0.0 }).collect();
    let hi: Vec<f64> = (0..3).map(|a| if active[a] { max[a] + layers as f64 * d } else { 0.0 }).collect();
    let lattice = lattice_block([lo[0], lo[1], lo[2]], [hi[0], hi[1], hi[2]], d, active);
    let mut pos = Vec::new();
    let mut normals = Vec::new();
    for p in lattice {
        let outside: Vec<usize> = (0..3).filter(|&a| active[a] && (p[a] < min[a] || p[a] > max[a])).collect();
        if outside.is_empty() {
            continue;
        }
        let mut n = [0.0f64; 3];
        for &a in &outside {
            n[a] = if p[a] < min[a] { 1.0 } else { -1.0 };
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        pos.push(p);
        normals.push([n[0] / len, n[1] / len, n[2] / len]);
    }
    (pos, normals)
}
