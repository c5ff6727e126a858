//! Rotation normalisation for scenes with varying gravity (method.md §5): inputs are rotated so
//! that gravity points to −y (Rodrigues' formula, as DMCF's `align_vector`), outputs back.

use burn::prelude::*;
use burn::tensor::TensorData;

use crate::neighbors::Point;

/// A 3×3 rotation, row-major: `y = R x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation(pub [[f32; 3]; 3]);

impl Rotation {
    pub const IDENTITY: Rotation = Rotation([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    pub fn transpose(&self) -> Rotation {
        let m = self.0;
        Rotation(std::array::from_fn(|i| std::array::from_fn(|j| m[j][i])))
    }

    /// Exactly the identity (rotating by it changes nothing).
    pub fn is_identity(&self) -> bool {
        *self == Rotation::IDENTITY
    }

    pub fn apply(&self, p: &Point) -> Point {
        let m = &self.0;
        std::array::from_fn(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2])
    }
}

/// The rotation R with `R ĝ = −ŷ`. Zero gravity gives the identity; gravity along +y gives −I
/// (DMCF's choice for the antiparallel case).
pub fn rotation_to_minus_y(gravity: [f32; 3]) -> Rotation {
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let g = gravity.map(|v| v as f64);
    let gn = norm(g);
    let identity = Rotation::IDENTITY.0;
    if gn < 1e-9 {
        return Rotation::IDENTITY;
    }
    let a = g.map(|v| v / gn);
    let b = [0.0, -1.0, 0.0];
    let v = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    if norm(v) < 1e-6 {
        let s = if c < 0.0 { -1.0 } else { 1.0 };
        return Rotation(identity.map(|r| r.map(|x| x * s)));
    }
    let vx = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
    let mut r = [[0.0f32; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let vx2: f64 = (0..3).map(|k| vx[i][k] * vx[k][j]).sum();
            let id = if i == j { 1.0 } else { 0.0 };
            r[i][j] = (id + vx[i][j] + vx2 / (1.0 + c)) as f32;
        }
    }
    Rotation(r)
}

/// Rotates host points.
pub fn rotate_points(r: &Rotation, pts: &[Point]) -> Vec<Point> {
    pts.iter().map(|p| r.apply(p)).collect()
}

/// Rotates the rows of `[N, 3]`: `x ↦ R x`, i.e. `X Rᵀ`.
pub fn rotate_tensor(r: &Rotation, x: Tensor<2>) -> Tensor<2> {
    let rt: Vec<f32> = r.transpose().0.iter().flatten().copied().collect();
    let m = Tensor::<2>::from_data(TensorData::new(rt, [3, 3]), &x.device());
    x.matmul(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_maps_to_minus_y_and_rotations_are_orthonormal() {
        for g in [[0.0, -9.81, 0.0], [3.0, -4.0, 0.0], [0.0, 9.81, 0.0], [1.0, 2.0, -3.0], [-9.81, 0.0, 0.0]] {
            let r = rotation_to_minus_y(g);
            let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2] as f32).sqrt();
            let y = r.apply(&g.map(|v| v / n));
            assert!((y[0]).abs() < 1e-6 && (y[1] + 1.0).abs() < 1e-6 && y[2].abs() < 1e-6, "{g:?} → {y:?}");
            let rtr = r.transpose();
            for i in 0..3 {
                let e: Point = std::array::from_fn(|k| if k == i { 1.0 } else { 0.0 });
                let back = rtr.apply(&r.apply(&e));
                for k in 0..3 {
                    assert!((back[k] - e[k]).abs() < 1e-6);
                }
            }
        }
        // 2D gravity keeps the plane z = 0.
        let r = rotation_to_minus_y([3.0, -4.0, 0.0]);
        assert!(r.apply(&[0.3, 0.7, 0.0])[2].abs() < 1e-7);
    }
}
