//! Stepping a scene with a network (docs/method.md §1): predictor, learned correction, velocity
//! update, for K frames, with a fresh [`StepGraph`] per step (neighbour lists shared by the
//! layers of that step).

use burn::prelude::*;
use burn::tensor::TensorData;

use crate::device::host_f32;
use crate::graph::{GraphTimings, StepGraph};
use crate::integrator::correct;
use crate::neighbors::Point;
use crate::network::frame::SceneFrame;
use crate::network::{Network, NetworkError, StepInput, StepOutput};

/// The static part of a scene: boundary particles and gravity.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// `[M, 3]`, metres.
    pub boundary: Vec<Point>,
    /// `[M, 3]` unit normals.
    pub normals: Vec<Point>,
    /// m/s².
    pub gravity: [f32; 3],
}

/// Why a rollout stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("step {step}: {source}")]
    Network { step: usize, source: NetworkError },
    #[error("step {step}: particle {particle} has a non-finite {field} {value:?}")]
    NonFinite { step: usize, particle: usize, field: &'static str, value: [f32; 3] },
}

/// The result of one step.
pub struct Step {
    /// `[N, 3]` new positions (metres) and velocities (m/s), with the autodiff graph if any.
    pub pos: Tensor<2>,
    pub vel: Tensor<2>,
    /// Host copy of the predicted positions x*.
    pub pos_star: Vec<Point>,
    pub output: StepOutput,
    /// Time in the predictor and the velocity update.
    pub integrate: std::time::Duration,
    /// Time copying x* to the host.
    pub host: std::time::Duration,
}

/// Host rows of a `[N, 3]` tensor.
pub fn host_points(t: Tensor<2>) -> Vec<Point> {
    host_f32(t).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// A `[N, 3]` tensor from host rows.
pub fn tensor_points(p: &[Point], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = p.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(flat, [p.len(), 3]), device)
}

/// First non-finite row of `[N, 3]` host data.
pub fn first_non_finite(p: &[Point]) -> Option<usize> {
    p.iter().position(|r| r.iter().any(|v| !v.is_finite()))
}

/// One time step of `network` from `(pos, vel)`; `step` (0-based) only labels errors. A network
/// that reads past velocities (GNS) takes every one as `vel`: see [`step_with_history`].
pub fn step(network: &Network, scene: &Scene, pos: Tensor<2>, vel: Tensor<2>, step: usize) -> Result<Step, SimError> {
    step_with_history(network, scene, pos, vel, None, step)
}

/// [`step`] with the velocities before `vel` (`[N, 3·(C − 1)]`, most recent first; see
/// [`StepInput::history`]); the next step's are `Step::output.next_history`.
pub fn step_with_history(
    network: &Network,
    scene: &Scene,
    pos: Tensor<2>,
    vel: Tensor<2>,
    history: Option<Tensor<2>>,
    step: usize,
) -> Result<Step, SimError> {
    step_with_frame(network, scene, pos, vel, history, step, |_, _| None)
}

/// [`step_with_history`] of one process's part of a decomposed scene ([`crate::domain`]):
/// `frame` is called once with the predicted state (x* host rows, v*), also when it is not
/// finite, and returns what the network reads from the whole scene
/// ([`StepInput::frame`]; `None`: the part is the whole).
pub fn step_with_frame(
    network: &Network,
    scene: &Scene,
    pos: Tensor<2>,
    vel: Tensor<2>,
    history: Option<Tensor<2>>,
    step: usize,
    frame: impl FnOnce(&[Point], &Tensor<2>) -> Option<SceneFrame>,
) -> Result<Step, SimError> {
    let cfg = &network.config;
    if pos.dims()[0] == 0 {
        // Before any tensor op: GPU backends do not all take zero-row tensors.
        return Err(SimError::Network { step, source: NetworkError::Input("the scene has no fluid particles".into()) });
    }
    let device = pos.device();
    let t0 = std::time::Instant::now();
    let (pos_star_t, vel_star) = cfg.integrator.predict(pos.clone(), vel, cfg.dt, scene.gravity);
    let t1 = std::time::Instant::now();
    let pos_star = host_points(pos_star_t.clone().detach());
    let host = t1.elapsed();
    let mut integrate = t1 - t0;
    let frame = frame(&pos_star, &vel_star);
    if let Some(i) = first_non_finite(&pos_star) {
        return Err(SimError::NonFinite { step, particle: i, field: "predicted position", value: pos_star[i] });
    }
    let mut graph = StepGraph::new(&device);
    let input = StepInput {
        pos_star: &pos_star,
        vel_star,
        boundary: &scene.boundary,
        normals: &scene.normals,
        gravity: scene.gravity,
        history,
        frame,
    };
    let output = network.correction(&input, &mut graph).map_err(|source| SimError::Network { step, source })?;
    let t2 = std::time::Instant::now();
    let (pos, vel) = correct(pos, pos_star_t, output.correction.clone(), cfg.dt);
    integrate += t2.elapsed();
    Ok(Step { pos, vel, pos_star, output, integrate, host })
}

