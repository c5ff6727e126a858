//! The cubic spline SPH kernel in 1D, 2D and 3D, written with the support radius H
//! (`W = 0` for `r ≥ H`; H = 2 particle spacings).

/// Cubic spline kernel of support radius `h` in `dims` dimensions.
#[derive(Debug, Clone, Copy)]
pub struct CubicSpline {
    h: f64,
    sigma: f64,
}

impl CubicSpline {
    pub fn new(h: f64, dims: usize) -> Self {
        let sigma = match dims {
            1 => 4.0 / (3.0 * h),
            2 => 40.0 / (7.0 * std::f64::consts::PI * h * h),
            _ => 8.0 / (std::f64::consts::PI * h * h * h),
        };
        CubicSpline { h, sigma }
    }

    /// Support radius H, metres.
    pub fn support(&self) -> f64 {
        self.h
    }

    /// `W(r)`, 1/m^D.
    #[inline]
    pub fn w(&self, r: f64) -> f64 {
        let q = r / self.h;
        if q <= 0.5 {
            self.sigma * (6.0 * (q * q * q - q * q) + 1.0)
        } else if q < 1.0 {
            let t = 1.0 - q;
            self.sigma * 2.0 * t * t * t
        } else {
            0.0
        }
    }

    /// `∇_i W(x_i − x_j)` for `d = x_i − x_j` at distance `r = |d|`.
    #[inline]
    pub fn grad(&self, d: [f64; 3], r: f64) -> [f64; 3] {
        let q = r / self.h;
        if r <= 1e-12 * self.h || q >= 1.0 {
            return [0.0; 3];
        }
        let dwdq = if q <= 0.5 { 6.0 * (3.0 * q * q - 2.0 * q) } else { -6.0 * (1.0 - q) * (1.0 - q) };
        let s = self.sigma * dwdq / (self.h * r);
        [s * d[0], s * d[1], s * d[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernel integrates to 1 and its gradient is the derivative of W.
    #[test]
    fn normalised_and_consistent() {
        for dims in 1..=3 {
            let k = CubicSpline::new(0.1, dims);
            let n = 200;
            let dx = 2.0 * 0.1 / n as f64;
            let mut sum = 0.0;
            let range = |d: usize| if d < dims { n } else { 1 };
            for i in 0..range(0) {
                for j in 0..range(1) {
                    for l in 0..range(2) {
                        let c = |idx: usize, d: usize| if d < dims { -0.1 + (idx as f64 + 0.5) * dx } else { 0.0 };
                        let (x, y, z) = (c(i, 0), c(j, 1), c(l, 2));
                        sum += k.w((x * x + y * y + z * z).sqrt()) * dx.powi(dims as i32);
                    }
                }
            }
            assert!((sum - 1.0).abs() < 2e-3, "{dims}D integral {sum}");
            let (r, e) = (0.037, 1e-7);
            let g = k.grad([r, 0.0, 0.0], r);
            let fd = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
            assert!((g[0] - fd).abs() < 1e-5 * fd.abs(), "{dims}D gradient {} vs {fd}", g[0]);
        }
    }
}
