//! `dmcf stress`: numerical stability of a trained model. From one scene of the evaluation
//! split, a suite of cases — a long rollout, perturbed inputs, extreme but valid settings and
//! adversarial scenes — is rolled out and every frame is checked against stated bounds:
//! non-finite values, particles that left the domain or tunnelled into a wall, the max-density
//! error, kinetic energy against what the scene can release, and (without walls) momentum drift.
//! Two cases take the walls away so that momentum is checked on every scene family:
//! `free-fall` (the base fluid falling freely: the momentum must grow by exactly M g t) and
//! `weightless` (no gravity, every particle kicked: the total momentum must stay as it is).
//! A case that breaks a bound is reported with the bound, and the command exits non-zero.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_core::simulator::{rollout, Scene};
use dmcf_core::Network;
use dmcf_core::Point;
use dmcf_data::metrics::max_density_deviation;
use dmcf_data::stability::{
    energy_budget, extent_along, kinetic_energy, median_spacing, momentum, momentum_drift, total_mass, Walls,
};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::eval::load_network;
use crate::eval::picture::{trajectories, PRED, TRUTH, WALL};
use crate::train::config::TrainConfig;
use crate::train::dataset::{split_files, SceneData};

/// Options of `dmcf stress`.
#[derive(clap::Args, Debug)]
pub struct StressArgs {
    /// Training config (`configs/*.toml`): the model, its data and where its run lives.
    pub config: PathBuf,
    #[command(flatten)]
    pub checkpoint: crate::arg_values::CheckpointArg,
    /// Base scene (default: the first scene of the evaluation split).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Frames of the long rollout (default 3200 in 1D/2D, 1000 in 3D).
    #[arg(long, value_parser = crate::arg_values::at_least_one)]
    pub frames: Option<usize>,
    /// Frames of every other case.
    #[arg(long, default_value_t = 200, value_parser = crate::arg_values::at_least_one)]
    pub short_frames: usize,
    /// Run only these cases (comma-separated; default all).
    #[arg(long, value_delimiter = ',', value_parser = clap::builder::PossibleValuesParser::new(CASES))]
    pub cases: Vec<String>,
    /// Seed of the perturbations (a case draws from seed + its place in the list of
    /// cases, whichever cases are chosen).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Report as JSON here (`-`: standard output; default `<train.out>/stress.json`).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Pictures of each case's last frame; 1D: of the whole rollout, time to the right (default
    /// `<train.out>/stress/`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
    /// Stress a baseline instead of the network: `sph` = our reference solver (its scene
    /// settings from the dataset's manifest) with sub-steps of at most `--sph-dt` (default: the
    /// ground truth's own), to check that the bounds hold for the physics itself.
    #[arg(long)]
    pub baseline: Option<String>,
    /// Largest sub-step of the SPH baseline, seconds (default: the ground truth's own).
    #[arg(long, value_parser = crate::arg_values::positive_f64)]
    pub sph_dt: Option<f64>,
}

/// What is stressed: a network, or our SPH solver with a scene's settings.
pub enum Model<'a> {
    Network(&'a Network),
    Sph { solver: dmcf_data::sph::SolverConfig, frame_dt: f64 },
}

