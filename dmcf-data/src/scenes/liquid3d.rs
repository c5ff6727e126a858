//! 3D liquid (Liquid3d-like): one to three fluid boxes with random velocities in a box.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::init::SceneInit;
use super::validate::{bad, draws_gravity, non_negative, positive, weightless_gravity_range, ParamError};
use crate::sph::scene::{box_boundary, lattice_block};
use crate::sph::SolverConfig;

/// 3D liquid (Liquid3d-like): 1–3 fluid boxes with random initial velocity in a box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Liquid3d {
    /// Particle radius, metres (spacing = 2 × radius).
    pub particle_radius: f64,
    pub box_size: [f64; 3],
    pub max_bodies: usize,
    pub max_speed: f64,
    pub viscosity: f64,
    /// Floor tiles along x and z (scale-up scenes): the box is `tiles[0] · box_size[0]` by
    /// `tiles[1] · box_size[2]` with the same height, and every tile draws its own bodies as a
    /// one-tile scene would, with no walls between tiles. `[1, 1]` (the default) is the plain
    /// family; tile (0, 0) always draws exactly its bodies.
    pub tiles: [usize; 2],
    /// Largest tilt of gravity away from −y, degrees, about a horizontal axis drawn uniformly
    /// per scene (0, the default: straight down, as in Liquid3d).
    pub max_gravity_angle: f64,
    /// Gravity magnitude range, m/s² (default 9.81 for both: fixed gravity).
    pub min_gravity: f64,
    pub max_gravity: f64,
    /// A velocity added to every body's random one (each axis drawn from ±`max_speed`), m/s:
    /// `[0, 2, 0]` throws the fluid at the ceiling. The default, zero, changes nothing.
    pub throw: [f64; 3],
}

impl Default for Liquid3d {
    fn default() -> Self {
        Liquid3d {
            particle_radius: 0.025,
            box_size: [1.0, 1.5, 1.0],
            max_bodies: 3,
            max_speed: 1.0,
            viscosity: 0.01,
            tiles: [1, 1],
            max_gravity_angle: 0.0,
            min_gravity: 9.81,
            max_gravity: 9.81,
            throw: [0.0; 3],
        }
    }
}

impl Liquid3d {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = self;
        positive("liquid3d", "particle_radius", c.particle_radius)?;
        for (a, &b) in c.box_size.iter().enumerate() {
            positive("liquid3d", &format!("box_size[{a}]"), b)?;
        }
        non_negative("liquid3d", "max_speed", c.max_speed)?;
        if !c.throw.iter().all(|v| v.is_finite()) {
            return Err(bad("liquid3d", "throw", format!("must be finite, got {:?}", c.throw)));
        }
        if c.tiles.contains(&0) {
            return Err(bad("liquid3d", "tiles", format!("must be at least [1, 1], got {:?}", c.tiles)));
        }
        weightless_gravity_range("liquid3d", c.min_gravity, c.max_gravity, c.max_gravity_angle)
    }

    /// Whether gravity differs between scenes.
    pub fn varies_gravity(&self) -> bool {
        draws_gravity(self.min_gravity, self.max_gravity, self.max_gravity_angle)
    }

    /// The initial state of scene `index`, drawn from `rng` (frames `frame_dt` apart).
    pub(super) fn scene(&self, rng: &mut ChaCha8Rng, _index: usize, frame_dt: f64) -> SceneInit {
        let c = self;
        let d = 2.0 * c.particle_radius;
        let mut solver = SolverConfig::new(3, d);
        solver.viscosity = c.viscosity;
        let active = solver.active_axes();
        let b = c.box_size;
        let whole = [b[0] * c.tiles[0] as f64, b[1], b[2] * c.tiles[1] as f64];
        let (boundary, boundary_normals) = box_boundary([0.0; 3], whole, d, 2, active);
        let mut pos: Vec<[f64; 3]> = Vec::new();
        let mut vel = Vec::new();
        for (tx, tz) in (0..c.tiles[0]).flat_map(|tx| (0..c.tiles[1]).map(move |tz| (tx, tz))) {
            let origin = [tx as f64 * b[0], 0.0, tz as f64 * b[2]];
            // Bodies of one tile overlap only each other: the overlap test looks at this
            // tile's particles (a lattice point is never within 0.75 d of another tile's).
            let first = pos.len();
            for _ in 0..rng.gen_range(1..=c.max_bodies.max(1)) {
                let size: Vec<f64> = (0..3).map(|a| rng.gen_range(0.25..0.6) * b[a]).collect();
                let lo: Vec<f64> = (0..3).map(|a| origin[a] + rng.gen_range(0.0..(b[a] - size[a]).max(1e-6))).collect();
                // No draw at max_speed = 0 (an empty range): the bodies move at `throw`.
                let v: Vec<f64> = (0..3)
                    .map(|a| {
                        let r = if c.max_speed > 0.0 { rng.gen_range(-c.max_speed..c.max_speed) } else { 0.0 };
                        r + c.throw[a]
                    })
                    .collect();
                for p in
                    lattice_block([lo[0], lo[1], lo[2]], [lo[0] + size[0], lo[1] + size[1], lo[2] + size[2]], d, active)
                {
                    let taken = pos[first..].iter().any(|q| (0..3).all(|a| (q[a] - p[a]).abs() < 0.75 * d));
                    if !taken {
                        pos.push(p);
                        vel.push([v[0], v[1], v[2]]);
                    }
                }
            }
        }
        // Drawn after the bodies, so a range leaves the geometry of a fixed-gravity
        // dataset with the same seed unchanged; the default draws nothing.
        if self.varies_gravity() {
            solver.gravity = gravity_3d(rng, c.min_gravity, c.max_gravity, c.max_gravity_angle);
        } else {
            solver.gravity = [0.0, -c.min_gravity, 0.0];
        }
        SceneInit { solver, pos, vel, boundary, boundary_normals, frame_dt }
    }
}

/// A gravity vector of magnitude in `[g_min, g_max]` m/s², tilted from −y by up to
/// `max_angle` degrees about a horizontal axis of uniform azimuth.
fn gravity_3d(rng: &mut ChaCha8Rng, g_min: f64, g_max: f64, max_angle: f64) -> [f64; 3] {
    let g = rng.gen_range(g_min..=g_max);
    let tilt = rng.gen_range(0.0..=max_angle).to_radians();
    let azimuth = rng.gen_range(0.0..std::f64::consts::TAU);
    [g * tilt.sin() * azimuth.cos(), -g * tilt.cos(), g * tilt.sin() * azimuth.sin()]
}
