//! The continuous filter's geometry: coordinate mapping, filter coordinates, interpolation and
//! window (docs/method.md §3). Small pure functions on one relative position at a time, written to
//! follow Open3D's `ContinuousConv` arithmetic operation for operation, so that our float32
//! results round like theirs.
//!
//! Conventions: a relative position `d = p − x` is `[x, y, z]` in metres; a kernel has shape
//! `[Kz, Ky, Kx]` (Open3D layout), so `d[0]` (x) indexes the *last* kernel axis. A flat cell
//! index is `z·Ky·Kx + y·Kx + x`.

use serde::{Deserialize, Serialize};

use crate::neighbors::Point;

/// How a relative position inside the ball of radius R is mapped into the kernel's cube.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CoordinateMapping {
    /// Volume-preserving ball → cylinder → cube mapping (used by DLF and DMCF).
    #[default]
    BallToCubeVolumePreserving,
    /// Radial stretching of the ball onto the cube.
    BallToCubeRadial,
    /// No mapping: the filter is a cube of edge `extent`.
    Identity,
}

/// How kernel values between cell centres are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Trilinear, with filter coordinates clamped into the kernel.
    #[default]
    Linear,
    /// Trilinear with a zero border outside the kernel.
    LinearBorder,
    /// The nearest cell (round half away from zero, clamped).
    NearestNeighbor,
}

/// Importance of a neighbour as a function of `q = |d|² / R²`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// `clamp((1 − q)³, 0, 1)`: the CConv window of DLF/DMCF.
    #[default]
    Poly6,
    /// `(1 − √q)²`, evaluated as `1 − 2√q + q` like DMCF: the ASCC window.
    Peak,
    /// All neighbours weigh 1.
    None,
}

impl Window {
    /// The window value at `q = |d|² / R²`.
    #[inline]
    pub fn eval(self, q: f32) -> f32 {
        match self {
            Window::Poly6 => {
                let t = 1.0 - q;
                (t * t * t).clamp(0.0, 1.0)
            }
            Window::Peak => 1.0 - 2.0 * q.sqrt() + q,
            Window::None => 1.0,
        }
    }
}

/// Everything that decides the interpolation weights of a filter, independent of channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterGeometry {
    /// Kernel size `[Kz, Ky, Kx]`; a 2D problem uses `[1, K, K]`, a 1D one `[1, K, 1]`.
    pub kernel_size: [usize; 3],
    /// Edge length of the filter's bounding box, metres (`2R` for the ball mappings).
    pub extent: f32,
    pub mapping: CoordinateMapping,
    pub interpolation: Interpolation,
    /// Voxel centres of the outer cells lie on the filter boundary (true) or the cell borders do.
    pub align_corners: bool,
    /// Offset of the filter centre in cell units (only used without `align_corners`).
    pub offset: [f32; 3],
}

/// Up to 8 interpolation taps `(flat cell index, weight)` of one relative position.
#[derive(Debug, Clone, Copy, Default)]
pub struct Taps {
    pub len: usize,
    pub cell: [u32; 8],
    pub weight: [f32; 8],
}

impl Taps {
    #[inline(always)]
    fn push(&mut self, cell: usize, weight: f32) {
        // A tap of weight exactly 0 adds exactly 0: dropping it changes no result. Written
        // branch-free (the slot is overwritten by the next tap when dropped).
        self.cell[self.len] = cell as u32;
        self.weight[self.len] = weight;
        self.len += (weight != 0.0) as usize;
    }

    /// The taps as `(cell, weight)` pairs.
    pub fn iter(&self) -> impl Iterator<Item = (u32, f32)> + '_ {
        self.cell[..self.len].iter().copied().zip(self.weight[..self.len].iter().copied())
    }
}