impl Model<'_> {
    /// Rolls `c` out for `c.frames` frames, calling `each(k, pos, vel)` after frame k.
    fn rollout(&self, c: &CaseScene, each: &mut dyn FnMut(usize, &[Point], &[Point])) -> Result<(), String> {
        self.frames(&c.scene, &c.pos, &c.vel, c.frames, each)
    }

    /// Rolls `(pos, vel)` out for `frames` frames in `scene`, calling `each(k, pos, vel)` after
    /// frame k.
    fn frames(
        &self,
        scene: &Scene,
        pos: &[Point],
        vel: &[Point],
        frames: usize,
        each: &mut dyn FnMut(usize, &[Point], &[Point]),
    ) -> Result<(), String> {
        match self {
            Model::Network(net) => rollout(net, scene, pos, vel, frames, &net.device(), |k, p, v, _| each(k, p, v))
                .map(|_| ())
                .map_err(|e| e.to_string()),
            Model::Sph { solver, frame_dt } => {
                let mut cfg = solver.clone();
                cfg.gravity = scene.gravity.map(|g| g as f64);
                crate::eval::baseline::sph_frames(cfg, pos, vel, &scene.boundary, *frame_dt, frames, each)
            }
        }
    }

    /// One frame from `(pos, vel)` in `scene`: the new positions and velocities.
    pub fn step_once(&self, scene: &Scene, pos: &[Point], vel: &[Point]) -> Result<(Vec<Point>, Vec<Point>), String> {
        let mut out = None;
        self.frames(scene, pos, vel, 1, &mut |_, p, v| out = Some((p.to_vec(), v.to_vec())))?;
        out.ok_or_else(|| "the model returned no frame".to_string())
    }
}

/// A model that `dmcf stress` or `dmcf linearise` loaded: a network, or our SPH solver.
pub enum LoadedModel {
    Network(Network),
    Sph { solver: dmcf_data::sph::SolverConfig, frame_dt: f64 },
}

impl LoadedModel {
    pub fn model(&self) -> Model<'_> {
        match self {
            LoadedModel::Network(net) => Model::Network(net),
            LoadedModel::Sph { solver, frame_dt } => Model::Sph { solver: solver.clone(), frame_dt: *frame_dt },
        }
    }
}

/// The network of `cfg` (from `checkpoint`, the config's weights or the run's best), or with
/// `baseline = "sph"` our solver with the settings of the dataset `scene_file` is in (sub-steps
/// of at most `sph_dt` seconds); with a one-line description.
pub fn load_model(
    cfg: &TrainConfig,
    scene_file: &Path,
    checkpoint: Option<&Path>,
    baseline: Option<&str>,
    sph_dt: Option<f64>,
) -> Result<(LoadedModel, String)> {
    match baseline {
        None => Ok((LoadedModel::Network(load_network(cfg, checkpoint)?), format!("{:?}", cfg.model.variant))),
        Some("sph") => {
            let dataset =
                scene_file.parent().and_then(Path::parent).context("the scene is not in <dataset>/<split>/")?;
            let m = crate::eval::baseline::manifest(dataset)?;
            let init = m.config.family.scene(m.seed, 0);
            let mut solver = init.solver.clone();
            if let Some(dt) = sph_dt {
                solver.max_dt = Some(dt);
            }
            let what = format!("our SPH solver (sub-steps ≤ {:.2e} s)", solver.max_dt());
            Ok((LoadedModel::Sph { solver, frame_dt: init.frame_dt }, what))
        }
        Some(other) => bail!("unknown baseline `{other}` (expected sph)"),
    }
}

/// `scene`, or the first scene of the config's evaluation split (generated when missing).
pub fn base_scene_file(cfg: &TrainConfig, scene: Option<&Path>) -> Result<PathBuf> {
    if let Some(f) = scene {
        return Ok(f.to_path_buf());
    }
    let (dataset, _) = cfg.eval_dataset().context("the config has no [data] or [eval] dataset")?;
    crate::train::dataset::ensure_eval_dataset(cfg)?;
    split_files(&dataset, &cfg.eval.split)?
        .into_iter()
        .next()
        .with_context(|| format!("{}: split `{}` is empty", dataset.display(), cfg.eval.split))
}

/// Every case, in the order they run.
pub const CASES: [&str; 13] = [
    "long",
    "noise",
    "kick",
    "gravity-x0",
    "gravity-x3",
    "gravity-rotated",
    "tiled-x10",
    "wall-impact",
    "free-fall",
    "weightless",
    "coincident",
    "single",
    "empty",
];

