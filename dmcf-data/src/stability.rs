//! Numerical-stability checks of a rollout without ground truth (`dmcf stress`): particles
//! that left the domain or tunnelled into a wall, kinetic energy against the energy the scene
//! can release, and momentum drift against the external force. Each is a pure function of one
//! frame (positions `[N, 3]` metres, velocities `[N, 3]` m/s, masses `[N]` kg).

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::format::Point;

/// The walls of a scene: boundary particles with normals into the fluid, and their bbox.
pub struct Walls {
    points: Vec<Point>,
    normals: Vec<Point>,
    tree: Option<ImmutableKdTree<f32, 3>>,
    /// Bbox of the boundary particles (`None` without walls).
    pub bbox: Option<([f32; 3], [f32; 3])>,
}

impl Walls {
    /// Walls from boundary particles `[M, 3]` and their unit normals `[M, 3]`.
    pub fn new(points: &[Point], normals: &[Point]) -> Self {
        assert_eq!(points.len(), normals.len(), "one normal per boundary particle");
        let finite: Vec<usize> = (0..points.len()).filter(|&i| points[i].iter().all(|v| v.is_finite())).collect();
        let points: Vec<Point> = finite.iter().map(|&i| points[i]).collect();
        let normals: Vec<Point> = finite.iter().map(|&i| normals[i]).collect();
        let tree = (!points.is_empty())
            .then(|| ImmutableKdTree::new_from_slice(&points).expect("k-d tree over finite points"));
        let bbox = (!points.is_empty()).then(|| {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for p in &points {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            (lo, hi)
        });
        Walls { points, normals, tree, bbox }
    }

    /// Whether the scene has walls.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Grows the domain (initially the walls' bbox) to contain `points` (e.g. the initial
    /// fluid, which may stand above open walls).
    pub fn include(mut self, points: &[Point]) -> Self {
        if let Some((lo, hi)) = self.bbox.as_mut() {
            for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        self
    }

    /// Particles that left the domain: outside its bbox grown by `margin` on every axis, except
    /// on the open side `up` (unit vector; fluid may rise above open walls), i.e. the offset
    /// outside the bbox must not point up. None without walls.
    pub fn escaped(&self, pos: &[Point], margin: f32, up: [f32; 3]) -> usize {
        let Some((lo, hi)) = self.bbox else { return 0 };
        pos.iter()
            .filter(|p| {
                if p.iter().any(|v| !v.is_finite()) {
                    return true;
                }
                let out = [0, 1, 2].map(|a| {
                    if p[a] > hi[a] + margin {
                        p[a] - hi[a] - margin
                    } else if p[a] < lo[a] - margin {
                        p[a] - lo[a] + margin
                    } else {
                        0.0
                    }
                });
                let len = out.iter().map(|c| c * c).sum::<f32>().sqrt();
                let rising: f32 = (0..3).map(|a| out[a] * up[a]).sum();
                len > 0.0 && rising < 0.99 * len
            })
            .count()
    }

    /// Particles inside the domain but in or behind a wall, for walls sampled at `spacing`:
    /// inside a wall's lattice (at least 4 boundary particles closer than 0.9 spacing — a
    /// lattice cell's corners are at most 0.87 spacing away — and at least 2 of them facing
    /// away, `(x − b)·n < −spacing / 4`: fluid in a narrow gap between two walls has boundary
    /// particles that close too, but they all face it), or, for a thin wall (fewer than 4
    /// boundary particles within 2 spacings, e.g. a 1D floor), past its first layer (the nearest
    /// boundary particle `b`, normal `n`, is within a spacing and `(x − b)·n < −spacing / 2`).
    /// Escaped particles are not counted twice.
    pub fn tunnelled(&self, pos: &[Point], spacing: f32, margin: f32) -> usize {
        self.tunnelled_particles(pos, spacing, margin).len()
    }

    /// The particles [`Walls::tunnelled`] counts.
    pub fn tunnelled_particles(&self, pos: &[Point], spacing: f32, margin: f32) -> Vec<usize> {
        let Some(tree) = &self.tree else { return Vec::new() };
        let (lo, hi) = self.bbox.expect("walls have a bbox");
        let eight = std::num::NonZero::new(8).expect("8 > 0");
        let along = |p: &Point, i: u64| -> f32 {
            let (b, n) = (self.points[i as usize], self.normals[i as usize]);
            (0..3).map(|a| (p[a] - b[a]) * n[a]).sum()
        };
        (0..pos.len())
            .filter(|&i| {
                let p = &pos[i];
                if !(p.iter().all(|v| v.is_finite())
                    && (0..3).all(|a| p[a] >= lo[a] - margin && p[a] <= hi[a] + margin))
                {
                    return false;
                }
                let near = tree.query(p).nearest_n::<SquaredEuclidean<f32>>(eight).execute();
                let close: Vec<u64> =
                    near.iter().filter(|n| n.distance < (0.9 * spacing).powi(2)).map(|n| n.item as u64).collect();
                let facing_away = close.iter().filter(|&&i| along(p, i) < -0.25 * spacing).count();
                let inside = close.len() >= 4 && facing_away >= 2;
                // Lattice walls (≥ 4 boundary particles within 2 spacings) are judged by
                // `inside` alone: their points' normals near a polygon's vertex are not the
                // surface's. Thin walls (a 1D floor) by the side of their nearest particle.
                let thin = near.iter().filter(|n| n.distance < (2.0 * spacing).powi(2)).count() < 4;
                let first = &near[0];
                inside || (thin && first.distance < spacing * spacing && along(p, first.item as u64) < -0.5 * spacing)
            })
            .collect()
    }
}

/// Total mass `Σ m`, kg.
pub fn total_mass(m: &[f32]) -> f64 {
    m.iter().map(|&v| v as f64).sum()
}

/// Kinetic energy `½ Σ m |v|²`, J (per unit length/area in 1D/2D).
pub fn kinetic_energy(vel: &[Point], m: &[f32]) -> f64 {
    vel.iter().zip(m).map(|(v, &m)| 0.5 * m as f64 * v.iter().map(|&c| (c as f64).powi(2)).sum::<f64>()).sum()
}

/// Momentum `Σ m v`, kg·m/s.
pub fn momentum(vel: &[Point], m: &[f32]) -> [f64; 3] {
    let mut p = [0.0; 3];
    for (v, &m) in vel.iter().zip(m) {
        for a in 0..3 {
            p[a] += m as f64 * v[a] as f64;
        }
    }
    p
}

/// Momentum drift after time `t`: `|P(t) − P(0) − M g t| / (M (|g| t + v_ref))`, the momentum
/// error relative to the momentum the external force and the initial motion (`v_ref`, m/s)
/// give. Zero for a step rule that conserves momentum (meaningful without walls only).
pub fn momentum_drift(p0: [f64; 3], p: [f64; 3], mass: f64, g: [f32; 3], t: f64, v_ref: f64) -> f64 {
    let gn = g.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt();
    let err = (0..3).map(|a| (p[a] - p0[a] - mass * g[a] as f64 * t).powi(2)).sum::<f64>().sqrt();
    let scale = mass * (gn * t + v_ref);
    if scale > 0.0 {
        err / scale
    } else {
        err
    }
}

/// The kinetic energy a scene can reach by time `t`: initial kinetic energy plus the potential
/// energy gravity can release, `KE0 + M |g| h`, with `h` the domain's extent along gravity when
/// walls bound the fall (`drop`), otherwise the free-fall drop `v0 t + ½ |g| t²`; plus a floor
/// `½ M v_floor²` so that a scene at rest without gravity has a non-zero budget.
pub fn energy_budget(ke0: f64, mass: f64, g: [f32; 3], t: f64, v0: f64, drop: Option<f64>, v_floor: f64) -> f64 {
    let gn = g.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt();
    let h = drop.unwrap_or(v0 * t + 0.5 * gn * t * t);
    // Free fall from the initial speed: ½ M (v0 + g t)² ≥ KE0 + M g h for the free-fall drop.
    let free = drop.is_none().then(|| 0.5 * mass * (v0 + gn * t).powi(2)).unwrap_or(0.0);
    (ke0 + mass * gn * h).max(free) + 0.5 * mass * v_floor * v_floor
}

/// The extent of a bbox along the unit direction of `g` (metres); 0 without gravity.
pub fn extent_along(bbox: ([f32; 3], [f32; 3]), g: [f32; 3]) -> f64 {
    let gn = g.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt();
    if gn == 0.0 {
        return 0.0;
    }
    (0..3).map(|a| (bbox.1[a] - bbox.0[a]) as f64 * (g[a] as f64 / gn).abs()).sum()
}

/// Median distance to the nearest other particle (metres): the particle spacing of a frame.
/// `None` for fewer than two particles.
pub fn median_spacing(pos: &[Point]) -> Option<f32> {
    if pos.len() < 2 || pos.iter().any(|p| p.iter().any(|v| !v.is_finite())) {
        return None;
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(pos).expect("finite points");
    let mut d: Vec<f32> = pos
        .iter()
        .map(|p| {
            tree.query(p)
                .nearest_n::<SquaredEuclidean<f32>>(std::num::NonZero::new(2).expect("2 > 0"))
                .execute()
                .last()
                .map(|n| n.distance.sqrt())
                .unwrap_or(0.0)
        })
        .collect();
    d.sort_by(f32::total_cmp);
    let m = d[d.len() / 2];
    (m > 0.0).then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A floor at y = −d/2 (one layer, normals +y) from x = 0 to 1.
    fn floor(d: f32) -> Walls {
        let pts: Vec<Point> = (0..=(1.0 / d) as usize).map(|i| [i as f32 * d, -0.5 * d, 0.0]).collect();
        let normals = vec![[0.0, 1.0, 0.0]; pts.len()];
        Walls::new(&pts, &normals)
    }

    #[test]
    fn particles_behind_a_wall_are_tunnelled_and_outside_its_bbox_escaped() {
        let d = 0.01;
        let w = floor(d);
        let up = [0.0, 1.0, 0.0];
        // Resting on the floor (a spacing from its layer), pressed to 0.3 spacings, behind it
        // by 0.7 spacings, far below (escaped).
        let pos = [[0.5, 0.5 * d, 0.0], [0.3, -0.2 * d, 0.0], [0.2, -1.2 * d, 0.0], [0.4, -0.5, 0.0]];
        assert_eq!(w.tunnelled(&pos, d, d), 1);
        // Inside a solid 2D lattice (an obstacle): at a cell centre, 0.71 spacings from 4 points.
        let solid: Vec<Point> = (0..5).flat_map(|i| (0..5).map(move |j| [i as f32 * d, j as f32 * d, 0.0])).collect();
        let normals: Vec<Point> =
            solid.iter().map(|p| if p[1] > 2.0 * d { [0.0, 1.0, 0.0] } else { [0.0, -1.0, 0.0] }).collect();
        let s = Walls::new(&solid, &normals);
        assert_eq!(s.tunnelled(&[[1.5 * d, 2.5 * d, 0.0], [1.5 * d, 3.5 * d, 0.0], [2.0 * d, 5.0 * d, 0.0]], d, d), 2);
        // A gap 1.4 spacings wide between two walls facing each other: the fluid in it is fine.
        let mut gap: Vec<Point> = (0..10).map(|i| [i as f32 * d, 0.0, 0.0]).collect();
        let mut gn = vec![[0.0, 1.0, 0.0]; gap.len()];
        gap.extend((0..10).map(|i| [i as f32 * d, 1.4 * d, 0.0]));
        gn.extend(vec![[0.0, -1.0, 0.0]; 10]);
        let g = Walls::new(&gap, &gn);
        assert_eq!(g.tunnelled(&[[4.5 * d, 0.7 * d, 0.0], [4.0 * d, 0.7 * d, 0.0]], d, d), 0);
        assert_eq!(w.escaped(&pos, d, up), 1);
        // High above the open floor is not escaping; beside it is.
        let fine = [[0.5, 0.5 * d, 0.0], [0.1, 0.2, 0.0]];
        assert_eq!(w.tunnelled(&fine, d, d), 0);
        assert_eq!(w.escaped(&fine, d, up), 0);
        assert_eq!(w.escaped(&[[1.5, 0.0, 0.0], [f32::NAN, 0.0, 0.0]], d, up), 2);
        let w = w.include(&[[1.4, 0.0, 0.0]]);
        assert_eq!(w.escaped(&[[1.4, 0.0, 0.0]], d, up), 0);
        let none = Walls::new(&[], &[]);
        assert!(none.is_empty());
        assert_eq!((none.escaped(&pos, d, up), none.tunnelled(&pos, d, d)), (0, 0));
    }

    #[test]
    fn free_fall_has_zero_drift_and_fits_the_energy_budget() {
        let m = vec![0.5f32; 4];
        let g = [0.0, -9.81, 0.0];
        // Thrown downwards at 1 m/s: the budget ½ M (v0 + g t)² is reached exactly.
        let v0: Vec<Point> = vec![[0.0, -1.0, 0.0]; 4];
        let t = 0.3f32;
        let v1: Vec<Point> = v0.iter().map(|v| [v[0], v[1] + g[1] * t, v[2]]).collect();
        let (p0, p1) = (momentum(&v0, &m), momentum(&v1, &m));
        let mass = total_mass(&m);
        let drift = momentum_drift(p0, p1, mass, g, t as f64, 1.0);
        assert!(drift < 1e-6, "{drift}");
        // Momentum kicked by 1 % of M g t is a drift of ≈ 1 % (relative to M(g t + v0)).
        let kicked = [p1[0] + 0.01 * mass * 9.81 * t as f64, p1[1], p1[2]];
        let d = momentum_drift(p0, kicked, mass, g, t as f64, 0.0);
        assert!((d - 0.01).abs() < 1e-6, "{d}");
        let ke0 = kinetic_energy(&v0, &m);
        let budget = energy_budget(ke0, mass, g, t as f64, 1.0, None, 0.0);
        let ke1 = kinetic_energy(&v1, &m);
        assert!(ke1 <= budget * (1.0 + 1e-6) && ke1 > 0.9 * budget, "KE {ke1} budget {budget}");
        // Walls 0.1 m high bound the release to M g 0.1.
        let walled = energy_budget(ke0, mass, g, t as f64, 1.0, Some(0.1), 0.0);
        assert!((walled - (ke0 + mass * 9.81 * 0.1)).abs() < 1e-6);
        assert!((extent_along(([0.0; 3], [1.0, 2.0, 3.0]), g) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn spacing_of_a_lattice_is_its_pitch() {
        let pos: Vec<Point> =
            (0..10).flat_map(|i| (0..10).map(move |j| [i as f32 * 0.02, j as f32 * 0.02, 0.0])).collect();
        assert!((median_spacing(&pos).unwrap() - 0.02).abs() < 1e-6);
        assert_eq!(median_spacing(&pos[..1]), None);
        assert_eq!(median_spacing(&[[0.0; 3], [0.0; 3]]), None);
    }
}
