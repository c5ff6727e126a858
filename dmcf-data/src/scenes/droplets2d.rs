//! 2D droplets: two discs flying at each other, with gravity in a box or weightless without walls.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::init::SceneInit;
use super::validate::{non_negative, ordered, positive, ParamError};
use crate::sph::scene::{box_boundary, lattice_block};
use crate::sph::SolverConfig;

/// 2D droplets: two discs flying at each other, with or without gravity (no walls without it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Droplets2d {
    pub spacing: f64,
    pub min_radius: f64,
    pub max_radius: f64,
    pub speed: f64,
    pub gravity: bool,
}

impl Default for Droplets2d {
    fn default() -> Self {
        Droplets2d { spacing: 0.005, min_radius: 0.03, max_radius: 0.06, speed: 1.0, gravity: true }
    }
}

impl Droplets2d {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = self;
        positive("droplets2d", "spacing", c.spacing)?;
        positive("droplets2d", "min_radius", c.min_radius)?;
        ordered("droplets2d", "min_radius", c.min_radius, "max_radius", c.max_radius)?;
        non_negative("droplets2d", "speed", c.speed)
    }

    /// The initial state of scene `index`, drawn from `rng` (frames `frame_dt` apart).
    pub(super) fn scene(&self, rng: &mut ChaCha8Rng, _index: usize, frame_dt: f64) -> SceneInit {
        let c = self;
        let mut solver = SolverConfig::new(2, c.spacing);
        if !c.gravity {
            solver.gravity = [0.0; 3];
        }
        let active = solver.active_axes();
        let mut pos = Vec::new();
        let mut vel = Vec::new();
        for side in [-1.0f64, 1.0] {
            let r = rng.gen_range(c.min_radius..=c.max_radius);
            let centre = [side * (r + 0.05), 0.3 + rng.gen_range(-0.03..0.03), 0.0];
            let v = [-side * c.speed * rng.gen_range(0.5..1.0), rng.gen_range(-0.2..0.2) * c.speed, 0.0];
            for p in lattice_block(
                [centre[0] - r, centre[1] - r, 0.0],
                [centre[0] + r, centre[1] + r, 0.0],
                c.spacing,
                active,
            ) {
                if (p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) <= r * r {
                    pos.push(p);
                    vel.push(v);
                }
            }
        }
        let (boundary, boundary_normals) = if c.gravity {
            box_boundary([-0.5, 0.0, 0.0], [0.5, 1.0, 0.0], c.spacing, 2, active)
        } else {
            (Vec::new(), Vec::new())
        };
        SceneInit { solver, pos, vel, boundary, boundary_normals, frame_dt }
    }
}