impl FilterGeometry {
    /// The geometry of a filter over the ball of search radius `radius` (extent `2R`).
    pub fn of_ball(
        kernel_size: [usize; 3],
        radius: f32,
        mapping: CoordinateMapping,
        interpolation: Interpolation,
        align_corners: bool,
        offset: [f32; 3],
    ) -> Self {
        FilterGeometry { kernel_size, extent: 2.0 * radius, mapping, interpolation, align_corners, offset }
    }

    /// Number of kernel cells `Kz·Ky·Kx`.
    pub fn volume(&self) -> usize {
        self.kernel_size.iter().product()
    }

    /// Kernel size in `[Kx, Ky, Kz]` order, matching the components of a relative position.
    fn size_xyz(&self) -> [usize; 3] {
        [self.kernel_size[2], self.kernel_size[1], self.kernel_size[0]]
    }

    /// Filter coordinates (continuous cell coordinates, `[x, y, z]`) of relative position `d`.
    #[inline(always)]
    pub fn filter_coordinates(&self, d: Point) -> [f32; 3] {
        let inv_extent = 1.0 / self.extent;
        let u = match self.mapping {
            CoordinateMapping::BallToCubeVolumePreserving => {
                let s = 2.0 * inv_extent;
                let u = ball_to_cube_volume_preserving([d[0] * s, d[1] * s, d[2] * s]);
                [u[0] * 0.5, u[1] * 0.5, u[2] * 0.5]
            }
            CoordinateMapping::BallToCubeRadial => {
                let s = 2.0 * inv_extent;
                ball_to_cube_radial([d[0] * s, d[1] * s, d[2] * s])
            }
            CoordinateMapping::Identity => [d[0] * inv_extent, d[1] * inv_extent, d[2] * inv_extent],
        };
        let c = self.cube_to_cells::<1>([[u[0]], [u[1]], [u[2]]]);
        [c[0][0], c[1][0], c[2][0]]
    }

    /// Cube coordinates `[-0.5, 0.5]` (per axis, `L` lanes) → continuous cell coordinates.
    #[inline(always)]
    fn cube_to_cells<const L: usize>(&self, mut u: [[f32; L]; 3]) -> [[f32; L]; 3] {
        let size = self.size_xyz();
        for a in 0..3 {
            let k = size[a];
            for v in u[a].iter_mut() {
                if self.align_corners {
                    *v = (*v + 0.5) * (k as f32 - 1.0);
                } else {
                    *v = *v * k as f32 + self.offset[a] + (k / 2) as f32;
                    if k % 2 == 0 {
                        *v -= 0.5;
                    }
                }
            }
        }
        u
    }

    /// Taps of [`LANES`] relative positions at once (`scale`: each one's window). Volume-
    /// preserving mapping with linear interpolation, the layers' default, runs lane-parallel
    /// (vectorised); other geometries fall back to [`FilterGeometry::taps`] per lane. Either way
    /// each lane's taps equal `taps(d[l], scale[l])` bit for bit (zero weights are kept here).
    #[inline(always)]
    pub fn taps_batch(&self, d: &[Point; LANES], scale: &[f32; LANES]) -> TapBatch {
        let mut out = TapBatch { corners: 0, cell: [[0; LANES]; 8], weight: [[0.0; LANES]; 8] };
        if self.mapping == CoordinateMapping::BallToCubeVolumePreserving && self.interpolation == Interpolation::Linear
        {
            // Plain loops rather than closures: everything here must inline into callers
            // compiled with wider vector instructions.
            let s = 2.0 * (1.0 / self.extent);
            let mut scaled = [[0.0f32; LANES]; 3];
            for l in 0..LANES {
                for a in 0..3 {
                    scaled[a][l] = d[l][a] * s;
                }
            }
            let mut u = vp_map::<LANES>(scaled[0], scaled[1], scaled[2]);
            for axis in u.iter_mut() {
                for v in axis.iter_mut() {
                    *v *= 0.5;
                }
            }
            let c = self.cube_to_cells(u);
            let [kx, ky, kz] = self.size_xyz();
            let (xs, wx, nx) = linear_axis(c[0], kx);
            let (ys, wy, ny) = linear_axis(c[1], ky);
            let (zs, wz, nz) = linear_axis(c[2], kz);
            for dz in 0..nz {
                for dy in 0..ny {
                    for dx in 0..nx {
                        let t = out.corners;
                        for l in 0..LANES {
                            out.cell[t][l] = (zs[dz][l] * ky as u32 + ys[dy][l]) * kx as u32 + xs[dx][l];
                            // Same product order as Open3D: (wx · wy) · wz.
                            out.weight[t][l] = wx[dx][l] * wy[dy][l] * wz[dz][l] * scale[l];
                        }
                        out.corners += 1;
                    }
                }
            }
        } else {
            out.corners = 8;
            for l in 0..LANES {
                let t = self.taps(d[l], scale[l]);
                for c in 0..t.len {
                    out.cell[c][l] = t.cell[c];
                    out.weight[c][l] = t.weight[c];
                }
            }
        }
        out
    }

