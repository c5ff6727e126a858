//! What a network step sees and returns.

use burn::prelude::*;
use burn::tensor::TensorData;

use crate::graph::GraphTimings;
use crate::neighbors::{NeighborError, Point};

/// The input of one network evaluation, at the predicted state `(x*, v*)`.
pub struct StepInput<'a> {
    /// Fluid positions x* `[N, 3]`, metres (host copy for the neighbour search).
    pub pos_star: &'a [Point],
    /// Fluid velocities v* `[N, 3]`, m/s (a tensor: gradients flow through it in training).
    pub vel_star: Tensor<2>,
    /// Boundary particle positions `[M, 3]`, metres.
    pub boundary: &'a [Point],
    /// Boundary normals `[M, 3]` (unit, into the fluid domain).
    pub normals: &'a [Point],
    /// Gravity, m/s².
    pub gravity: [f32; 3],
    /// Velocities before the current one `[N, 3·(C − 1)]`, m/s, most recent first, for a
    /// network that reads a history (GNS: C velocities); `None`: none kept (GNS then takes every
    /// past velocity as the current one). The other variants ignore it.
    pub history: Option<Tensor<2>>,
    /// The whole scene's mean velocity, fluid box and level-0 centroid when this input is one
    /// process's part of a decomposed scene ([`crate::domain`]); `None`: the input is the
    /// whole scene, and the network takes them from it.
    pub frame: Option<crate::network::frame::SceneFrame>,
}

/// The output of one network evaluation.
pub struct StepOutput {
    /// Position corrections Δx `[N, 3]`, metres.
    pub correction: Tensor<2>,
    /// Per fluid particle: fluid neighbours within r0 at x*, self included (the loss weight).
    pub fluid_neighbors: Vec<u32>,
    /// Points per hierarchy level (level 0 = fluid + kept boundary).
    pub level_counts: Vec<usize>,
    /// Levels the step used: all of them unless coarse levels were dropped
    /// ([`crate::network::NetworkConfig::min_level_points`]).
    pub levels_used: usize,
    /// Boundary particles kept by the boundary filter.
    pub boundary_kept: usize,
    pub timings: GraphTimings,
    /// Edges and multiply-adds of the step's convolutions.
    pub work: crate::network::work::Work,
    /// The history the next step reads ([`StepInput::history`]): this step's velocity first.
    /// `None` for networks without one.
    pub next_history: Option<Tensor<2>>,
}

/// Why a network step failed.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error("neighbour search: {0}")]
    Neighbors(#[from] NeighborError),
    #[error("{0}")]
    Input(String),
}

/// `[N, 3]` host points as a tensor.
pub fn points_tensor(points: &[Point], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(flat, [points.len(), 3]), device)
}

/// `[N, C]` tensor `[1, x]` with a ones column first.
pub fn with_ones(x: Tensor<2>) -> Tensor<2> {
    let [n, _] = x.dims();
    let ones = Tensor::ones([n, 1], &x.device());
    Tensor::cat(vec![ones, x], 1)
}

/// Checks sizes and finiteness of the input.
pub fn check_input(input: &StepInput) -> Result<(), NetworkError> {
    let [n, c] = input.vel_star.dims();
    if n != input.pos_star.len() || c != 3 {
        return Err(NetworkError::Input(format!(
            "velocities are [{n}, {c}] but there are {} fluid positions",
            input.pos_star.len()
        )));
    }
    if n == 0 {
        return Err(NetworkError::Input("the scene has no fluid particles".into()));
    }
    if input.boundary.len() != input.normals.len() {
        return Err(NetworkError::Input(format!(
            "{} boundary positions but {} normals",
            input.boundary.len(),
            input.normals.len()
        )));
    }
    if let Some(i) = input.pos_star.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(NetworkError::Input(format!(
            "fluid particle {i} has a non-finite position {:?}",
            input.pos_star[i]
        )));
    }
    Ok(())
}
