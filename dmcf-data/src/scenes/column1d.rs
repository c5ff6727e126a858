//! The 1D standing-liquid family (the paper's §3): columns on two wall particles, or in free fall.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::init::SceneInit;
use super::validate::{bad, draws_gravity, non_negative, ordered, positive, weightless_gravity_range, ParamError};
use crate::sph::SolverConfig;

/// 1D standing liquid: a column of 1–40 particles resting on two boundary particles (or, with
/// `free_fall`, falling without a floor). Scene i has `min_particles + i mod (max − min + 1)`.
///
/// The defaults are the paper's resting columns (g = 10 m/s² down, at rest). The ranges widen
/// them to what the stress suite probes: gravity magnitude per scene (`min_gravity` ..
/// `max_gravity`, gravity ×0 to ×3), the whole column thrown along the axis (`max_throw`, the
/// wall-impact case), and every particle given its own velocity (`max_speed`, the kick case).
///
/// Missing keys take the values of `Column1d::default()`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Column1d {
    pub min_particles: usize,
    pub max_particles: usize,
    pub spacing: f64,
    pub free_fall: bool,
    /// Explicit particle counts: scene i uses `counts[i mod len]` (overrides min/max).
    pub counts: Option<Vec<usize>>,
    /// Gravity magnitude range (pointing −y), m/s², drawn per scene (default 10 for both).
    pub min_gravity: f64,
    pub max_gravity: f64,
    /// The whole column's initial velocity is drawn from ±`max_throw`, m/s (default 0).
    pub max_throw: f64,
    /// Each particle's initial velocity adds a draw from ±`max_speed`, m/s (default 0).
    pub max_speed: f64,
}
impl Default for Column1d {
    fn default() -> Self {
        Column1d {
            min_particles: 1,
            max_particles: 40,
            spacing: 0.005,
            free_fall: false,
            counts: None,
            min_gravity: 10.0,
            max_gravity: 10.0,
            max_throw: 0.0,
            max_speed: 0.0,
        }
    }
}

impl Column1d {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = self;
        positive("column1d", "spacing", c.spacing)?;
        ordered("column1d", "min_particles", c.min_particles as f64, "max_particles", c.max_particles as f64)?;
        if c.counts.as_ref().is_some_and(|v| v.is_empty()) {
            return Err(bad("column1d", "counts", "must not be empty"));
        }
        weightless_gravity_range("column1d", c.min_gravity, c.max_gravity, 0.0)?;
        non_negative("column1d", "max_throw", c.max_throw)?;
        non_negative("column1d", "max_speed", c.max_speed)
    }

    /// Whether gravity differs between scenes.
    pub fn varies_gravity(&self) -> bool {
        draws_gravity(self.min_gravity, self.max_gravity, 0.0)
    }

    /// The initial state of scene `index`, drawn from `rng` (frames `frame_dt` apart).
    pub(super) fn scene(&self, rng: &mut ChaCha8Rng, index: usize, frame_dt: f64) -> SceneInit {
        let c = self;
        let mut solver = SolverConfig::new(1, c.spacing);
        // Draws happen only for non-degenerate ranges, so the default family makes the
        // same scenes as before the ranges existed.
        let g =
            if c.min_gravity < c.max_gravity { rng.gen_range(c.min_gravity..=c.max_gravity) } else { c.min_gravity };
        solver.gravity = [0.0, -g, 0.0];
        solver.viscosity = 0.1;
        solver.max_density_error = 0.01;
        solver.error_norm = crate::sph::dfsph::ErrorNorm::Max;
        solver.boundary_pressure_factor = 2.0;
        let span = c.max_particles.saturating_sub(c.min_particles) + 1;
        let n = match &c.counts {
            Some(counts) if !counts.is_empty() => counts[index % counts.len()],
            _ => c.min_particles + index % span,
        };
        let pos = (0..n).map(|k| [0.0, (k as f64 + 0.5) * c.spacing, 0.0]).collect();
        let (boundary, boundary_normals) = if c.free_fall {
            (Vec::new(), Vec::new())
        } else {
            ((0..2).map(|k| [0.0, -(k as f64 + 0.5) * c.spacing, 0.0]).collect(), vec![[0.0, 1.0, 0.0]; 2])
        };
        let throw = if c.max_throw > 0.0 { rng.gen_range(-c.max_throw..=c.max_throw) } else { 0.0 };
        let vel = (0..n)
            .map(|_| {
                let own = if c.max_speed > 0.0 { rng.gen_range(-c.max_speed..=c.max_speed) } else { 0.0 };
                [0.0, throw + own, 0.0]
            })
            .collect();
        SceneInit { solver, vel, pos, boundary, boundary_normals, frame_dt }
    }
}