    /// Interpolation taps of filter coordinates `c` (`[x, y, z]`), each weight times `scale`.
    #[inline(always)]
    pub fn taps_at(&self, c: [f32; 3], scale: f32) -> Taps {
        let [kx, ky, kz] = self.size_xyz();
        let flat = |x: usize, y: usize, z: usize| (z * ky + y) * kx + x;
        let mut taps = Taps::default();
        match self.interpolation {
            Interpolation::NearestNeighbor => {
                let idx = |v: f32, k: usize| (v.round() as i64).clamp(0, k as i64 - 1) as usize;
                taps.push(flat(idx(c[0], kx), idx(c[1], ky), idx(c[2], kz)), scale);
            }
            Interpolation::Linear => {
                let (xs, wx, nx) = linear_axis([c[0]], kx);
                let (ys, wy, ny) = linear_axis([c[1]], ky);
                let (zs, wz, nz) = linear_axis([c[2]], kz);
                for dz in 0..nz {
                    for dy in 0..ny {
                        for dx in 0..nx {
                            // Same product order as Open3D: (wx · wy) · wz.
                            let w = wx[dx][0] * wy[dy][0] * wz[dz][0] * scale;
                            taps.push(flat(xs[dx][0] as usize, ys[dy][0] as usize, zs[dz][0] as usize), w);
                        }
                    }
                }
            }
            Interpolation::LinearBorder => {
                let (fx, fy, fz) = (c[0].floor(), c[1].floor(), c[2].floor());
                let (a, b, g) = (c[0] - fx, c[1] - fy, c[2] - fz);
                let (x0, y0, z0) = (fx as i64, fy as i64, fz as i64);
                let inside = |x: i64, y: i64, z: i64| {
                    x >= 0 && y >= 0 && z >= 0 && x < kx as i64 && y < ky as i64 && z < kz as i64
                };
                let corners = [
                    ((1.0 - a) * (1.0 - b) * (1.0 - g), 0, 0, 0),
                    (a * (1.0 - b) * (1.0 - g), 1, 0, 0),
                    ((1.0 - a) * b * (1.0 - g), 0, 1, 0),
                    (a * b * (1.0 - g), 1, 1, 0),
                    ((1.0 - a) * (1.0 - b) * g, 0, 0, 1),
                    (a * (1.0 - b) * g, 1, 0, 1),
                    ((1.0 - a) * b * g, 0, 1, 1),
                    (a * b * g, 1, 1, 1),
                ];
                for (w, dx, dy, dz) in corners {
                    let (x, y, z) = (x0 + dx, y0 + dy, z0 + dz);
                    if inside(x, y, z) {
                        taps.push(flat(x as usize, y as usize, z as usize), w * scale);
                    }
                }
            }
        }
        taps
    }

    /// Interpolation taps of relative position `d`, each weight times `scale` (the window).
    #[inline(always)]
    pub fn taps(&self, d: Point, scale: f32) -> Taps {
        self.taps_at(self.filter_coordinates(d), scale)
    }
}

