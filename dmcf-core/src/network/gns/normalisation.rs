//! GNS's input and output normalisation (Sanchez-Gonzalez et al. 2020, §2.1): velocities enter
//! and accelerations leave the network as `(q − mean) / std` per axis, with the statistics of the
//! training data. They are fixed before training and stored with the weights (a checkpoint
//! carries them), but never trained: the network reads them detached.

use burn::module::Param;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::neighbors::Point;

/// Per-axis statistics: velocities (m/s) and the accelerations beyond gravity (m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Statistics {
    pub velocity_mean: [f32; 3],
    pub velocity_std: [f32; 3],
    pub acceleration_mean: [f32; 3],
    pub acceleration_std: [f32; 3],
}

impl Default for Statistics {
    /// Mean 0 and std 1: no normalisation.
    fn default() -> Self {
        Statistics {
            velocity_mean: [0.0; 3],
            velocity_std: [1.0; 3],
            acceleration_mean: [0.0; 3],
            acceleration_std: [1.0; 3],
        }
    }
}

/// Sums for [`Statistics`], scene by scene.
#[derive(Debug, Clone, Default)]
pub struct StatisticsSums {
    vel: [Moments; 3],
    acc: [Moments; 3],
}

#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: f64,
    sum: f64,
    sum2: f64,
}

impl Moments {
    fn add(&mut self, x: f64) {
        self.n += 1.0;
        self.sum += x;
        self.sum2 += x * x;
    }

    /// Mean and standard deviation; a spread below 1e-8 (an axis nothing moves on) is taken
    /// as 1, so that the axis is passed through unscaled.
    fn mean_std(&self) -> (f32, f32) {
        if self.n == 0.0 {
            return (0.0, 1.0);
        }
        let mean = self.sum / self.n;
        let var = (self.sum2 / self.n - mean * mean).max(0.0);
        let std = var.sqrt();
        (mean as f32, if std < 1e-8 { 1.0 } else { std as f32 })
    }
}

impl StatisticsSums {
    /// Adds a scene: `pos[k]`, `vel[k]` are frame k's `[N, 3]` rows, `dt` seconds apart, under
    /// `gravity`. The acceleration of frame k is `(x_{k+1} − 2 x_k + x_{k−1}) / dt² − g`.
    pub fn add_scene(&mut self, pos: &[&[Point]], vel: &[&[Point]], dt: f32, gravity: [f32; 3]) {
        for frame in vel {
            for v in frame.iter() {
                for a in 0..3 {
                    self.vel[a].add(v[a] as f64);
                }
            }
        }
        let dt2 = (dt as f64) * (dt as f64);
        for k in 1..pos.len().saturating_sub(1) {
            let (prev, here, next) = (pos[k - 1], pos[k], pos[k + 1]);
            if prev.len() != here.len() || next.len() != here.len() {
                continue;
            }
            for i in 0..here.len() {
                for a in 0..3 {
                    let acc = (next[i][a] as f64 - 2.0 * here[i][a] as f64 + prev[i][a] as f64) / dt2;
                    self.acc[a].add(acc - gravity[a] as f64);
                }
            }
        }
    }

    pub fn statistics(&self) -> Statistics {
        let mut s = Statistics::default();
        for a in 0..3 {
            (s.velocity_mean[a], s.velocity_std[a]) = self.vel[a].mean_std();
            (s.acceleration_mean[a], s.acceleration_std[a]) = self.acc[a].mean_std();
        }
        s
    }
}

/// The statistics as module state `[3]` each, saved and loaded with the weights.
#[derive(Module, Debug)]
pub struct Normalisation {
    pub velocity_mean: Param<Tensor<1>>,
    pub velocity_std: Param<Tensor<1>>,
    pub acceleration_mean: Param<Tensor<1>>,
    pub acceleration_std: Param<Tensor<1>>,
}

fn fixed(v: [f32; 3], device: &Device) -> Param<Tensor<1>> {
    Param::from_tensor(Tensor::from_floats(v, device))
}

