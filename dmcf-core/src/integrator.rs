//! The time step around the network (docs/method.md §1): an explicit predictor with the external
//! force only, the learned position correction, and the velocity from the position change.
//!
//! Tensors `[N, 3]`: positions metres, velocities m/s; `dt` seconds; gravity m/s².

use burn::prelude::*;
use burn::tensor::TensorData;
use serde::{Deserialize, Serialize};

use crate::neighbors::Point;

/// Predictor used before the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// `v* = v + dt·g`, `x* = x + dt·v*` (DMCF; docs/method.md §1).
    #[default]
    Euler,
    /// `v* = v + dt·g`, `x* = x + (dt·(v* + v))/2` (DeepLagrangianFluids).
    Trapezoid,
}

/// `[1, 3]` tensor `dt·g`, rounded to f32 first as the references do.
fn dt_gravity(dt: f32, gravity: [f32; 3], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = gravity.iter().map(|g| dt * g).collect();
    Tensor::from_data(TensorData::new(v, [1, 3]), device)
}

impl Integrator {
    /// The predictor `(x*, v*)` from `(x, v)`.
    pub fn predict(self, pos: Tensor<2>, vel: Tensor<2>, dt: f32, gravity: [f32; 3]) -> (Tensor<2>, Tensor<2>) {
        let vel_star = vel.clone() + dt_gravity(dt, gravity, &vel.device());
        let pos_star = match self {
            Integrator::Euler => pos + vel_star.clone().mul_scalar(dt),
            Integrator::Trapezoid => pos + (vel_star.clone() + vel).mul_scalar(dt).div_scalar(2.0),
        };
        (pos_star, vel_star)
    }

    /// The position `x` a predicted state `(x*, v*)` was predicted from (host rows; exact up to
    /// rounding): Euler `x = x* − dt·v*`, trapezoid `x = x* − dt·(2v* − dt·g)/2`.
    pub fn position_before(self, pos_star: &Point, vel_star: &Point, dt: f32, gravity: [f32; 3]) -> Point {
        std::array::from_fn(|a| match self {
            Integrator::Euler => pos_star[a] - dt * vel_star[a],
            Integrator::Trapezoid => pos_star[a] - dt * (2.0 * vel_star[a] - dt * gravity[a]) / 2.0,
        })
    }
}

/// The corrected state: `x' = x* + Δx`, `v' = (x' − x)/dt`.
pub fn correct(pos: Tensor<2>, pos_star: Tensor<2>, correction: Tensor<2>, dt: f32) -> (Tensor<2>, Tensor<2>) {
    let new_pos = pos_star + correction;
    let new_vel = (new_pos.clone() - pos).div_scalar(dt);
    (new_pos, new_vel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::host_f32;

    #[allow(deprecated)]
    fn dev() -> Device {
        Device::ndarray()
    }

    #[test]
    fn free_fall_without_correction_is_exact_kinematics() {
        let d = dev();
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 1.0, 0.0], [1, 3]), &d);
        let v = Tensor::<2>::from_data(TensorData::new(vec![0.5f32, 0.0, 0.0], [1, 3]), &d);
        let (dt, g) = (0.01f32, [0.0, -10.0, 0.0]);
        for integ in [Integrator::Euler, Integrator::Trapezoid] {
            let (xs, vs) = integ.predict(x.clone(), v.clone(), dt, g);
            let zero = Tensor::zeros([1, 3], &d);
            let (x1, v1) = correct(x.clone(), xs.clone(), zero, dt);
            let xs_host = host_f32(xs.clone());
            let (x1, v1, vs) = (host_f32(x1), host_f32(v1), host_f32(vs));
            assert!((vs[1] + 0.1).abs() < 1e-7);
            let want_y = match integ {
                Integrator::Euler => 1.0 - 0.001,
                Integrator::Trapezoid => 1.0 - 0.0005,
            };
            assert!((x1[1] - want_y).abs() < 1e-6, "{integ:?}: {}", x1[1]);
            assert!((x1[0] - 0.005).abs() < 1e-7);
            // v' = (x' − x)/dt reproduces the predictor's velocity for Euler.
            if integ == Integrator::Euler {
                assert!((v1[1] + 0.1).abs() < 1e-4);
            }
            // And the step's start is recovered from the predicted state.
            let before = integ.position_before(&[xs_host[0], xs_host[1], xs_host[2]], &[vs[0], vs[1], vs[2]], dt, g);
            for (a, want) in [0.0f32, 1.0, 0.0].iter().enumerate() {
                assert!((before[a] - want).abs() < 1e-6, "{integ:?}: {before:?}");
            }
        }
    }
}