/// Volume-preserving ball → cube map on `[-1, 1]³` (Open3D's sphere→cylinder→cube).
#[inline(always)]
pub fn ball_to_cube_volume_preserving(u: [f32; 3]) -> [f32; 3] {
    let m = vp_map::<1>([u[0]], [u[1]], [u[2]]);
    [m[0][0], m[1][0], m[2][0]]
}

/// Lanes per [`TapBatch`] (8 f32 = one AVX register).
pub const LANES: usize = 8;

/// Taps of [`LANES`] edges: corner `t` of lane `l` is `(cell[t][l], weight[t][l])`; the first
/// `corners` corners are used (8 in 3D, 4 in 2D, 2 in 1D); weights may be 0.
#[derive(Debug, Clone, Copy)]
pub struct TapBatch {
    pub corners: usize,
    pub cell: [[u32; LANES]; 8],
    pub weight: [[f32; LANES]; 8],
}

/// One axis of linear interpolation on `L` lanes: truncation toward zero, then clamping,
/// exactly as Open3D's LINEAR mode. Returns the two cells, their weights, and how many corners
/// the axis has (an axis of size 1 contributes the factor 1 exactly: its second corner would
/// weigh 0, so it is not iterated and a 2D kernel has 4 corners, a 1D one 2).
#[inline(always)]
fn linear_axis<const L: usize>(v: [f32; L], k: usize) -> ([[u32; L]; 2], [[f32; L]; 2], usize) {
    let mut cells = [[0u32; L]; 2];
    let mut weights = [[0.0f32; L]; 2];
    let last = k as i32 - 1;
    for l in 0..L {
        let i0 = (v[l] as i32).clamp(0, last);
        let t = (v[l] - i0 as f32).clamp(0.0, 1.0);
        cells[0][l] = i0 as u32;
        cells[1][l] = (i0 + 1).min(last) as u32;
        weights[0][l] = 1.0 - t;
        weights[1][l] = t;
    }
    (cells, weights, if k == 1 { 1 } else { 2 })
}

