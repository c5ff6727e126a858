//! Sanity checks of `dmcf rollout`: the scene against the model before the first step, and the
//! rollout while it runs, with the stress suite's bounds (particles that leave the domain,
//! kinetic energy above what the scene can release). A scene the model cannot run is an error;
//! one it was not made for is a warning; a rollout that blows up is reported and ends the
//! command non-zero (its frames are still written).

use dmcf_core::network::NetworkConfig;
use dmcf_core::Point;
use dmcf_data::stability::{energy_budget, extent_along, kinetic_energy, median_spacing, total_mass, Walls};
use dmcf_data::Frame;

use crate::train::dataset::SceneData;

/// Float32 resolves `|x|` to about `|x| · 1.2e-7`: beyond this many spacings from the origin,
/// that is more than a hundredth of a spacing.
const MAX_SPACINGS_FROM_ORIGIN: f32 = 1.0 / (100.0 * f32::EPSILON);

/// The scene's start against the model: `Err` where the model cannot run it (non-finite or
/// unresolvable positions, zero normals, non-positive masses, motion along an axis the model
/// does not move), else the warnings (another spacing than the model's, no walls, a flat scene
/// under a 3D model).
pub fn check_scene(model: &NetworkConfig, sd: &SceneData) -> Result<Vec<String>, String> {
    let f0 = &sd.frames[0];
    let name = sd.file.display();
    let first_bad = |v: &[Point]| v.iter().position(|p| p.iter().any(|c| !c.is_finite()));
    if let Some(i) = first_bad(&f0.pos) {
        return Err(format!("{name}: fluid particle {i} has a non-finite position {:?}", f0.pos[i]));
    }
    if let Some(i) = first_bad(&f0.vel) {
        return Err(format!("{name}: fluid particle {i} has a non-finite velocity {:?}", f0.vel[i]));
    }
    if let Some(i) = f0.m.iter().position(|m| !(m.is_finite() && *m > 0.0)).filter(|_| f0.m.len() == f0.len()) {
        return Err(format!("{name}: fluid particle {i} has mass {} (must be positive)", f0.m[i]));
    }
    let (walls, normals) = (&sd.scene.boundary, &sd.scene.normals);
    if let Some(i) = first_bad(walls) {
        return Err(format!("{name}: wall particle {i} has a non-finite position {:?}", walls[i]));
    }
    if let Some(i) = normals.iter().position(|n| {
        let len = n.iter().map(|c| c * c).sum::<f32>().sqrt();
        !(len.is_finite() && (len - 1.0).abs() < 0.1)
    }) {
        return Err(format!("{name}: wall particle {i} has normal {:?}, not a unit vector", normals[i]));
    }
    let r0 = model.radii[0];
    let far = MAX_SPACINGS_FROM_ORIGIN * r0 / 2.0;
    if let Some(i) = f0.pos.iter().chain(walls.iter()).position(|p| p.iter().any(|c| c.abs() > far)) {
        return Err(format!(
            "{name}: a particle (index {i} of fluid then walls) lies more than {far:.0} m from the origin, \
             where float32 cannot resolve the model's spacing"
        ));
    }
    let axes = model.active_axes();
    let extent = |pts: &[Point], a: usize| {
        let (lo, hi) = pts.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| (l.min(p[a]), h.max(p[a])));
        if pts.is_empty() {
            0.0
        } else {
            hi - lo
        }
    };
    let axis_name = ["x", "y", "z"];
    for a in (0..3).filter(|a| !axes.contains(a)) {
        let (e, s) = (extent(&f0.pos, a), f0.vel.iter().map(|v| v[a].abs()).fold(0.0, f32::max));
        if e > 1e-6 || s > 1e-6 {
            return Err(format!(
                "{name}: the model is {}D (it moves particles along {}), but the fluid spans {e} m along {} \
                 and moves along it at up to {s} m/s",
                model.dims,
                axes.iter().map(|&a| axis_name[a]).collect::<Vec<_>>().join(", "),
                axis_name[a]
            ));
        }
    }
    let mut warnings = Vec::new();
    if model.dims == 3 && (0..3).any(|a| extent(&f0.pos, a) < 1e-6) {
        warnings.push(format!("{name}: the fluid is flat (one layer along an axis): the 3D model sees a single sheet"));
    }
    if walls.is_empty() {
        warnings.push(format!("{name}: the scene has no walls"));
    }
    if let Some(s) = median_spacing(&f0.pos) {
        // The presets' particles sit half their finest radius apart (docs/method.md §5).
        let expected = r0 / 2.0;
        if !(0.5 * expected..=2.0 * expected).contains(&s) {
            warnings.push(format!(
                "{name}: particles are {s:.4} m apart; the model's finest radius {r0} m is made for about {expected:.4} m"
            ));
        }
    }
    Ok(warnings)
}