/// The bounds every stability case must meet (adversarial cases must only give a defined
/// result: a clear error or finite frames, never a panic).
#[derive(Debug, Clone, Serialize)]
pub struct Bounds {
    /// Particles that left the domain (the walls' bbox ∪ the initial fluid, grown by one spacing,
    /// open against gravity) or sit behind a wall.
    pub escaped_or_tunnelled: usize,
    /// Max-density error (vs the base scene's first frame) averaged over the last 10 % of the
    /// frames: the training bound `train.max_density_error`.
    pub density_tail: f64,
    /// Kinetic energy over the energy budget (initial KE + potential energy gravity can
    /// release + a floor of ½ M (0.1 spacing/dt)²), at every frame.
    pub energy_ratio: f64,
    /// Momentum drift relative to M (|g| t + max |v0| + 0.1 spacing/dt), scenes without walls
    /// (the wall-free cases, and base scenes without walls).
    pub momentum_drift: f64,
}

/// What one case did.
#[derive(Debug, Clone, Serialize, Default)]
pub struct CaseReport {
    pub case: String,
    pub particles: usize,
    pub frames: usize,
    pub adversarial: bool,
    /// A wall-free momentum case (`free-fall`, `weightless`): its density is reported but not
    /// bounded, as nothing holds the fluid together.
    pub wall_free: bool,
    /// Why the case was not run (it does not apply to the scene).
    pub skipped: Option<String>,
    /// The error the rollout stopped with (non-finite state: step and particle).
    pub error: Option<String>,
    pub frames_done: usize,
    pub max_escaped: usize,
    pub max_tunnelled: usize,
    /// First frame with an escaped or tunnelled particle.
    pub first_lost_frame: Option<usize>,
    /// The first tunnelled particle: index and position at `first_lost_frame`.
    pub first_tunnelled: Option<(usize, [f32; 3])>,
    pub max_density_error: f64,
    pub max_density_frame: usize,
    pub density_tail: f64,
    pub max_energy_ratio: f64,
    pub max_energy_frame: usize,
    /// `None` with walls (they exert forces).
    pub max_momentum_drift: Option<f64>,
    pub seconds: f64,
    pub failures: Vec<String>,
}

impl CaseReport {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// The whole suite.
#[derive(Debug, Serialize)]
pub struct StressReport {
    pub scene: String,
    pub spacing: f32,
    pub bounds: Bounds,
    pub cases: Vec<CaseReport>,
}

/// A case's initial state.
struct CaseScene {
    pos: Vec<Point>,
    vel: Vec<Point>,
    mass: Vec<f32>,
    scene: Scene,
    frames: usize,
    adversarial: bool,
    /// The walls were taken away (a momentum case).
    wall_free: bool,
}

/// The base scene and the scales derived from it.
struct Base<'a> {
    cfg: &'a TrainConfig,
    pos: Vec<Point>,
    vel: Vec<Point>,
    mass: Vec<f32>,
    scene: Scene,
    spacing: f32,
}

