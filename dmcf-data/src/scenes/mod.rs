//! Scene families (docs/method.md §8): each a seeded, deterministic function from (parameters,
//! scene index) to an initial state — fluid particles, velocities, boundary particles with
//! normals — plus the solver settings it runs with.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::sph::scene::{box_boundary, lattice_block};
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

fn zero() -> f64 {
    0.0
}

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

/// 2D droplets: two discs flying at each other, with or without gravity (no walls without it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Droplets2d {
    #[serde(default = "d2_spacing")]
    pub spacing: f64,
    #[serde(default = "d2_rmin")]
    pub min_radius: f64,
    #[serde(default = "d2_rmax")]
    pub max_radius: f64,
    #[serde(default = "d2_speed")]
    pub speed: f64,
    #[serde(default = "yes")]
    pub gravity: bool,
}
fn d2_spacing() -> f64 {
    0.005
}
fn d2_rmin() -> f64 {
    0.03
}
fn d2_rmax() -> f64 {
    0.06
}
fn d2_speed() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

/// 2D obstacle scenes (WBC-SPH-like): fluid rectangles and random polygonal obstacles in a
/// box, gravity direction and strength varied per scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacles2d {
    #[serde(default = "d2_spacing")]
    pub spacing: f64,
    /// Box side, metres.
    #[serde(default = "o2_box")]
    pub box_size: f64,
    #[serde(default = "o2_obstacles")]
    pub max_obstacles: usize,
    /// Largest deviation of gravity from −y, degrees.
    #[serde(default = "o2_angle")]
    pub max_gravity_angle: f64,
    /// Gravity magnitude range, m/s².
    #[serde(default = "o2_gmin")]
    pub min_gravity: f64,
    #[serde(default = "o2_gmax")]
    pub max_gravity: f64,
}
fn o2_box() -> f64 {
    0.5
}
fn o2_obstacles() -> usize {
    3
}
fn o2_angle() -> f64 {
    30.0
}
fn o2_gmin() -> f64 {
    5.0
}
fn o2_gmax() -> f64 {
    15.0
}

/// 3D liquid (Liquid3d-like): 1–3 fluid boxes with random initial velocity in a box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Liquid3d {
    /// Particle radius, metres (spacing = 2 × radius).
    #[serde(default = "l3_radius")]
    pub particle_radius: f64,
    #[serde(default = "l3_box")]
    pub box_size: [f64; 3],
    #[serde(default = "l3_bodies")]
    pub max_bodies: usize,
    #[serde(default = "l3_speed")]
    pub max_speed: f64,
    #[serde(default = "l3_visc")]
    pub viscosity: f64,
    /// Floor tiles along x and z (scale-up scenes): the box is `tiles[0] · box_size[0]` by
    /// `tiles[1] · box_size[2]` with the same height, and every tile draws its own bodies as a
    /// one-tile scene would, with no walls between tiles. `[1, 1]` (the default) is the plain
    /// family; tile (0, 0) always draws exactly its bodies.
    #[serde(default = "l3_tiles")]
    pub tiles: [usize; 2],
    /// Largest tilt of gravity away from −y, degrees, about a horizontal axis drawn uniformly
    /// per scene (0, the default: straight down, as in Liquid3d).
    #[serde(default = "zero")]
    pub max_gravity_angle: f64,
    /// Gravity magnitude range, m/s² (default 9.81 for both: fixed gravity).
    #[serde(default = "l3_g")]
    pub min_gravity: f64,
    #[serde(default = "l3_g")]
    pub max_gravity: f64,
    /// A velocity added to every body's random one (each axis drawn from ±`max_speed`), m/s:
    /// `[0, 2, 0]` throws the fluid at the ceiling. The default, zero, changes nothing.
    #[serde(default)]
    pub throw: [f64; 3],
}
fn l3_tiles() -> [usize; 2] {
    [1, 1]
}
fn l3_g() -> f64 {
    9.81
}
fn l3_radius() -> f64 {
    0.025
}
fn l3_box() -> [f64; 3] {
    [1.0, 1.5, 1.0]
}
fn l3_bodies() -> usize {
    3
}
fn l3_speed() -> f64 {
    1.0
}
fn l3_visc() -> f64 {
    0.01
}

