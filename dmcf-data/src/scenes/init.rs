//! What every scene family makes: an initial state ready for the solver.

use crate::sph::SolverConfig;

/// An initial state ready for the solver.
#[derive(Debug, Clone)]
pub struct SceneInit {
    pub solver: SolverConfig,
    pub pos: Vec<[f64; 3]>,
    pub vel: Vec<[f64; 3]>,
    pub boundary: Vec<[f64; 3]>,
    pub boundary_normals: Vec<[f64; 3]>,
    /// Time between stored frames, seconds.
    pub frame_dt: f64,
}
