//! Scene families (docs/method.md §8): each a seeded, deterministic function from (parameters,
//! scene index) to an initial state — fluid particles, velocities, boundary particles with
//! normals — plus the solver settings it runs with. Each family has its own file: its parameters
//! with their defaults, its validation (errors name the section and key) and its generator.

mod block3d;
mod column1d;
mod droplets2d;
mod init;
mod liquid3d;
mod obstacles2d;
mod polygon;
pub mod validate;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use block3d::Block3d;
pub use column1d::Column1d;
pub use droplets2d::Droplets2d;
pub use init::SceneInit;
pub use liquid3d::Liquid3d;
pub use obstacles2d::Obstacles2d;
pub use validate::ParamError;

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

impl Family {
    /// Checks the parameters; the error names the section and key.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            Family::Column1d(c) => c.validate(),
            Family::Droplets2d(c) => c.validate(),
            Family::Obstacles2d(c) => c.validate(),
            Family::Liquid3d(c) => c.validate(),
            Family::Block3d(c) => c.validate(),
        }
    }

    /// Whether gravity differs between the family's scenes (drawn per scene from a range).
    pub fn varies_gravity(&self) -> bool {
        match self {
            Family::Obstacles2d(c) => c.varies_gravity(),
            Family::Liquid3d(c) => c.varies_gravity(),
            Family::Column1d(c) => c.varies_gravity(),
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
            Family::Column1d(c) => c.scene(&mut rng, index, frame_dt),
            Family::Droplets2d(c) => c.scene(&mut rng, index, frame_dt),
            Family::Obstacles2d(c) => c.scene(&mut rng, index, frame_dt),
            Family::Liquid3d(c) => c.scene(&mut rng, index, frame_dt),
            Family::Block3d(c) => c.scene(&mut rng, index, frame_dt),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::polygon::{inside_polygon, nearest_edge, random_polygon};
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
            let err = Family::Column1d(bad).validate().unwrap_err().to_string();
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
            let err = Family::Liquid3d(toml::from_str(text).unwrap()).validate().unwrap_err().to_string();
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
        let err =
            Family::Liquid3d(Liquid3d { throw: [0.0, f64::NAN, 0.0], ..plain }).validate().unwrap_err().to_string();
        assert!(err.contains("throw"), "{err}");
    }
}
