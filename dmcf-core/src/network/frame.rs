//! What a step of the hierarchical network reads from the whole scene rather than from the points
//! near a particle: the mean fluid velocity (the weightless `velocity` frame), the fluid's bounding
//! box (DMCF's boundary filter) and the centroid of level 0 (where the coarse lattices sit).
//!
//! One process computes them from its own rows. The ranks of a domain-decomposed rollout
//! ([`crate::domain`]) each hold a part of the scene, so each sums the part it owns and
//! [`Reduce`] combines the parts: every rank then builds the same coarse nodes near the cuts
//! as one process would, and the ASCC's pairs stay equal and opposite across them.

use crate::neighbors::Point;
use crate::network::config::NetworkConfig;
use crate::network::rotation::{normalising_rotation, Rotation};

/// Element-wise reductions over the processes of a decomposed scene (every process gets the
/// result, in place).
pub trait Reduce {
    fn sum(&self, buf: &mut [f64]);
    fn min(&self, buf: &mut [f64]);
}

/// One process: nothing to combine.
#[derive(Debug, Clone, Copy, Default)]
pub struct Alone;

impl Reduce for Alone {
    fn sum(&self, _: &mut [f64]) {}
    fn min(&self, _: &mut [f64]) {}
}

/// The whole scene's part of one step, in the frames the network uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneFrame {
    /// Mean fluid velocity v*, m/s, world frame.
    pub mean_velocity: Point,
    /// Lower and upper corner of the fluid's x* in the network's (rotated) frame, metres.
    pub fluid_lo: Point,
    pub fluid_hi: Point,
    /// Centroid of level 0 (fluid and the boundary particles the filter keeps) in the rotated
    /// frame, metres.
    pub centroid: Point,
}

/// Why a scene frame cannot be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("the scene has no fluid particles on any process")]
    NoFluid,
}

/// The [`SceneFrame`] of the rows this process owns, combined over every process by `reduce`:
/// fluid x* `pos_star` and v* `vel_star` (`[N, 3]`, world frame) and the boundary particles
/// `boundary` (`[M, 3]`, world frame). Each fluid and boundary particle of the scene must be
/// owned by exactly one process. Three reductions, the same on every process (also one that owns
/// nothing).
pub fn scene_frame(
    cfg: &NetworkConfig,
    pos_star: &[Point],
    vel_star: &[Point],
    boundary: &[Point],
    gravity: [f32; 3],
    reduce: &dyn Reduce,
) -> Result<SceneFrame, FrameError> {
    let mut v = [0.0f64; 4];
    for p in vel_star {
        add(&mut v, p);
    }
    reduce.sum(&mut v);
    if v[3] < 1.0 {
        return Err(FrameError::NoFluid);
    }
    let mean_velocity = [(v[0] / v[3]) as f32, (v[1] / v[3]) as f32, (v[2] / v[3]) as f32];

    let rot = if cfg.rotation_normalisation {
        normalising_rotation(gravity, cfg.weightless_frame, || mean_velocity)
    } else {
        Rotation::IDENTITY
    };
    let pos: Vec<Point> = pos_star.iter().map(|p| rot.apply(p)).collect();
    // min of (lo, −hi): one reduction for both corners.
    let mut b = [f64::INFINITY; 6];
    for p in &pos {
        for a in 0..3 {
            b[a] = b[a].min(p[a] as f64);
            b[3 + a] = b[3 + a].min(-(p[a] as f64));
        }
    }
    reduce.min(&mut b);
    let fluid_lo: Point = std::array::from_fn(|a| b[a] as f32);
    let fluid_hi: Point = std::array::from_fn(|a| (-b[3 + a]) as f32);

    let mut c = [0.0f64; 4];
    for p in &pos {
        add(&mut c, p);
    }
    let margin = cfg.margin();
    for q in boundary {
        let q = rot.apply(q);
        if !cfg.boundary_filter || in_box(&q, &fluid_lo, &fluid_hi, margin) {
            add(&mut c, &q);
        }
    }
    reduce.sum(&mut c);
    let centroid = [(c[0] / c[3]) as f32, (c[1] / c[3]) as f32, (c[2] / c[3]) as f32];
    Ok(SceneFrame { mean_velocity, fluid_lo, fluid_hi, centroid })
}

/// Whether `p` lies in `[lo − margin, hi + margin]` on every axis (DMCF's boundary filter).
pub fn in_box(p: &Point, lo: &Point, hi: &Point, margin: f32) -> bool {
    (0..3).all(|a| p[a] >= lo[a] - margin && p[a] <= hi[a] + margin)
}

fn add(acc: &mut [f64; 4], p: &Point) {
    for a in 0..3 {
        acc[a] += p[a] as f64;
    }
    acc[3] += 1.0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::Preset;
    use crate::testing::{rng, uniform};

    /// The frame combined from two owners equals the one of the whole scene: bbox exactly,
    /// means and centroid to f64 rounding; the filter keeps walls by the whole fluid's box.
    #[test]
    fn frame_of_two_halves_is_the_frame_of_the_whole() {
        let mut r = rng(3);
        let mut cfg = NetworkConfig::preset(Preset::Liquid3d);
        cfg.rotation_normalisation = true;
        let pos = uniform(&mut r, 300, 3, 1.0);
        let vel: Vec<Point> = uniform(&mut r, 300, 3, 2.0).iter().map(|v| v.map(|c| c - 1.0)).collect();
        let walls: Vec<Point> = uniform(&mut r, 200, 3, 3.0).iter().map(|v| v.map(|c| c - 1.0)).collect();
        let g = [1.0, -9.0, 2.0];
        let whole = scene_frame(&cfg, &pos, &vel, &walls, g, &Alone).unwrap();
        // Two processes (threads), owning 120 and 180 of the fluid rows and 50 and 150 walls.
        let frames: Vec<SceneFrame> = std::thread::scope(|s| {
            let hs: Vec<_> = crate::domain::LocalGroup::new(2)
                .into_iter()
                .map(|m| {
                    let (pos, vel, walls, cfg) = (&pos, &vel, &walls, &cfg);
                    s.spawn(move || {
                        let (f, w) =
                            if crate::domain::Exchange::rank(&m) == 0 { (0..120, 0..50) } else { (120..300, 50..200) };
                        scene_frame(cfg, &pos[f.clone()], &vel[f], &walls[w], g, &m).unwrap()
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(frames[0], frames[1], "both processes take the same frame");
        let a = frames[0];
        assert_eq!((a.fluid_lo, a.fluid_hi), (whole.fluid_lo, whole.fluid_hi));
        for k in 0..3 {
            assert!((a.mean_velocity[k] - whole.mean_velocity[k]).abs() <= 1e-6, "{a:?} {whole:?}");
            assert!((a.centroid[k] - whole.centroid[k]).abs() <= 1e-6, "{a:?} {whole:?}");
        }
        // Some walls lie beyond the box ± margin, so the filter did something.
        let m = cfg.margin();
        let rot = normalising_rotation(g, cfg.weightless_frame, || [0.0; 3]);
        let kept = walls.iter().filter(|q| in_box(&rot.apply(q), &whole.fluid_lo, &whole.fluid_hi, m)).count();
        assert!(kept > 0 && kept < walls.len(), "{kept} of {}", walls.len());
    }

    #[test]
    fn a_scene_without_fluid_has_no_frame() {
        let cfg = NetworkConfig::preset(Preset::Liquid3d);
        assert_eq!(scene_frame(&cfg, &[], &[], &[[0.0; 3]], [0.0; 3], &Alone), Err(FrameError::NoFluid));
    }
}
