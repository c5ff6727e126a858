//! 2D obstacle scenes (WBC-SPH-like): fluid rectangles and random polygonal obstacles in a box.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::init::SceneInit;
use super::polygon::{inside_polygon, nearest_edge, random_polygon};
use super::validate::{draws_gravity, gravity_range, positive, ParamError};
use crate::sph::scene::{box_boundary, lattice_block};
use crate::sph::SolverConfig;

/// 2D obstacle scenes (WBC-SPH-like): fluid rectangles and random polygonal obstacles in a
/// box, gravity direction and strength varied per scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Obstacles2d {
    pub spacing: f64,
    /// Box side, metres.
    pub box_size: f64,
    pub max_obstacles: usize,
    /// Largest deviation of gravity from −y, degrees.
    pub max_gravity_angle: f64,
    /// Gravity magnitude range, m/s².
    pub min_gravity: f64,
    pub max_gravity: f64,
}

impl Default for Obstacles2d {
    fn default() -> Self {
        Obstacles2d {
            spacing: 0.005,
            box_size: 0.5,
            max_obstacles: 3,
            max_gravity_angle: 30.0,
            min_gravity: 5.0,
            max_gravity: 15.0,
        }
    }
}

impl Obstacles2d {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = self;
        positive("obstacles2d", "spacing", c.spacing)?;
        positive("obstacles2d", "box_size", c.box_size)?;
        positive("obstacles2d", "min_gravity", c.min_gravity)?;
        gravity_range("obstacles2d", c.min_gravity, c.max_gravity, c.max_gravity_angle)
    }

    /// Whether gravity differs between scenes.
    pub fn varies_gravity(&self) -> bool {
        draws_gravity(self.min_gravity, self.max_gravity, self.max_gravity_angle)
    }

    /// The initial state of scene `index`, drawn from `rng` (frames `frame_dt` apart).
    pub(super) fn scene(&self, rng: &mut ChaCha8Rng, _index: usize, frame_dt: f64) -> SceneInit {
        let c = self;
        let mut solver = SolverConfig::new(2, c.spacing);
        let angle = rng.gen_range(-c.max_gravity_angle..=c.max_gravity_angle).to_radians();
        let g = rng.gen_range(c.min_gravity..=c.max_gravity);
        solver.gravity = [g * angle.sin(), -g * angle.cos(), 0.0];
        let active = solver.active_axes();
        let s = c.box_size;
        let (mut boundary, mut normals) = box_boundary([0.0; 3], [s, s, 0.0], c.spacing, 2, active);
        // Obstacles: random star-shaped polygons (3–7 vertices), sampled as solid lattice
        // regions whose normals point out of the nearest edge.
        let mut obstacles: Vec<Vec<[f64; 2]>> = Vec::new();
        for _ in 0..rng.gen_range(0..=c.max_obstacles) {
            let r = rng.gen_range(0.06..0.15) * s;
            let centre = [rng.gen_range(r..s - r), rng.gen_range(0.15 * s..0.5 * s)];
            let poly = random_polygon(rng, centre, r);
            for p in lattice_block(
                [centre[0] - r, centre[1] - r, 0.0],
                [centre[0] + r, centre[1] + r, 0.0],
                c.spacing,
                active,
            ) {
                if inside_polygon([p[0], p[1]], &poly) {
                    let (_, n) = nearest_edge([p[0], p[1]], &poly);
                    boundary.push(p);
                    normals.push([n[0], n[1], 0.0]);
                }
            }
            obstacles.push(poly);
        }
        // Fluid: one or two rectangles in the upper part, off the obstacles.
        let mut pos = Vec::new();
        for _ in 0..rng.gen_range(1..=2) {
            let w = rng.gen_range(0.2..0.4) * s;
            let h = rng.gen_range(0.15..0.3) * s;
            let x0 = rng.gen_range(0.0..s - w);
            let y0 = rng.gen_range(0.55 * s..(s - h).max(0.56 * s));
            for p in lattice_block([x0, y0, 0.0], [x0 + w, (y0 + h).min(s), 0.0], c.spacing, active) {
                let inside_obstacle = obstacles
                    .iter()
                    .any(|o| inside_polygon([p[0], p[1]], o) || nearest_edge([p[0], p[1]], o).0 < c.spacing);
                let taken = pos
                    .iter()
                    .any(|q: &[f64; 3]| (q[0] - p[0]).abs() < 0.5 * c.spacing && (q[1] - p[1]).abs() < 0.5 * c.spacing);
                if !inside_obstacle && !taken {
                    pos.push(p);
                }
            }
        }
        let n = pos.len();
        SceneInit { solver, pos, vel: vec![[0.0; 3]; n], boundary, boundary_normals: normals, frame_dt }
    }
}