fn rotate_z(v: [f32; 3], degrees: f32) -> [f32; 3] {
    let (s, c) = degrees.to_radians().sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

fn norm(v: [f32; 3]) -> f32 {
    v.iter().map(|c| c * c).sum::<f32>().sqrt()
}

/// A random unit vector on the active axes.
fn direction(rng: &mut impl Rng, axes: &[usize]) -> [f32; 3] {
    loop {
        let mut d = [0.0f32; 3];
        for &a in axes {
            d[a] = rng.gen_range(-1.0..1.0);
        }
        let n = norm(d);
        if n > 1e-3 && n <= 1.0 {
            return d.map(|c| c / n);
        }
    }
}

impl Base<'_> {
    fn dt(&self) -> f32 {
        self.cfg.model.dt
    }

    /// The open side of the base scene: against its gravity (+y without gravity).
    fn up(&self) -> [f32; 3] {
        let g = self.scene.gravity;
        let n = norm(g);
        if n > 0.0 {
            g.map(|c| -c / n)
        } else {
            [0.0, 1.0, 0.0]
        }
    }

    /// The base case with other positions, velocities or gravity.
    fn with(&self, pos: Vec<Point>, vel: Vec<Point>, gravity: [f32; 3], frames: usize) -> CaseScene {
        let mass = if pos.len() == self.pos.len() { self.mass.clone() } else { vec![self.mass[0]; pos.len()] };
        CaseScene {
            pos,
            vel,
            mass,
            scene: Scene { gravity, ..self.scene.clone() },
            frames,
            adversarial: false,
            wall_free: false,
        }
    }

    /// The base case without walls: momentum changes by the external force alone.
    fn without_walls(&self, vel: Vec<Point>, gravity: [f32; 3], frames: usize) -> CaseScene {
        let mut c = self.with(self.pos.clone(), vel, gravity, frames);
        c.scene.boundary.clear();
        c.scene.normals.clear();
        c.wall_free = true;
        c
    }

    /// Every velocity kicked by a quarter spacing per step in a random direction.
    fn kicked(&self, rng: &mut impl Rng) -> Vec<Point> {
        let axes = self.cfg.model.active_axes();
        let unit = self.spacing / self.dt();
        self.vel
            .iter()
            .map(|v| {
                let d = direction(rng, axes);
                [0, 1, 2].map(|a| v[a] + 0.25 * unit * d[a])
            })
            .collect()
    }

    fn build(&self, case: &str, long: usize, short: usize, seed: u64) -> Result<CaseScene, String> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let axes = self.cfg.model.active_axes();
        let g = self.scene.gravity;
        let (pos, vel) = (self.pos.clone(), self.vel.clone());
        let unit = self.spacing / self.dt();
        Ok(match case {
            "long" => self.with(pos, vel, g, long),
            "noise" => {
                // Gaussian position noise, σ = 0.1 spacing, on the active axes.
                let n = Normal::new(0.0f32, 0.1 * self.spacing).expect("σ > 0");
                let pos = pos
                    .iter()
                    .map(|p| {
                        let mut q = *p;
                        for &a in axes {
                            q[a] += n.sample(&mut rng);
                        }
                        q
                    })
                    .collect();
                self.with(pos, vel, g, short)
            }
            "kick" => self.with(pos, self.kicked(&mut rng), g, short),
            "gravity-x0" => self.with(pos, vel, [0.0; 3], short),
            "gravity-x3" => self.with(pos, vel, g.map(|c| 3.0 * c), short),
            "gravity-rotated" => {
                if self.cfg.model.dims < 2 {
                    return Err("1D: gravity has one direction".into());
                }
                self.with(pos, vel, rotate_z(g, 60.0), short)
            }
            "tiled-x10" => {
                // Ten copies side by side (1D: stacked), far enough apart that no layer of
                // the network sees two copies: 10× the particles in one scene.
                let axis = if self.cfg.model.dims >= 2 { 0 } else { 1 };
                let all = pos.iter().chain(&self.scene.boundary);
                let (lo, hi) =
                    all.fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| (l.min(p[axis]), h.max(p[axis])));
                let reach = self.cfg.model.channels.len() as f32 * self.cfg.model.widest_radius();
                let step = hi - lo + reach;
                let shift = |pts: &[Point], k: usize| -> Vec<Point> {
                    pts.iter()
                        .map(|p| {
                            let mut q = *p;
                            q[axis] += k as f32 * step;
                            q
                        })
                        .collect()
                };
                let tiles = 0..10;
                let mut c = self.with(
                    tiles.clone().flat_map(|k| shift(&pos, k)).collect(),
                    tiles.clone().flat_map(|_| vel.clone()).collect(),
                    g,
                    short,
                );
                c.mass = tiles.clone().flat_map(|_| self.mass.clone()).collect();
                c.scene.boundary = tiles.clone().flat_map(|k| shift(&self.scene.boundary, k)).collect();
                c.scene.normals = tiles.flat_map(|_| self.scene.normals.clone()).collect();
                c
            }
            "wall-impact" => {
                if self.scene.boundary.is_empty() {
                    return Err("the scene has no walls".into());
                }
                let gn = norm(g);
                let down = if gn > 0.0 { g.map(|c| c / gn) } else { [0.0, -1.0, 0.0] };
                // The whole fluid thrown at the floor at half a spacing per step.
                let vel = vec![down.map(|c| c * 0.5 * unit); pos.len()];
                self.with(pos, vel, g, short)
            }
            // The walls taken away: the fluid falls freely under the base gravity.
            "free-fall" => self.without_walls(vel, g, short),
            // No walls and no gravity, every particle kicked: nothing outside acts on the fluid.
            "weightless" => self.without_walls(self.kicked(&mut rng), [0.0; 3], short),
            "coincident" => {
                let n = pos.len() as f32;
                let c = [0, 1, 2].map(|a| pos.iter().map(|p| p[a]).sum::<f32>() / n);
                let mut s = self.with(vec![c; pos.len()], vec![[0.0; 3]; pos.len()], g, short);
                s.adversarial = true;
                s
            }
            "single" => {
                let mut s = self.with(vec![pos[0]], vec![vel[0]], g, short);
                s.adversarial = true;
                s
            }
            "empty" => {
                let mut s = self.with(Vec::new(), Vec::new(), g, short);
                s.adversarial = true;
                s
            }
            other => return Err(format!("unknown case `{other}` (cases: {})", CASES.join(", "))),
        })
    }
}