impl Normalisation {
    pub fn new(s: &Statistics, device: &Device) -> Self {
        Normalisation {
            velocity_mean: fixed(s.velocity_mean, device),
            velocity_std: fixed(s.velocity_std, device),
            acceleration_mean: fixed(s.acceleration_mean, device),
            acceleration_std: fixed(s.acceleration_std, device),
        }
    }

    /// The statistics on the host.
    pub fn statistics(&self) -> Statistics {
        let host = |p: &Param<Tensor<1>>| {
            let v = crate::device::host_f32(p.val().detach());
            [v[0], v[1], v[2]]
        };
        Statistics {
            velocity_mean: host(&self.velocity_mean),
            velocity_std: host(&self.velocity_std),
            acceleration_mean: host(&self.acceleration_mean),
            acceleration_std: host(&self.acceleration_std),
        }
    }

    /// `[N, 3] → [N, 3]`: `(v − mean) / std`.
    pub fn velocities(&self, v: Tensor<2>) -> Tensor<2> {
        let mean = self.velocity_mean.val().detach().unsqueeze::<2>();
        let std = self.velocity_std.val().detach().unsqueeze::<2>();
        (v - mean) / std
    }

    /// `[N, 3] → [N, 3]`: the network's normalised output as an acceleration, `a · std + mean`.
    pub fn acceleration(&self, a: Tensor<2>) -> Tensor<2> {
        let mean = self.acceleration_mean.val().detach().unsqueeze::<2>();
        let std = self.acceleration_std.val().detach().unsqueeze::<2>();
        a * std + mean
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_free_fall_are_zero_acceleration_beyond_gravity() {
        // Two particles falling under g, moving at 1 and 3 m/s along x: the acceleration beyond
        // gravity is 0, the velocities have mean 2 and std 1 on x, and z never moves (its std
        // is taken as 1).
        let (dt, g) = (0.01f32, [0.0, -10.0, 0.0]);
        let frames: Vec<(Vec<Point>, Vec<Point>)> = (0..5)
            .map(|k| {
                let t = k as f32 * dt;
                let y = -5.0 * t * t;
                let vy = -10.0 * t;
                (vec![[t, y, 0.0], [3.0 * t, y, 0.0]], vec![[1.0, vy, 0.0], [3.0, vy, 0.0]])
            })
            .collect();
        let pos: Vec<&[Point]> = frames.iter().map(|f| f.0.as_slice()).collect();
        let vel: Vec<&[Point]> = frames.iter().map(|f| f.1.as_slice()).collect();
        let mut sums = StatisticsSums::default();
        sums.add_scene(&pos, &vel, dt, g);
        let s = sums.statistics();
        assert!((s.velocity_mean[0] - 2.0).abs() < 1e-6 && (s.velocity_std[0] - 1.0).abs() < 1e-6, "{s:?}");
        assert_eq!((s.velocity_mean[2], s.velocity_std[2]), (0.0, 1.0));
        for a in 0..3 {
            assert!(s.acceleration_mean[a].abs() < 1e-2, "{s:?}");
        }
        assert_eq!(s.acceleration_std[2], 1.0);
    }

    #[test]
    fn normalisation_round_trips() {
        #[allow(deprecated)]
        let d = Device::ndarray();
        let s = Statistics {
            velocity_mean: [1.0, 2.0, 0.0],
            velocity_std: [2.0, 4.0, 1.0],
            acceleration_mean: [0.5, -1.0, 0.0],
            acceleration_std: [3.0, 3.0, 1.0],
        };
        let n = Normalisation::new(&s, &d);
        assert_eq!(n.statistics(), s);
        let v = Tensor::<2>::from_floats([[3.0, 6.0, 7.0]], &d);
        assert_eq!(crate::device::host_f32(n.velocities(v)), vec![1.0, 1.0, 7.0]);
        let a = Tensor::<2>::from_floats([[1.0, 1.0, 1.0]], &d);
        assert_eq!(crate::device::host_f32(n.acceleration(a)), vec![3.5, 2.0, 1.0]);
    }
}