/// Watches a rollout frame by frame with the stress suite's bounds.
pub struct Watch {
    walls: Walls,
    up: Point,
    spacing: f32,
    ke0: f64,
    mass: f64,
    v0: f64,
    drop: Option<f64>,
    v_floor: f64,
    gravity: Point,
    dt: f64,
    masses: Vec<f32>,
    /// The first frame where particles left the domain, and how many.
    pub first_escape: Option<(usize, usize)>,
    /// The first frame where the kinetic energy exceeded twice the budget, and the ratio.
    pub first_energy: Option<(usize, f64)>,
}

/// Kinetic energy above this multiple of what the scene can release is a blow-up (the stress
/// suite's bound).
pub const ENERGY_RATIO: f64 = 2.0;

impl Watch {
    pub fn new(model: &NetworkConfig, sd: &SceneData) -> Self {
        let f0 = &sd.frames[0];
        let walls = Walls::new(&sd.scene.boundary, &sd.scene.normals).include(&f0.pos);
        let g = sd.scene.gravity;
        let gn = g.iter().map(|c| c * c).sum::<f32>().sqrt();
        let up = if gn > 0.0 { g.map(|c| -c / gn) } else { [0.0, 1.0, 0.0] };
        let spacing = median_spacing(&f0.pos).unwrap_or(model.radii[0] / 2.0);
        let masses = if f0.m.len() == f0.len() { f0.m.clone() } else { vec![1.0; f0.len()] };
        let dt = model.dt as f64;
        Watch {
            drop: walls.bbox.map(|b| extent_along(b, g)),
            walls,
            up,
            spacing,
            ke0: kinetic_energy(&f0.vel, &masses),
            mass: total_mass(&masses),
            v0: f0.vel.iter().map(|v| v.iter().map(|c| (c * c) as f64).sum::<f64>().sqrt()).fold(0.0, f64::max),
            v_floor: 0.1 * spacing as f64 / dt,
            gravity: g,
            dt,
            masses,
            first_escape: None,
            first_energy: None,
        }
    }

    /// Frame `k` (1-based).
    pub fn frame(&mut self, k: usize, pos: &[Point], vel: &[Point]) {
        if self.first_escape.is_none() {
            let n = self.walls.escaped(pos, self.spacing, self.up);
            if n > 0 {
                self.first_escape = Some((k, n));
            }
        }
        if self.first_energy.is_none() {
            let t = k as f64 * self.dt;
            let budget = energy_budget(self.ke0, self.mass, self.gravity, t, self.v0, self.drop, self.v_floor);
            let ratio = kinetic_energy(vel, &self.masses) / budget;
            if ratio > ENERGY_RATIO {
                self.first_energy = Some((k, ratio));
            }
        }
    }

    /// What went wrong, if anything.
    pub fn verdict(&self) -> Option<String> {
        let mut why = Vec::new();
        if let Some((k, n)) = self.first_escape {
            why.push(format!("{n} particles left the domain at frame {k}"));
        }
        if let Some((k, r)) = self.first_energy {
            why.push(format!("the kinetic energy reached {r:.1}× what the scene can release at frame {k}"));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

/// Frame `k` of a rollout from `f0` (masses, viscosities and gravity carried over).
pub fn frame_from(f0: &Frame, k: usize, pos: &[Point], vel: &[Point]) -> Frame {
    Frame {
        frame_id: f0.frame_id + k as i64,
        scene_id: f0.scene_id.clone(),
        pos: pos.to_vec(),
        vel: vel.to_vec(),
        m: f0.m.clone(),
        viscosity: f0.viscosity.clone(),
        grav: f0.grav,
        boundary: None,
        id: None,
    }
}
