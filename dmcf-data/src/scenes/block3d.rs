//! A 3D block of a given particle count dropped in a box, for scale tests.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::init::SceneInit;
use super::validate::{bad, non_negative, positive, ParamError};
use crate::sph::scene::{box_boundary, lattice_block};
use crate::sph::SolverConfig;

/// 3D block sized by particle count, dropped in a box (scale tests up to 1M particles).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Block3d {
    pub particles: usize,
    pub particle_radius: f64,
    /// Initial gap above the floor, metres.
    pub drop_height: f64,
}

/// `particles` has no useful default: a config without it gets 0, which [`Block3d::validate`]
/// rejects by name.
impl Default for Block3d {
    fn default() -> Self {
        Block3d { particles: 0, particle_radius: 0.025, drop_height: 0.0 }
    }
}

impl Block3d {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = self;
        positive("block3d", "particle_radius", c.particle_radius)?;
        if c.particles == 0 {
            return Err(bad("block3d", "particles", "must be at least 1"));
        }
        non_negative("block3d", "drop_height", c.drop_height)
    }

    /// The initial state of scene `index`, drawn from `rng` (frames `frame_dt` apart).
    pub(super) fn scene(&self, _rng: &mut ChaCha8Rng, _index: usize, frame_dt: f64) -> SceneInit {
        let c = self;
        let d = 2.0 * c.particle_radius;
        let solver = SolverConfig::new(3, d);
        let active = solver.active_axes();
        let side = (c.particles as f64).cbrt().ceil() as usize;
        let len = side as f64 * d;
        let pos: Vec<[f64; 3]> = lattice_block(
            [len * 0.5, c.drop_height, len * 0.5],
            [len * 1.5, c.drop_height + len, len * 1.5],
            d,
            active,
        )
        .into_iter()
        .take(c.particles)
        .collect();
        let (boundary, boundary_normals) =
            box_boundary([0.0; 3], [2.0 * len, 2.0 * len + c.drop_height, 2.0 * len], d, 2, active);
        let n = pos.len();
        SceneInit { solver, pos, vel: vec![[0.0; 3]; n], boundary, boundary_normals, frame_dt }
    }
}