/// Per-step timings of a rollout, seconds: neighbour search, stencils (per-query window sums;
/// the taps are computed inside the fused layers),
/// predictor + velocity update, host copies of the state, and the whole step. The network's
/// own time is `total − search − stencils − integrate − host`.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    pub search: f64,
    pub stencils: f64,
    pub integrate: f64,
    pub host: f64,
    pub total: f64,
}

impl StepTimes {
    /// The network's layers (everything but search, stencils, integration and host copies).
    pub fn network(&self) -> f64 {
        (self.total - self.search - self.stencils - self.integrate - self.host).max(0.0)
    }
}

/// Steps a scene for `frames` frames without gradients, calling `each(k, pos, vel)` after step
/// k (1-based) with host data. Stops with the step and particle at the first non-finite value.
pub fn rollout(
    network: &Network,
    scene: &Scene,
    pos0: &[Point],
    vel0: &[Point],
    frames: usize,
    device: &Device,
    mut each: impl FnMut(usize, &[Point], &[Point], &StepOutput),
) -> Result<Vec<StepTimes>, SimError> {
    rollout_while(network, scene, pos0, vel0, frames, device, |k, p, v, out| {
        each(k, p, v, out);
        true
    })
}

/// [`rollout`] that stops early, after the step where `each` returns false.
pub fn rollout_while(
    network: &Network,
    scene: &Scene,
    pos0: &[Point],
    vel0: &[Point],
    frames: usize,
    device: &Device,
    mut each: impl FnMut(usize, &[Point], &[Point], &StepOutput) -> bool,
) -> Result<Vec<StepTimes>, SimError> {
    let mut pos = tensor_points(pos0, device);
    let mut vel = tensor_points(vel0, device);
    let mut history = None;
    let mut times = Vec::with_capacity(frames);
    for k in 0..frames {
        let t0 = std::time::Instant::now();
        let s = step_with_history(network, scene, pos, vel, history, k)?;
        if !crate::device::is_ndarray(device) {
            // A GPU runs the step asynchronously: wait for it here, so that its time counts as
            // the network's and not as the host copy's. (A failure surfaces in the read below.)
            let _ = device.sync();
        }
        let th = std::time::Instant::now();
        let p = host_points(s.pos.clone());
        let v = host_points(s.vel.clone());
        let host = s.host + th.elapsed();
        let GraphTimings { search, stencils } = s.output.timings;
        times.push(StepTimes {
            search: search.as_secs_f64(),
            stencils: stencils.as_secs_f64(),
            integrate: s.integrate.as_secs_f64(),
            host: host.as_secs_f64(),
            total: t0.elapsed().as_secs_f64(),
        });
        if let Some(i) = first_non_finite(&p) {
            return Err(SimError::NonFinite { step: k, particle: i, field: "position", value: p[i] });
        }
        if let Some(i) = first_non_finite(&v) {
            return Err(SimError::NonFinite { step: k, particle: i, field: "velocity", value: v[i] });
        }
        if !each(k + 1, &p, &v, &s.output) {
            break;
        }
        pos = s.pos;
        vel = s.vel;
        history = s.output.next_history;
    }
    Ok(times)
}