/// 3D block sized by particle count, dropped in a box (scale tests up to 1M particles).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block3d {
    pub particles: usize,
    #[serde(default = "l3_radius")]
    pub particle_radius: f64,
    /// Initial gap above the floor, metres.
    #[serde(default = "zero")]
    pub drop_height: f64,
}

/// One scene family with its parameters (the TOML section named after the family).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    Column1d(Column1d),
    Droplets2d(Droplets2d),
    Obstacles2d(Obstacles2d),
    Liquid3d(Liquid3d),
    Block3d(Block3d),
}

/// A scene parameter out of range, as `section.key` and why.
fn bad(section: &str, key: &str, why: impl std::fmt::Display) -> String {
    format!("[{section}] {key}: {why}")
}

fn positive(section: &str, key: &str, v: f64) -> Result<(), String> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(section, key, format!("must be positive, got {v}")))
    }
}

fn non_negative(section: &str, key: &str, v: f64) -> Result<(), String> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(section, key, format!("must be ≥ 0, got {v}")))
    }
}

/// The gravity keys shared by the families that draw gravity per scene: the magnitude range
/// in order and the tilt within 0..=180 degrees.
fn gravity_range(section: &str, min: f64, max: f64, max_angle: f64) -> Result<(), String> {
    ordered(section, "min_gravity", min, "max_gravity", max)?;
    if !(0.0..=180.0).contains(&max_angle) {
        return Err(bad(section, "max_gravity_angle", "must be within 0..=180 degrees"));
    }
    Ok(())
}

/// A gravity range that may include zero gravity (the stress suite's gravity ×0): `min ≥ 0`,
/// `max` finite, and the checks of [`gravity_range`].
fn weightless_gravity_range(section: &str, min: f64, max: f64, max_angle: f64) -> Result<(), String> {
    non_negative(section, "min_gravity", min)?;
    if !max.is_finite() {
        return Err(bad(section, "max_gravity", format!("must be finite, got {max}")));
    }
    gravity_range(section, min, max, max_angle)
}

/// Whether a gravity range draws anything: a tilt or a magnitude interval.
fn draws_gravity(min: f64, max: f64, max_angle: f64) -> bool {
    max_angle > 0.0 || min != max
}

fn ordered(section: &str, lo_key: &str, lo: f64, hi_key: &str, hi: f64) -> Result<(), String> {
    if lo <= hi {
        Ok(())
    } else {
        Err(bad(section, lo_key, format!("{lo} exceeds {hi_key} = {hi}")))
    }
}