/// Runs one case and checks it against `bounds`.
fn run_case(
    model: &Model,
    base: &Base,
    name: &str,
    c: &CaseScene,
    bounds: &Bounds,
    picture: Option<&Path>,
) -> CaseReport {
    let t0 = std::time::Instant::now();
    let walls = Walls::new(&c.scene.boundary, &c.scene.normals).include(&c.pos);
    let up = base.up();
    let mass = total_mass(&c.mass);
    let dt = base.dt() as f64;
    let v_floor = 0.1 * (base.spacing / base.dt()) as f64;
    let v0 = c.vel.iter().map(|v| norm(*v) as f64).fold(0.0, f64::max);
    let ke0 = kinetic_energy(&c.vel, &c.mass);
    let p0 = momentum(&c.vel, &c.mass);
    let drop = walls.bbox.map(|b| extent_along(b, c.scene.gravity));
    // Tiled copies are compared with the base frame tiled the same way: same max density.
    let reference: &[Point] = &base.pos;
    let r0 = base.cfg.model.radii[0];
    let mut rep = CaseReport {
        case: name.into(),
        particles: c.pos.len(),
        frames: c.frames,
        adversarial: c.adversarial,
        wall_free: c.wall_free,
        max_momentum_drift: walls.is_empty().then_some(0.0),
        ..Default::default()
    };
    let mut density = Vec::with_capacity(c.frames);
    let mut last = c.pos.clone();
    // 1D: the picture is the whole rollout in space and time (a frame alone is a line of dots).
    let axis = match base.cfg.model.active_axes() {
        [a] if picture.is_some() => Some(*a),
        _ => None,
    };
    let mut history: Vec<Vec<f32>> = Vec::new();
    if let Some(a) = axis {
        history.push(c.pos.iter().map(|p| p[a]).collect());
    }
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        model.rollout(c, &mut |k, p, v| {
            rep.frames_done = k;
            let tunnelled = walls.tunnelled_particles(p, base.spacing, base.spacing);
            let (esc, tun) = (walls.escaped(p, base.spacing, up), tunnelled.len());
            if let (Some(&i), None) = (tunnelled.first(), rep.first_tunnelled) {
                rep.first_tunnelled = Some((i, p[i]));
            }
            rep.max_escaped = rep.max_escaped.max(esc);
            rep.max_tunnelled = rep.max_tunnelled.max(tun);
            if esc + tun > 0 && rep.first_lost_frame.is_none() {
                rep.first_lost_frame = Some(k);
            }
            if !c.adversarial {
                let d = max_density_deviation(p, reference, &c.scene.boundary, r0);
                if d > rep.max_density_error || k == 1 {
                    rep.max_density_error = d;
                    rep.max_density_frame = k;
                }
                density.push(d);
            }
            let t = k as f64 * dt;
            let budget = energy_budget(ke0, mass, c.scene.gravity, t, v0, drop, v_floor);
            let ratio = kinetic_energy(v, &c.mass) / budget;
            if ratio > rep.max_energy_ratio {
                rep.max_energy_ratio = ratio;
                rep.max_energy_frame = k;
            }
            if let Some(m) = rep.max_momentum_drift.as_mut() {
                *m = m.max(momentum_drift(p0, momentum(v, &c.mass), mass, c.scene.gravity, t, v0 + v_floor));
            }
            last = p.to_vec();
            if let Some(a) = axis {
                history.push(p.iter().map(|q| q[a]).collect());
            }
        })
    }));
    match result {
        Ok(Ok(())) => {}
        Ok(Err(e)) => rep.error = Some(e),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            rep.failures.push(format!("panicked: {msg}"));
        }
    }
    let tail = density.len().div_ceil(10);
    if tail > 0 {
        rep.density_tail = density[density.len() - tail..].iter().sum::<f64>() / tail as f64;
    }
    rep.seconds = t0.elapsed().as_secs_f64();
    if !c.adversarial {
        if let Some(e) = &rep.error {
            rep.failures.push(format!("stopped: {e}"));
        }
        let lost = rep.max_escaped + rep.max_tunnelled;
        if lost > bounds.escaped_or_tunnelled {
            let which = rep
                .first_tunnelled
                .map(|(i, p)| format!("; first tunnelled: particle {i} at {p:?}"))
                .unwrap_or_default();
            rep.failures.push(format!(
                "{} escaped + {} tunnelled particles > {} (first at frame {}{which})",
                rep.max_escaped,
                rep.max_tunnelled,
                bounds.escaped_or_tunnelled,
                rep.first_lost_frame.unwrap_or(0)
            ));
        }
        if !c.wall_free && !(rep.density_tail <= bounds.density_tail) {
            rep.failures.push(format!(
                "max-density error over the last 10 % {:.3} > {}",
                rep.density_tail, bounds.density_tail
            ));
        }
        if !(rep.max_energy_ratio <= bounds.energy_ratio) {
            rep.failures.push(format!(
                "kinetic energy {:.2}× the budget > {} (frame {})",
                rep.max_energy_ratio, bounds.energy_ratio, rep.max_energy_frame
            ));
        }
        if let Some(d) = rep.max_momentum_drift {
            if !(d <= bounds.momentum_drift) {
                rep.failures.push(format!("momentum drift {d:.2e} > {:.0e}", bounds.momentum_drift));
            }
        }
    }
    if let (Some(png), Some(a)) = (picture, axis) {
        if !c.pos.is_empty() {
            let walls: Vec<f32> = c.scene.boundary.iter().map(|p| p[a]).collect();
            let frame_on: Vec<f32> = walls.iter().copied().chain(c.pos.iter().map(|p| p[a])).collect();
            let _ = trajectories(png, &frame_on, &walls, &history, 512);
        }
    } else if let Some(png) = picture {
        if !c.pos.is_empty() {
            // Framed on the case's scene, so escaped particles show as red marks on the edge.
            let (wall, start) = (&c.scene.boundary[..], &c.pos[..]);
            let t = rep.frames_done as f64 * base.dt() as f64;
            let title = format!("{name}: frame {}, t = {t:.3} s", rep.frames_done);
            let layers = [(wall, WALL, "walls"), (start, TRUTH, "start"), (&last[..], PRED, "last frame")];
            let _ = crate::eval::picture::picture(png, &[wall, start], &layers, 512, &title);
        }
    }
    rep
}

