//! The loss of one training sample (docs/method.md §6): a warm-up of at most W steps with the
//! current model and no gradients, stopped early when the max-density error is above its
//! bound and rising; then T steps unrolled with gradients, each compared with its
//! ground-truth frame. The trainer calls [`unroll`] for every batch element, and the tests
//! against the original's training-step fixtures call it the same way.

use anyhow::{Context, Result};
use burn::prelude::*;
use dmcf_core::simulator::{first_non_finite, host_points, step_with_history, tensor_points, Scene};
use dmcf_core::Network;
use dmcf_core::Point;
use dmcf_data::metrics::max_density_deviation;
use serde::{Deserialize, Serialize};

use crate::train::loss::frame_loss;

/// Which ground-truth frames the warm-up's density test and the unrolled steps are compared
/// with (`[train] warmup_targets`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
///
/// The default is the original's: an A/B of the two on the 1D column (two seeds each,
/// docs/parity.md) did not show the other rule better.
pub enum WarmupTargets {
    /// The frames the model's state has reached: after w warm-up steps, unrolled step t
    /// (0-based) is compared with frame `start + w + t + 1`, and warm-up step p's prediction
    /// with frame `start + p + 1`.
    After,
    /// The original DMCF code (`pipelines/simulator.py` `train`): warm-up step p's prediction
    /// is tested against frame `start + p`; a warm-up that stops early at p keeps the state
    /// before that step and returns p, but one that runs its W steps returns W − 1, so each
    /// unrolled step is then compared with the frame one step before its own.
    #[default]
    Dmcf,
}

/// The loss `fac · mean_i exp(−s·c_i) · (|x_i − y_i|² + 1e-9)^γ` of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossTerms {
    /// `fac`.
    pub factor: f64,
    /// `s`, per neighbour.
    pub neighbor_scale: f64,
    /// `γ`.
    pub gamma: f64,
}

/// How one sample is unrolled.
#[derive(Debug, Clone)]
pub struct UnrollSettings<'a> {
    /// Warm-up steps W at most.
    pub warmup: usize,
    /// The warm-up stops when the max-density error is above this and rising.
    pub max_density_error: f64,
    /// Radius of the density test, metres (r0).
    pub density_radius: f32,
    /// Loss weight of each unrolled step (T = its length ≥ 1); the sample's loss is the
    /// weighted sum divided by the sum of the weights.
    pub weights: &'a [f64],
    pub loss: LossTerms,
    pub targets: WarmupTargets,
}

/// One unrolled step. Its tensors keep the autodiff graph; the host copies are taken only when
/// asked for (the trainer never does), so the hot path reads nothing back per step.
#[derive(Debug, Clone)]
pub struct UnrolledStep {
    /// Offset of the ground-truth frame it was compared with, from the start frame.
    pub target: usize,
    /// `[N, 3]` predicted positions, metres, with the autodiff graph back to the parameters
    /// (the loss of another weighting can be taken on it).
    pub pred: Tensor<2>,
    /// `[1]`: the frame's loss before its weight.
    pub frame_loss: Tensor<1>,
    /// The loss weights' neighbour counts `c_i` (fluid neighbours within r0 at x*, self
    /// included).
    pub fluid_neighbors: Vec<u32>,
    /// Points per hierarchy level.
    pub level_counts: Vec<usize>,
}

impl UnrolledStep {
    /// `[N, 3]` predicted positions on the host, metres.
    pub fn pos(&self) -> Vec<Point> {
        host_points(self.pred.clone().detach())
    }

    /// The frame's loss before its weight.
    pub fn loss(&self) -> f64 {
        dmcf_core::device::host_f32(self.frame_loss.clone().detach())[0] as f64
    }
}

/// The state a sample starts from: positions (metres) and velocities (m/s) `[N, 3]`, and for a
/// network that reads past velocities (GNS) the `C − 1` before `vel`, `[N, 3·(C − 1)]` row-major,
/// most recent first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct State {
    pub pos: Vec<Point>,
    pub vel: Vec<Point>,
    pub history: Option<Vec<f32>>,
}