impl Family {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            Family::Column1d(c) => {
                positive("column1d", "spacing", c.spacing)?;
                ordered("column1d", "min_particles", c.min_particles as f64, "max_particles", c.max_particles as f64)?;
                if c.counts.as_ref().is_some_and(|v| v.is_empty()) {
                    return Err(bad("column1d", "counts", "must not be empty"));
                }
                weightless_gravity_range("column1d", c.min_gravity, c.max_gravity, 0.0)?;
                non_negative("column1d", "max_throw", c.max_throw)?;
                non_negative("column1d", "max_speed", c.max_speed)
            }
            Family::Droplets2d(c) => {
                positive("droplets2d", "spacing", c.spacing)?;
                positive("droplets2d", "min_radius", c.min_radius)?;
                ordered("droplets2d", "min_radius", c.min_radius, "max_radius", c.max_radius)?;
                non_negative("droplets2d", "speed", c.speed)
            }
            Family::Obstacles2d(c) => {
                positive("obstacles2d", "spacing", c.spacing)?;
                positive("obstacles2d", "box_size", c.box_size)?;
                positive("obstacles2d", "min_gravity", c.min_gravity)?;
                gravity_range("obstacles2d", c.min_gravity, c.max_gravity, c.max_gravity_angle)
            }
            Family::Liquid3d(c) => {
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
            Family::Block3d(c) => {
                positive("block3d", "particle_radius", c.particle_radius)?;
                if c.particles == 0 {
                    return Err(bad("block3d", "particles", "must be at least 1"));
                }
                non_negative("block3d", "drop_height", c.drop_height)
            }
        }
    }

    /// Whether gravity differs between the family's scenes (drawn per scene from a range).
    pub fn varies_gravity(&self) -> bool {
        match self {
            Family::Obstacles2d(c) => draws_gravity(c.min_gravity, c.max_gravity, c.max_gravity_angle),
            Family::Liquid3d(c) => draws_gravity(c.min_gravity, c.max_gravity, c.max_gravity_angle),
            Family::Column1d(c) => draws_gravity(c.min_gravity, c.max_gravity, 0.0),
            Family::Droplets2d(_) | Family::Block3d(_) => false,
        }
    }

    /// Spatial dimension of the family's scenes.
    pub fn dims(&self) -> usize {
        match self {
            Family::Column1d(_) => 1,
            Family::Droplets2d(_) | Family::Obstacles2d(_) => 2,
            Family::Liquid3d(_) | Family::Block3d(_) => 3,
        }
    }

    /// Time between stored frames: 0.0025 s in 1D/2D, 0.02 s in 3D.
    pub fn frame_dt(&self) -> f64 {
        if self.dims() == 3 {
            0.02
        } else {
            0.0025
        }
    }

    /// Particle radius (half the spacing), metres.
    pub fn particle_radius(&self) -> f64 {
        match self {
            Family::Column1d(c) => c.spacing / 2.0,
            Family::Droplets2d(c) => c.spacing / 2.0,
            Family::Obstacles2d(c) => c.spacing / 2.0,
            Family::Liquid3d(c) => c.particle_radius,
            Family::Block3d(c) => c.particle_radius,
        }
    }

    /// The initial state of scene `index` of a dataset seeded with `seed`.
    pub fn scene(&self, seed: u64, index: usize) -> SceneInit {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let frame_dt = self.frame_dt();
        match self {
            Family::Column1d(c) => {
                let mut solver = SolverConfig::new(1, c.spacing);
                // Draws happen only for non-degenerate ranges, so the default family makes the
                // same scenes as before the ranges existed.
                let g = if c.min_gravity < c.max_gravity {
                    rng.gen_range(c.min_gravity..=c.max_gravity)
                } else {
                    c.min_gravity
                };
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
            Family::Droplets2d(c) => {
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
            Family::Obstacles2d(c) => {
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
                    let poly = random_polygon(&mut rng, centre, r);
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
                        let taken = pos.iter().any(|q: &[f64; 3]| {
                            (q[0] - p[0]).abs() < 0.5 * c.spacing && (q[1] - p[1]).abs() < 0.5 * c.spacing
                        });
                        if !inside_obstacle && !taken {
                            pos.push(p);
                        }
                    }
                }
                let n = pos.len();
                SceneInit { solver, pos, vel: vec![[0.0; 3]; n], boundary, boundary_normals: normals, frame_dt }
            }
            Family::Liquid3d(c) => {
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
                        let lo: Vec<f64> =
                            (0..3).map(|a| origin[a] + rng.gen_range(0.0..(b[a] - size[a]).max(1e-6))).collect();
                        // No draw at max_speed = 0 (an empty range): the bodies move at `throw`.
                        let v: Vec<f64> = (0..3)
                            .map(|a| {
                                let r = if c.max_speed > 0.0 { rng.gen_range(-c.max_speed..c.max_speed) } else { 0.0 };
                                r + c.throw[a]
                            })
                            .collect();
                        for p in lattice_block(
                            [lo[0], lo[1], lo[2]],
                            [lo[0] + size[0], lo[1] + size[1], lo[2] + size[2]],
                            d,
                            active,
                        ) {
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
                    solver.gravity = gravity_3d(&mut rng, c.min_gravity, c.max_gravity, c.max_gravity_angle);
                } else {
                    solver.gravity = [0.0, -c.min_gravity, 0.0];
                }
                SceneInit { solver, pos, vel, boundary, boundary_normals, frame_dt }
            }
            Family::Block3d(c) => {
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

/// A random star-shaped polygon around `centre` (vertices counter-clockwise, radii in
/// `[0.6, 1] · r`).
fn random_polygon(rng: &mut ChaCha8Rng, centre: [f64; 2], r: f64) -> Vec<[f64; 2]> {
    let k = rng.gen_range(3..=7);
    let phase = rng.gen_range(0.0..std::f64::consts::TAU);
    (0..k)
        .map(|i| {
            let a = phase + (i as f64 + rng.gen_range(-0.3..0.3)) * std::f64::consts::TAU / k as f64;
            let rr = rng.gen_range(0.6..1.0) * r;
            [centre[0] + rr * a.cos(), centre[1] + rr * a.sin()]
        })
        .collect()
}

/// Even-odd point-in-polygon test.
fn inside_polygon(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]) {
            inside = !inside;
        }
    }
    inside
}

