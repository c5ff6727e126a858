//! Rotation normalisation for scenes with varying gravity (docs/method.md §5): inputs are rotated so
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

/// Gravity below this magnitude has no direction to normalise to, m/s².
const NO_GRAVITY: f64 = 1e-9;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The rotation R with `R ĝ = −ŷ`. Zero gravity gives the identity; gravity along +y gives −I
/// (DMCF's choice for the antiparallel case).
pub fn rotation_to_minus_y(gravity: [f32; 3]) -> Rotation {
    let g = gravity.map(|v| v as f64);
    let gn = norm(g);
    let identity = Rotation::IDENTITY.0;
    if gn < NO_GRAVITY {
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

/// The frame rotation normalisation uses without gravity (below 1e-9 m/s²), where gravity gives no
/// direction (`[model] weightless_frame`).
///
/// A network trained with rotation normalisation has only ever seen the wall below it pressed
/// hard; in a weightless scene the fluid hits every wall, and in the world frame the one above
/// (+y) is where DMCF-style 3D models let particles through. Physics without gravity has no
/// preferred orientation, so any frame is as correct as the world's: `velocity` picks the one in
/// which the fluid's mean velocity points to −y, so the wall it is coasting into is "the floor".
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightlessFrame {
    /// The world frame (DMCF's choice: `align_vector` of a zero vector is the identity).
    #[default]
    World,
    /// Mean fluid velocity to −y; the world frame while the fluid moves slower than
    /// [`WEIGHTLESS_MIN_SPEED`].
    Velocity,
}

/// Mean fluid speed below which a weightless scene keeps the world frame, m/s (the direction
/// of a mean velocity this small is rounding noise of the network's corrections).
pub const WEIGHTLESS_MIN_SPEED: f32 = 1e-3;

/// The rotation normalisation of one step: gravity to −y, or, when there is no gravity (below
/// 1e-9 m/s²), the frame of `weightless` (`mean_velocity` is asked for only then, m/s).
pub fn normalising_rotation(
    gravity: [f32; 3],
    weightless: WeightlessFrame,
    mean_velocity: impl FnOnce() -> [f32; 3],
) -> Rotation {
    if norm(gravity.map(|g| g as f64)) >= NO_GRAVITY {
        return rotation_to_minus_y(gravity);
    }
    match weightless {
        WeightlessFrame::World => Rotation::IDENTITY,
        WeightlessFrame::Velocity => {
            let v = mean_velocity();
            if norm(v.map(|c| c as f64)) >= WEIGHTLESS_MIN_SPEED as f64 {
                rotation_to_minus_y(v)
            } else {
                Rotation::IDENTITY
            }
        }
    }
}

/// Mean of the rows of `[N, 3]` (N > 0), read to the host.
pub fn mean_row(x: &Tensor<2>) -> [f32; 3] {
    // Summed in f64 in row order, as the parts of a decomposed scene sum theirs
    // (network::frame), so that one process and several take the same frame.
    let v = crate::device::host_f32(x.clone());
    let mut s = [0.0f64; 3];
    for r in v.chunks_exact(3) {
        for a in 0..3 {
            s[a] += r[a] as f64;
        }
    }
    let n = (v.len() / 3).max(1) as f64;
    [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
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

    /// With gravity, the weightless frame is not consulted; without, `world` is the identity and
    /// `velocity` sends the mean velocity to −y, unless the fluid is slower than the threshold.
    #[test]
    fn weightless_scenes_take_the_frame_they_are_told() {
        let asked = std::cell::Cell::new(false);
        let v = |x: [f32; 3]| {
            asked.set(true);
            x
        };
        for frame in [WeightlessFrame::World, WeightlessFrame::Velocity] {
            asked.set(false);
            let g = [1.0, -2.0, 0.5];
            assert_eq!(normalising_rotation(g, frame, || v([3.0, 0.0, 0.0])), rotation_to_minus_y(g));
            assert!(!asked.get(), "{frame:?}: the velocity was read although gravity gives the frame");
        }
        assert!(normalising_rotation([0.0; 3], WeightlessFrame::World, || v([3.0, 0.0, 0.0])).is_identity());
        for mean in [[0.6, 0.2, -0.3], [0.0, 2.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -0.5, 0.0]] {
            let r = normalising_rotation([0.0; 3], WeightlessFrame::Velocity, || mean);
            let n = (mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]).sqrt();
            let y = r.apply(&mean);
            assert!(y[0].abs() < 1e-6 && (y[1] + n).abs() < 1e-6 && y[2].abs() < 1e-6, "{mean:?} → {y:?}");
        }
        let slow = [0.5 * WEIGHTLESS_MIN_SPEED, 0.0, 0.0];
        assert!(normalising_rotation([0.0; 3], WeightlessFrame::Velocity, || slow).is_identity());
    }

    #[test]
    #[allow(deprecated)]
    fn mean_row_is_the_column_mean() {
        let device = Device::ndarray();
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 2.0, 3.0, 3.0, -2.0, 5.0], [2, 3]), &device);
        assert_eq!(mean_row(&x), [2.0, 0.0, 4.0]);
    }
}
