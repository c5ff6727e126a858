//! The built-in reference SPH solver that generates ground truth: DFSPH in 1D, 2D and 3D.
pub mod dam_break;
pub mod dfsph;
pub mod grid;
pub mod kernel;
pub mod scene;

pub use dfsph::{Solver, SolverConfig, SolverError, StepStats};