impl State {
    /// A state without a history.
    pub fn new(pos: Vec<Point>, vel: Vec<Point>) -> Self {
        State { pos, vel, history: None }
    }

    fn history_tensor(&self, device: &Device) -> Option<Tensor<2>> {
        self.history.as_ref().map(|h| {
            let n = self.pos.len();
            Tensor::from_data(burn::tensor::TensorData::new(h.clone(), [n, h.len() / n.max(1)]), device)
        })
    }
}

/// A sample's loss with what led to it.
pub struct Unrolled {
    /// `[1]`: the weighted mean of the unrolled steps' losses, with the autodiff graph.
    pub loss: Tensor<1>,
    /// Warm-up steps taken (the model's state advanced this many frames before the unroll).
    pub warm: usize,
    pub steps: Vec<UnrolledStep>,
}

/// The loss of one sample through `model`, starting from the ground-truth state `start` of the
/// start frame. `truth(k)` is the ground-truth positions `k` frames after the start;
/// `inference` (the model without autodiff) runs the warm-up; `perturb` changes the state the
/// unroll starts from (after the warm-up: the positions' jitter, the velocities' noise). `label`
/// names the sample in errors.
#[allow(clippy::too_many_arguments)]
pub fn unroll(
    model: &Network,
    inference: &Network,
    scene: &Scene,
    start: State,
    truth: &dyn Fn(usize) -> Vec<Point>,
    perturb: impl FnOnce(&mut State),
    s: &UnrollSettings,
    label: &str,
) -> Result<Unrolled> {
    anyhow::ensure!(!s.weights.is_empty(), "{label}: the unroll needs at least one step (T ≥ 1)");
    let mut state = start;
    let dev_inner = model.device();
    let dev = dev_inner.clone().autodiff();

    // Warm-up without gradients.
    let mut warm = 0;
    let mut returned = 0;
    let mut last_err = f64::INFINITY;
    for p in 0..s.warmup {
        let st = step_with_history(
            inference,
            scene,
            tensor_points(&state.pos, &dev_inner),
            tensor_points(&state.vel, &dev_inner),
            state.history_tensor(&dev_inner),
            p,
        )
        .with_context(|| format!("warm-up of {label} at step {p}"))?;
        let next = host_points(st.pos);
        let compared = match s.targets {
            WarmupTargets::After => p + 1,
            WarmupTargets::Dmcf => p,
        };
        let err = max_density_deviation(&next, &truth(compared), &scene.boundary, s.density_radius);
        let rising = err > s.max_density_error && err > last_err;
        returned = p;
        if rising && s.targets == WarmupTargets::Dmcf {
            // The original breaks before taking the state: it stays at p steps, returned p.
            break;
        }
        state.pos = next;
        state.vel = host_points(st.vel);
        state.history = st.output.next_history.map(dmcf_core::device::host_f32);
        warm = p + 1;
        if rising {
            break;
        }
        last_err = err;
    }
    let first_target = match s.targets {
        WarmupTargets::After => warm + 1,
        WarmupTargets::Dmcf => returned + 1,
    };

    perturb(&mut state);

    // T steps with gradients.
    let mut p = tensor_points(&state.pos, &dev);
    let mut v = tensor_points(&state.vel, &dev);
    let mut h = state.history_tensor(&dev);
    let mut total: Option<Tensor<1>> = None;
    let mut steps = Vec::with_capacity(s.weights.len());
    for (t, &w) in s.weights.iter().enumerate() {
        let target = first_target + t;
        let st = step_with_history(model, scene, p, v, h, t).with_context(|| format!("{label}: unrolled step {t}"))?;
        let y = tensor_points(&truth(target), &dev);
        let l = frame_loss(
            st.pos.clone(),
            y,
            &st.output.fluid_neighbors,
            s.loss.factor,
            s.loss.neighbor_scale,
            s.loss.gamma,
        );
        steps.push(UnrolledStep {
            target,
            pred: st.pos.clone(),
            frame_loss: l.clone(),
            fluid_neighbors: st.output.fluid_neighbors.clone(),
            level_counts: st.output.level_counts.clone(),
        });
        let l = l.mul_scalar(w);
        total = Some(match total {
            Some(a) => a + l,
            None => l,
        });
        p = st.pos;
        v = st.vel;
        h = st.output.next_history;
    }
    let wsum: f64 = s.weights.iter().sum();
    let loss = total.expect("T ≥ 1").div_scalar(wsum);
    let value = dmcf_core::device::host_f32(loss.clone().detach())[0];
    if !value.is_finite() {
        let last = steps.last().expect("T ≥ 1").pos();
        let particle = first_non_finite(&last).map(|i| format!("particle {i}")).unwrap_or("no particle".into());
        anyhow::bail!("non-finite loss on {label} ({particle} non-finite)");
    }
    Ok(Unrolled { loss, warm, steps })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmcf_core::network::{NetworkConfig, Preset};

    fn settings(weights: &[f64], warmup: usize, targets: WarmupTargets, max_density_error: f64) -> UnrollSettings<'_> {
        UnrollSettings {
            warmup,
            max_density_error,
            density_radius: 0.01,
            weights,
            loss: LossTerms { factor: 1.0, neighbor_scale: 0.0, gamma: 0.5 },
            targets,
        }
    }

    /// A 1D column at rest on its floor, and ground truth "frames" that are the start moved up
    /// by `k` mm at frame k: which frame each unrolled step was compared with shows in the
    /// targets, and the two rules differ exactly as documented.
    #[test]
    fn warm_up_targets_follow_each_rule() {
        #[allow(deprecated)]
        let dev = Device::ndarray().autodiff();
        let cfg = NetworkConfig::preset(Preset::Column1d);
        let net = Network::init_seeded(&cfg, &dev, 3);
        let inference = net.valid();
        let pos: Vec<Point> = (0..20).map(|i| [0.0, 0.005 + 0.005 * i as f32, 0.0]).collect();
        let vel = vec![[0.0; 3]; pos.len()];
        let boundary: Vec<Point> = (0..5).map(|i| [0.0, -0.005 * i as f32, 0.0]).collect();
        let scene = Scene { normals: vec![[0.0, 1.0, 0.0]; boundary.len()], boundary, gravity: cfg.gravity };
        let start = pos.clone();
        let truth = move |k: usize| start.iter().map(|p| [p[0], p[1] + 1e-3 * k as f32, p[2]]).collect();
        let weights = [1.0, 1.0];
        let run = |warmup: usize, targets: WarmupTargets, max_density_error: f64| {
            let s = settings(&weights, warmup, targets, max_density_error);
            let start = State::new(pos.clone(), vel.clone());
            let u = unroll(&net, &inference, &scene, start, &truth, |_| {}, &s, "column").unwrap();
            (u.warm, u.steps.iter().map(|s| s.target).collect::<Vec<_>>())
        };
        // No warm-up: both rules compare step t with frame t + 1.
        assert_eq!(run(0, WarmupTargets::After, 1e9), (0, vec![1, 2]));
        assert_eq!(run(0, WarmupTargets::Dmcf, 1e9), (0, vec![1, 2]));
        // A warm-up that runs its 3 steps: ours compares with frames 4, 5; the original with
        // the frames before them (its returned count is 2).
        assert_eq!(run(3, WarmupTargets::After, 1e9), (3, vec![4, 5]));
        assert_eq!(run(3, WarmupTargets::Dmcf, 1e9), (3, vec![3, 4]));
    }

    #[test]
    fn an_empty_unroll_is_an_error() {
        #[allow(deprecated)]
        let dev = Device::ndarray().autodiff();
        let cfg = NetworkConfig::preset(Preset::Column1d);
        let net = Network::init_seeded(&cfg, &dev, 3);
        let s = settings(&[], 0, WarmupTargets::After, 0.1);
        let e = unroll(
            &net,
            &net.valid(),
            &Scene::default(),
            State::new(vec![[0.0; 3]], vec![[0.0; 3]]),
            &|_| vec![],
            |_| {},
            &s,
            "x",
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("T ≥ 1"), "{e}");
    }
}