/// Distance to the nearest edge and that edge's outward unit normal (counter-clockwise polygon).
fn nearest_edge(p: [f64; 2], poly: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let mut best = (f64::INFINITY, [0.0, 1.0]);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let len2 = (e[0] * e[0] + e[1] * e[1]).max(1e-18);
        let t = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / len2).clamp(0.0, 1.0);
        let q = [a[0] + t * e[0] - p[0], a[1] + t * e[1] - p[1]];
        let d = (q[0] * q[0] + q[1] * q[1]).sqrt();
        if d < best.0 {
            let len = len2.sqrt();
            best = (d, [e[1] / len, -e[0] / len]);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_helpers() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(inside_polygon([0.5, 0.5], &square));
        assert!(!inside_polygon([1.5, 0.5], &square));
        let (d, n) = nearest_edge([0.5, 0.1], &square);
        assert!((d - 0.1).abs() < 1e-12);
        assert_eq!(n, [0.0, -1.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let poly = random_polygon(&mut rng, [0.0, 0.0], 1.0);
        assert!(inside_polygon([0.0, 0.0], &poly));
    }

    #[test]
    fn scenes_are_deterministic_and_distinct() {
        let fam = Family::Obstacles2d(toml::from_str("spacing = 0.01").unwrap());
        let (a, b, c) = (fam.scene(0, 3), fam.scene(0, 3), fam.scene(0, 4));
        assert_eq!(a.pos, b.pos);
        assert_eq!(a.boundary, b.boundary);
        assert_ne!(a.boundary, c.boundary);
        // No fluid particle starts inside an obstacle or a wall.
        for p in &a.pos {
            assert!(p[0] > 0.0 && p[1] > 0.0 && p[0] < 0.5 && p[1] < 0.5);
        }
    }

    #[test]
    fn tiled_liquid3d_scales_the_floor_and_keeps_the_first_tile() {
        let one: Liquid3d = toml::from_str("box_size = [0.4, 0.5, 0.4]\nmax_bodies = 2").unwrap();
        let tiled = Liquid3d { tiles: [3, 2], ..one.clone() };
        let (a, b) = (Family::Liquid3d(one).scene(7, 1), Family::Liquid3d(tiled).scene(7, 1));
        // Tile (0, 0) draws first, from the same stream: its particles are the 1-tile scene's.
        assert_eq!(b.pos[..a.pos.len()], a.pos[..]);
        assert_eq!(b.vel[..a.vel.len()], a.vel[..]);
        assert!(b.pos.len() > 3 * a.pos.len() / 2, "{} vs {}", b.pos.len(), a.pos.len());
        // Every tile holds bodies, all inside the 1.2 × 0.5 × 0.8 m box, and no two particles
        // start closer than a spacing.
        let tile = |p: &[f64; 3]| ((p[0] / 0.4) as usize, (p[2] / 0.4) as usize);
        let mut seen = std::collections::BTreeSet::new();
        for p in &b.pos {
            assert!(p[0] > 0.0 && p[0] < 1.2 && p[1] > 0.0 && p[1] < 0.5 && p[2] > 0.0 && p[2] < 0.8, "{p:?}");
            seen.insert(tile(p));
        }
        assert_eq!(seen.len(), 6);
        let bx = |pts: &[[f64; 3]], a: usize| pts.iter().map(|p| p[a]).fold(f64::MIN, f64::max);
        assert!(
            bx(&b.boundary, 0) > 1.2
                && bx(&b.boundary, 2) > 0.8
                && (bx(&b.boundary, 1) - bx(&a.boundary, 1)).abs() < 1e-12
        );
        let d = 0.05;
        for (i, p) in b.pos.iter().enumerate() {
            for q in &b.pos[i + 1..] {
                assert!((0..3).any(|k| (p[k] - q[k]).abs() >= 0.75 * d), "{p:?} {q:?}");
            }
        }
        assert_eq!(a.solver.gravity, [0.0, -9.81, 0.0]);
        let zero = toml::from_str::<Liquid3d>("tiles = [0, 2]").unwrap();
        let err = Family::Liquid3d(zero).validate().unwrap_err().to_string();
        assert!(err.contains("tiles"), "{err}");
    }

    #[test]
    fn column1d_ranges_keep_the_column_and_stay_in_range() {
        let rest = Column1d::default();
        let wide = Column1d { min_gravity: 0.0, max_gravity: 30.0, max_throw: 1.0, max_speed: 0.5, ..rest.clone() };
        assert!(!Family::Column1d(rest.clone()).varies_gravity() && Family::Column1d(wide.clone()).varies_gravity());
        let (mut gs, mut throws) = (Vec::new(), Vec::new());
        for i in 0..40 {
            let (a, b) = (Family::Column1d(rest.clone()).scene(5, i), Family::Column1d(wide.clone()).scene(5, i));
            // The default is the paper's resting column under g = 10.
            assert_eq!(a.solver.gravity, [0.0, -10.0, 0.0]);
            assert!(a.vel.iter().all(|v| *v == [0.0; 3]));
            assert_eq!(a.pos, b.pos);
            assert_eq!(a.boundary, b.boundary);
            let g = -b.solver.gravity[1];
            assert!((0.0..=30.0).contains(&g) && b.solver.gravity[0] == 0.0, "{:?}", b.solver.gravity);
            gs.push(g);
            let v: Vec<f64> = b.vel.iter().map(|v| v[1]).collect();
            assert!(b.vel.iter().all(|v| v[0] == 0.0 && v[2] == 0.0));
            let (lo, hi) = v.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
            // Common throw within ±1, own speeds within ±0.5 around it.
            assert!(lo >= -1.5 && hi <= 1.5 && hi - lo <= 1.0, "{lo} {hi}");
            throws.push(v.iter().sum::<f64>() / v.len() as f64);
            assert_eq!(b.vel, Family::Column1d(wide.clone()).scene(5, i).vel, "deterministic");
        }
        // The draws cover their ranges.
        let spread =
            |x: &[f64]| x.iter().cloned().fold(f64::MIN, f64::max) - x.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread(&gs) > 20.0 && spread(&throws) > 1.0, "{gs:?} {throws:?}");
        for (key, bad) in [
            ("max_speed", Column1d { max_speed: -1.0, ..rest.clone() }),
            ("max_throw", Column1d { max_throw: f64::NAN, ..rest.clone() }),
            ("min_gravity", Column1d { min_gravity: 20.0, max_gravity: 5.0, ..rest.clone() }),
        ] {
            let err = Family::Column1d(bad).validate().unwrap_err();
            assert!(err.contains(key) && err.contains("column1d"), "{err}");
        }
    }

    #[test]
    fn liquid3d_gravity_range_keeps_the_geometry_and_stays_in_range() {
        let fixed: Liquid3d = toml::from_str("box_size = [0.4, 0.5, 0.4]").unwrap();
        let wide = Liquid3d { min_gravity: 0.0, max_gravity: 30.0, max_gravity_angle: 90.0, ..fixed.clone() };
        let mut tilts = Vec::new();
        for i in 0..40 {
            let (a, b) = (Family::Liquid3d(fixed.clone()).scene(3, i), Family::Liquid3d(wide.clone()).scene(3, i));
            assert_eq!(a.pos, b.pos);
            assert_eq!(a.vel, b.vel);
            assert_eq!(a.solver.gravity, [0.0, -9.81, 0.0]);
            let g = b.solver.gravity;
            let m = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
            assert!((0.0..=30.0 + 1e-9).contains(&m), "{g:?}");
            // Never above the horizontal: the tilt is at most 90°.
            assert!(g[1] <= 1e-12, "{g:?}");
            if m > 1e-9 {
                tilts.push((-g[1] / m).acos().to_degrees());
            }
        }
        assert!(Family::Liquid3d(wide).varies_gravity() && !Family::Liquid3d(fixed).varies_gravity());
        // The draw spreads over the range (not all straight down, not all sideways).
        let (lo, hi) = tilts.iter().fold((f64::MAX, f64::MIN), |(l, h), &t| (l.min(t), h.max(t)));
        assert!(lo < 20.0 && hi > 70.0, "tilts {lo}..{hi}");
        for (key, text) in [
            ("min_gravity", "min_gravity = -1.0"),
            ("min_gravity", "min_gravity = 20.0\nmax_gravity = 10.0"),
            ("max_gravity_angle", "max_gravity_angle = 200.0"),
            ("max_gravity", "max_gravity = nan"),
        ] {
            let err = Family::Liquid3d(toml::from_str(text).unwrap()).validate().unwrap_err();
            assert!(err.contains(key), "{text}: {err}");
        }
    }

    #[test]
    fn liquid3d_throw_adds_to_every_bodys_velocity_and_nothing_else() {
        let plain: Liquid3d =
            toml::from_str("box_size = [0.4, 0.5, 0.4]\nmax_gravity = 0.5\nmin_gravity = 0.0").unwrap();
        let thrown = Liquid3d { throw: [0.5, 2.0, -1.0], ..plain.clone() };
        for i in 0..10 {
            let (a, b) = (Family::Liquid3d(plain.clone()).scene(5, i), Family::Liquid3d(thrown.clone()).scene(5, i));
            assert_eq!(a.pos, b.pos);
            assert_eq!(a.solver.gravity, b.solver.gravity);
            assert_eq!(a.vel.len(), b.vel.len());
            for (u, w) in a.vel.iter().zip(&b.vel) {
                for k in 0..3 {
                    assert!((w[k] - u[k] - thrown.throw[k]).abs() < 1e-12, "{u:?} {w:?}");
                }
            }
        }
        // max_speed = 0: every body moves at exactly `throw` (no empty-range draw).
        let still = Liquid3d { max_speed: 0.0, ..thrown.clone() };
        let s = Family::Liquid3d(still).scene(5, 0);
        assert!(!s.vel.is_empty() && s.vel.iter().all(|v| *v == [0.5, 2.0, -1.0]), "{:?}", &s.vel[..1]);
        let err = Family::Liquid3d(Liquid3d { throw: [0.0, f64::NAN, 0.0], ..plain }).validate().unwrap_err();
        assert!(err.contains("throw"), "{err}");
    }
}
