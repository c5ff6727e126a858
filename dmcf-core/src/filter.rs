//! The continuous filter's geometry: coordinate mapping, filter coordinates, interpolation and
//! window (method.md §3). Small pure functions on one relative position at a time, written to
//! follow Open3D's `ContinuousConv` arithmetic operation for operation, so that our float32
//! results round like theirs.
//!
//! Conventions: a relative position `d = p − x` is `[x, y, z]` in metres; a kernel has shape
//! `[Kz, Ky, Kx]` (Open3D layout), so `d[0]` (x) indexes the *last* kernel axis. A flat cell
//! index is `z·Ky·Kx + y·Kx + x`.

use serde::{Deserialize, Serialize};

use crate::neighbors::Point;

/// How a relative position inside the ball of radius R is mapped into the kernel's cube.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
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
    #[inline]
    fn push(&mut self, cell: usize, weight: f32) {
        // A tap of weight exactly 0 adds exactly 0: dropping it changes no result and skips the
        // unused axes of 1D/2D kernels for free.
        if weight != 0.0 {
            self.cell[self.len] = cell as u32;
            self.weight[self.len] = weight;
            self.len += 1;
        }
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
    pub fn filter_coordinates(&self, d: Point) -> [f32; 3] {
        let inv_extent = 1.0 / self.extent;
        let mut u = match self.mapping {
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
        let size = self.size_xyz();
        for a in 0..3 {
            let k = size[a];
            if self.align_corners {
                u[a] = (u[a] + 0.5) * (k as f32 - 1.0);
            } else {
                u[a] = u[a] * k as f32 + self.offset[a] + (k / 2) as f32;
                if k % 2 == 0 {
                    u[a] -= 0.5;
                }
            }
        }
        u
    }

    /// Interpolation taps of filter coordinates `c` (`[x, y, z]`), each weight times `scale`.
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
                // Truncation toward zero, then clamping, exactly as Open3D's LINEAR mode.
                let i0 = |v: f32, k: usize| (v as i64).clamp(0, k as i64 - 1) as usize;
                let (x0, y0, z0) = (i0(c[0], kx), i0(c[1], ky), i0(c[2], kz));
                let (x1, y1, z1) = ((x0 + 1).min(kx - 1), (y0 + 1).min(ky - 1), (z0 + 1).min(kz - 1));
                let a = (c[0] - x0 as f32).clamp(0.0, 1.0);
                let b = (c[1] - y0 as f32).clamp(0.0, 1.0);
                let g = (c[2] - z0 as f32).clamp(0.0, 1.0);
                let corners = [
                    ((1.0 - a) * (1.0 - b) * (1.0 - g), x0, y0, z0),
                    (a * (1.0 - b) * (1.0 - g), x1, y0, z0),
                    ((1.0 - a) * b * (1.0 - g), x0, y1, z0),
                    (a * b * (1.0 - g), x1, y1, z0),
                    ((1.0 - a) * (1.0 - b) * g, x0, y0, z1),
                    (a * (1.0 - b) * g, x1, y0, z1),
                    ((1.0 - a) * b * g, x0, y1, z1),
                    (a * b * g, x1, y1, z1),
                ];
                for (w, x, y, z) in corners {
                    taps.push(flat(x, y, z), w * scale);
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
    #[inline]
    pub fn taps(&self, d: Point, scale: f32) -> Taps {
        self.taps_at(self.filter_coordinates(d), scale)
    }
}

/// Volume-preserving ball → cube map on `[-1, 1]³` (Open3D's sphere→cylinder→cube).
pub fn ball_to_cube_volume_preserving(u: [f32; 3]) -> [f32; 3] {
    let [mut x, mut y, mut z] = u;
    // Sphere → cylinder (axis z).
    let sq_norm = x * x + y * y + z * z;
    let norm = sq_norm.sqrt();
    if sq_norm < 1e-12 {
        x = 0.0;
        y = 0.0;
        z = 0.0;
    } else if 1.25 * z * z > x * x + y * y {
        let s = (3.0 * norm / (norm + z.abs())).sqrt();
        x *= s;
        y *= s;
        z = norm.copysign(z);
    } else {
        let s = norm / (x * x + y * y).sqrt();
        x *= s;
        y *= s;
        z *= 1.5;
    }
    // Cylinder → cube.
    let sq_norm_xy = x * x + y * y;
    let norm_xy = sq_norm_xy.sqrt();
    const FOUR_OVER_PI: f32 = (4.0 / std::f64::consts::PI) as f32;
    if sq_norm_xy < 1e-12 {
        x = 0.0;
        y = 0.0;
    } else if y.abs() <= x.abs() {
        let t = norm_xy.copysign(x);
        y = t * FOUR_OVER_PI * (y / x).atan();
        x = t;
    } else {
        let t = norm_xy.copysign(y);
        x = t * FOUR_OVER_PI * (x / y).atan();
        y = t;
    }
    [x, y, z]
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