/// `atan(x)` for `|x| ≤ 1` (Cephes `atanf`: one reduction by π/4, a degree-9 odd polynomial;
/// about 2e-7 relative error). Branch-free and odd (`atan(−x) = −atan(x)` exactly), so it runs
/// lane-parallel and keeps the mapping odd.
#[inline(always)]
fn atan_unit(x: f32) -> f32 {
    let ax = x.abs();
    let big = ax > 0.414_213_57; // tan(π/8)
    let r = if big { (ax - 1.0) / (ax + 1.0) } else { ax };
    let z = r * r;
    let p = (((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1) * z * r + r;
    let a = if big { std::f32::consts::FRAC_PI_4 + p } else { p };
    a.copysign(x)
}

/// The volume-preserving map on `L` lanes, written branch-free (both cases computed, one
/// selected) so that it vectorises; the selected case's arithmetic is Open3D's.
#[inline(always)]
fn vp_map<const L: usize>(xs: [f32; L], ys: [f32; L], zs: [f32; L]) -> [[f32; L]; 3] {
    const FOUR_OVER_PI: f32 = (4.0 / std::f64::consts::PI) as f32;
    let mut out = [[0.0f32; L]; 3];
    for l in 0..L {
        let (x, y, z) = (xs[l], ys[l], zs[l]);
        // Sphere → cylinder (axis z).
        let sq_norm = x * x + y * y + z * z;
        let norm = sq_norm.sqrt();
        let sq_xy = x * x + y * y;
        let cap = 1.25 * z * z > sq_xy;
        let s_cap = (3.0 * norm / (norm + z.abs())).sqrt();
        let s_side = norm / sq_xy.sqrt();
        let s = if cap { s_cap } else { s_side };
        let tiny = sq_norm < 1e-12;
        let cx = if tiny { 0.0 } else { x * s };
        let cy = if tiny { 0.0 } else { y * s };
        let cz = if tiny {
            0.0
        } else if cap {
            norm.copysign(z)
        } else {
            z * 1.5
        };
        // Cylinder → cube.
        let sq_norm_xy = cx * cx + cy * cy;
        let norm_xy = sq_norm_xy.sqrt();
        let x_major = cy.abs() <= cx.abs();
        let (num, den) = if x_major { (cy, cx) } else { (cx, cy) };
        let t = norm_xy.copysign(den);
        let bent = t * FOUR_OVER_PI * atan_unit(num / den);
        let flat_xy = sq_norm_xy < 1e-12;
        out[0][l] = if flat_xy {
            0.0
        } else if x_major {
            t
        } else {
            bent
        };
        out[1][l] = if flat_xy {
            0.0
        } else if x_major {
            bent
        } else {
            t
        };
        out[2][l] = cz;
    }
    out
}

/// Radial ball → cube map: `[-1, 1]³` ball onto the cube `[-0.5, 0.5]³`.
pub fn ball_to_cube_radial(u: [f32; 3]) -> [f32; 3] {
    let [x, y, z] = u;
    let radius = (x * x + y * y + z * z).sqrt();
    let abs_max = x.abs().max(y.abs().max(z.abs()));
    if abs_max < 1e-8 {
        return [0.0; 3];
    }
    let s = 0.5 * radius / abs_max;
    [x * s, y * s, z * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geom(mapping: CoordinateMapping, interpolation: Interpolation, k: [usize; 3]) -> FilterGeometry {
        FilterGeometry { kernel_size: k, extent: 2.0, mapping, interpolation, align_corners: true, offset: [0.0; 3] }
    }

    #[test]
    fn volume_preserving_map_is_odd_and_stays_in_the_cube() {
        let mut s = 1u64;
        for _ in 0..10_000 {
            let mut u = [0.0f32; 3];
            for c in u.iter_mut() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                *c = ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0;
            }
            let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            if n > 1.0 {
                continue;
            }
            let a = ball_to_cube_volume_preserving(u);
            let b = ball_to_cube_volume_preserving([-u[0], -u[1], -u[2]]);
            for i in 0..3 {
                assert_eq!(a[i], -b[i], "odd symmetry at {u:?}");
                assert!(a[i].abs() <= 1.0 + 1e-5);
            }
        }
    }

    #[test]
    fn linear_taps_sum_to_one_and_skip_unused_axes() {
        let g = geom(CoordinateMapping::BallToCubeVolumePreserving, Interpolation::Linear, [1, 8, 8]);
        let t = g.taps([0.3, -0.2, 0.0], 1.0);
        assert!(t.len <= 4, "a 2D kernel has at most 4 non-zero taps, got {}", t.len);
        let sum: f32 = t.iter().map(|(_, w)| w).sum();
        assert!((sum - 1.0).abs() < 1e-6);
        let g3 = geom(CoordinateMapping::Identity, Interpolation::Linear, [4, 4, 4]);
        let sum: f32 = g3.taps([0.1, 0.2, -0.3], 1.0).iter().map(|(_, w)| w).sum();
        assert!((sum - 1.0).abs() < 1e-6);
    }

    #[test]
    fn centre_maps_to_kernel_centre() {
        let g = geom(CoordinateMapping::BallToCubeVolumePreserving, Interpolation::Linear, [4, 4, 4]);
        assert_eq!(g.filter_coordinates([0.0; 3]), [1.5, 1.5, 1.5]);
    }

    #[test]
    fn windows() {
        assert_eq!(Window::Poly6.eval(0.0), 1.0);
        assert_eq!(Window::Poly6.eval(1.0), 0.0);
        assert_eq!(Window::Poly6.eval(2.0), 0.0);
        assert!((Window::Peak.eval(0.25) - 0.25).abs() < 1e-7);
        assert_eq!(Window::None.eval(0.7), 1.0);
    }
}