/// Runs the suite on `scene` (frame 0 is the base state).
pub fn stress(
    model: &Model,
    cfg: &TrainConfig,
    scene: &SceneData,
    args: &StressArgs,
    out: &Path,
) -> Result<StressReport> {
    let f0 = &scene.frames[0];
    if f0.pos.is_empty() {
        bail!("{}: the base scene has no fluid particles", scene.file.display());
    }
    let spacing = median_spacing(&f0.pos).unwrap_or(cfg.model.radii[0] / 2.0);
    let mass = if f0.m.len() == f0.len() { f0.m.clone() } else { vec![1.0; f0.len()] };
    let base = Base { cfg, pos: f0.pos.clone(), vel: f0.vel.clone(), mass, scene: scene.scene.clone(), spacing };
    let bounds = Bounds {
        escaped_or_tunnelled: 0,
        density_tail: cfg.train.max_density_error as f64,
        energy_ratio: 2.0,
        momentum_drift: 1e-3,
    };
    let long = args.frames.unwrap_or(if cfg.model.dims == 3 { 1000 } else { 3200 });
    let chosen: Vec<&str> =
        if args.cases.is_empty() { CASES.to_vec() } else { args.cases.iter().map(|s| s.as_str()).collect() };
    if let Some(bad) = chosen.iter().find(|c| !CASES.contains(c)) {
        bail!("unknown case `{bad}` (cases: {})", CASES.join(", "));
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut cases = Vec::new();
    for name in &chosen {
        let rep = match base.build(name, long, args.short_frames, case_seed(args.seed, name)) {
            Ok(c) => run_case(model, &base, name, &c, &bounds, Some(&out.join(format!("{name}.png")))),
            Err(why) => CaseReport { case: name.to_string(), skipped: Some(why), ..Default::default() },
        };
        print_case(&rep);
        cases.push(rep);
    }
    Ok(StressReport { scene: scene.name(), spacing, bounds, cases })
}

/// The seed a case's perturbation draws from: `seed` plus the case's place in [`CASES`], not in
/// the `--cases` list, so a case run alone reproduces its result in the full suite.
fn case_seed(seed: u64, case: &str) -> u64 {
    let k = CASES.iter().position(|c| *c == case).expect("cases are checked against CASES");
    seed.wrapping_add(k as u64)
}

fn print_case(r: &CaseReport) {
    if let Some(why) = &r.skipped {
        println!("{:<16} skipped: {why}", r.case);
        return;
    }
    let verdict = match (r.passed(), r.adversarial, &r.error) {
        (false, _, _) => "FAIL",
        (true, true, Some(_)) => "ok (clear error)",
        (true, true, None) => "ok (finite)",
        (true, false, _) => "ok",
    };
    println!(
        "{:<16} {:>7} pts {:>5}/{:<5} frames  lost {:>4}  ρ-err max {:>7.3} (f {:>4}) tail {:>7.3}  KE/budget {:>6.2}  drift {:>9}  {:>6.1} s  {verdict}",
        r.case,
        r.particles,
        r.frames_done,
        r.frames,
        r.max_escaped + r.max_tunnelled,
        r.max_density_error,
        r.max_density_frame,
        r.density_tail,
        r.max_energy_ratio,
        r.max_momentum_drift.map(|d| format!("{d:.1e}")).unwrap_or("walls".into()),
        r.seconds
    );
    if let Some(e) = &r.error {
        println!("{:<16} └ {e}", "");
    }
    for f in &r.failures {
        println!("{:<16} └ bound broken: {f}", "");
    }
}
