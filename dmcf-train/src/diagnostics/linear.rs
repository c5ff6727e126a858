//! `dmcf linearise`: the linear stability of a model at rest. `dmcf stress` rolls perturbed
//! scenes out and checks bounds; this finds the model's own rest state of a scene (a fixed point
//! of its one-step map, by Newton's method) and the eigenvalues of the step's Jacobian there. A
//! mode with |λ| > 1 grows by |λ| every step from any perturbation, however small, until
//! nonlinearity stops it (jitter); |λ| ≤ 1 everywhere means the rest state is linearly stable.
//!
//! The state is `s = [x; v]` of the fluid particles on the model's active axes, `[2·N·D]`
//! (metres, m/s), and the step map `F(s)` is one frame of the model. Its Jacobian
//! `J = ∂F/∂s` `[2ND, 2ND]` comes from central differences (positions by ε, velocities by ε/dt),
//! so it needs no gradient through the convolutions' geometry (the fused kernels have none). The
//! map is only piecewise smooth (a particle crossing a voxel boundary of the hierarchy or a
//! kernel cell's centre bends or breaks it): a column whose forward and backward differences
//! disagree is counted as non-smooth. Our SPH solver is not linearised: its pressure iterations
//! stop at a tolerance, so its step is not differentiable at the scale of the step ε.
//!
//! Then the growing modes are seeded at a tiny amplitude and rolled out ([`Saturation`]): how
//! far from rest they end is the jitter the unstable rest state settles into.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use dmcf_core::simulator::Scene;
use dmcf_core::Point;
use dmcf_data::stability::median_spacing;
use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

use crate::diagnostics::stress::Model;
use crate::train::config::TrainConfig;
use crate::train::dataset::SceneData;

/// A step map on a flat state (`Err` when the model fails on that state).
pub type StepMap<'a> = dyn FnMut(&[f64]) -> Result<Vec<f64>, String> + 'a;

/// A central-difference Jacobian.
#[derive(Debug, Clone)]
pub struct Jacobian {
    /// `[n, n]`, `matrix[(i, k)] = ∂F_i/∂s_k`.
    pub matrix: DMatrix<f64>,
    /// `F(s)` at the point itself.
    pub value: Vec<f64>,
    /// Columns whose forward and backward differences differ by more than 10 % of the larger
    /// (the map jumps within ±h of the point along that coordinate).
    pub non_smooth: Vec<usize>,
}

/// The Jacobian of `f` at `s` by central differences with step `h[k]` along coordinate k
/// (2n + 1 evaluations).
pub fn jacobian(f: &mut StepMap, s: &[f64], h: &[f64]) -> Result<Jacobian, String> {
    let n = s.len();
    assert_eq!(h.len(), n, "one step per coordinate");
    let value = f(s)?;
    let m = value.len();
    let mut matrix = DMatrix::zeros(m, n);
    let mut non_smooth = Vec::new();
    let mut p = s.to_vec();
    for k in 0..n {
        p[k] = s[k] + h[k];
        let up = f(&p)?;
        p[k] = s[k] - h[k];
        let down = f(&p)?;
        p[k] = s[k];
        let (mut fwd, mut bwd, mut gap) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..m {
            let (a, b) = ((up[i] - value[i]) / h[k], (value[i] - down[i]) / h[k]);
            matrix[(i, k)] = 0.5 * (a + b);
            fwd = fwd.max(a.abs());
            bwd = bwd.max(b.abs());
            gap = gap.max((a - b).abs());
        }
        if gap > 0.1 * fwd.max(bwd) {
            non_smooth.push(k);
        }
    }
    Ok(Jacobian { matrix, value, non_smooth })
}

/// The result of [`rest_state`].
#[derive(Debug, Clone)]
pub struct RestState {
    pub state: Vec<f64>,
    /// The Jacobian at `state`.
    pub jacobian: Jacobian,
    pub iterations: usize,
    /// `max |F(s) − s|`, each coordinate times its `scale` (metres for a state of positions and
    /// velocities with scale 1 and dt).
    pub residual: f64,
    pub converged: bool,
}

/// `max_k |a_k − b_k| · scale_k`.
fn scaled_gap(a: &[f64], b: &[f64], scale: &[f64]) -> f64 {
    a.iter().zip(b).zip(scale).map(|((x, y), w)| ((x - y) * w).abs()).fold(0.0, f64::max)
}

/// A fixed point `F(s) = s` near `s0` by Newton's method on `F(s) − s` (Jacobians by
/// [`jacobian`] with steps `h`), halving a step that does not lower the residual (at most 8
/// times). Stops when the residual (see [`RestState::residual`]) is below `tol` or after
/// `max_iter` steps; the residual says how close the result is.
pub fn rest_state(
    f: &mut StepMap,
    s0: &[f64],
    h: &[f64],
    scale: &[f64],
    max_iter: usize,
    tol: f64,
) -> Result<RestState, String> {
    let n = s0.len();
    let mut s = s0.to_vec();
    let mut jac = jacobian(f, &s, h)?;
    let mut residual = scaled_gap(&jac.value, &s, scale);
    let mut iterations = 0;
    while iterations < max_iter && residual > tol {
        let a = &jac.matrix - DMatrix::identity(n, n);
        let g = DVector::from_iterator(n, jac.value.iter().zip(&s).map(|(fv, sv)| sv - fv));
        let Some(step) = a.lu().solve(&g) else { break };
        let mut t = 1.0;
        let mut next = None;
        for _ in 0..=8 {
            let trial: Vec<f64> = s.iter().zip(step.iter()).map(|(sv, d)| sv + t * d).collect();
            if let Ok(ft) = f(&trial) {
                let r = scaled_gap(&ft, &trial, scale);
                if r < residual {
                    next = Some((trial, r));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((trial, r)) = next else { break };
        s = trial;
        residual = r;
        iterations += 1;
        jac = jacobian(f, &s, h)?;
    }
    Ok(RestState { state: s, jacobian: jac, iterations, converged: residual <= tol, residual })
}

/// The eigenvalues of `j`, largest modulus first (real Schur form; `None` if it does not
/// converge).
pub fn eigenvalues(j: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let schur = nalgebra::linalg::Schur::try_new(j.clone(), 1e-12, 100_000)?;
    let mut ev: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    Some(ev)
}

/// The eigenvector of `j` for its eigenvalue `lambda`, by inverse iteration (largest entry 1).
pub fn eigenvector(j: &DMatrix<f64>, lambda: Complex<f64>) -> Vec<Complex<f64>> {
    let n = j.nrows();
    // Shifted a hair off λ so that J − μI is invertible; the iteration then converges to λ's
    // eigenvector at once.
    let mu = lambda * (1.0 + 1e-9) + Complex::new(1e-12, 1e-12);
    let a = j.map(|x| Complex::new(x, 0.0)) - DMatrix::<Complex<f64>>::identity(n, n) * mu;
    let lu = a.lu();
    let mut v = DVector::from_element(n, Complex::new(1.0, 0.3));
    for _ in 0..4 {
        let Some(w) = lu.solve(&v) else { break };
        let big = w.iter().map(|c| c.norm()).fold(0.0, f64::max);
        if !(big > 0.0 && big.is_finite()) {
            break;
        }
        v = w / Complex::new(big, 0.0);
    }
    // Rotate so that the largest entry is real and positive.
    let top = v.iter().copied().max_by(|a, b| a.norm().total_cmp(&b.norm())).unwrap_or(Complex::new(1.0, 0.0));
    let phase = if top.norm() > 0.0 { top.conj() / top.norm() } else { Complex::new(1.0, 0.0) };
    v.iter().map(|c| c * phase).collect()
}

/// One eigenvalue, as modulus and frequency.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Mode {
    /// |λ|: the factor the mode grows (> 1) or decays (< 1) by per step.
    pub modulus: f64,
    /// arg λ / 2π in [0, 0.5]: 0 = a monotone drift, 0.5 = a sign flip every step.
    pub cycles_per_step: f64,
    pub re: f64,
    pub im: f64,
    /// Where the mode's position amplitude is, amplitude²-weighted (metres; in `top` only).
    pub centre: Option<Point>,
}

impl Mode {
    fn of(l: Complex<f64>) -> Self {
        Mode {
            modulus: l.norm(),
            cycles_per_step: l.arg().abs() / std::f64::consts::TAU,
            re: l.re,
            im: l.im,
            centre: None,
        }
    }
}

/// The position amplitude per particle of a mode of a flat state of `d` axes (largest 1).
fn amplitude(mode: &[Complex<f64>], n: usize, d: usize) -> Vec<f64> {
    let amp: Vec<f64> = (0..n).map(|i| (0..d).map(|k| mode[i * d + k].norm_sqr()).sum::<f64>().sqrt()).collect();
    let top = amp.iter().copied().fold(0.0, f64::max);
    amp.iter().map(|a| if top > 0.0 { a / top } else { 0.0 }).collect()
}

/// The amplitude²-weighted mean of `pos`.
fn centre_of(pos: &[Point], amp: &[f64]) -> Point {
    let w: f64 = amp.iter().map(|a| a * a).sum();
    [0, 1, 2]
        .map(|a| (pos.iter().zip(amp).map(|(p, m)| p[a] as f64 * m * m).sum::<f64>() / w.max(f64::MIN_POSITIVE)) as f32)
}

/// The report of `dmcf linearise`.
#[derive(Debug, Clone, Serialize)]
pub struct LinearReport {
    pub scene: String,
    pub model: String,
    /// m/s².
    pub gravity: [f32; 3],
    pub particles: usize,
    /// 2·N·D.
    pub dimension: usize,
    /// The scene's median particle spacing (metres).
    pub spacing: f64,
    /// Finite-difference step of the positions (metres; velocities: this over dt).
    pub eps: f64,
    pub newton_iterations: usize,
    /// `max |F(s) − s|` at the rest state (metres; velocities times dt).
    pub residual: f64,
    pub converged: bool,
    /// Largest distance a particle moved from frame 0 to the rest state (metres).
    pub max_shift: f64,
    /// Largest |λ| with step ε, and with ε/2 (their difference is the finite differences' error).
    pub spectral_radius: f64,
    pub spectral_radius_half_eps: f64,
    /// A mode grows when |λ| > 1 + tolerance.
    pub tolerance: f64,
    pub non_smooth_columns: usize,
    /// The 10 largest eigenvalues (a complex pair counted once).
    pub top: Vec<Mode>,
    /// How many eigenvalues (pairs counted twice) have |λ| > 1 + tolerance.
    pub growing: usize,
    /// The dominant mode's position amplitude per particle (largest 1), in the scene's order.
    pub dominant_amplitude: Vec<f64>,
    /// The amplitude-weighted centre of the dominant mode (metres).
    pub dominant_centre: Point,
    /// The rest state's positions (metres).
    pub rest_positions: Vec<Point>,
    /// Where the growing modes go when left to grow.
    pub saturation: Saturation,
    pub stable: bool,
}

/// The growing modes left to grow: the rest state displaced along their sum (real parts, so
/// that the largest particle moves `seed` metres; the dominant mode when none grows), rolled
/// out `frames` frames. An unstable rest state grows until nonlinearity stops it:
/// `amplitude_max` is the jitter it settles into.
#[derive(Debug, Clone, Serialize)]
pub struct Saturation {
    /// Metres.
    pub seed: f64,
    pub frames: usize,
    /// Largest distance of a particle from the rest state over the last half of the frames
    /// (metres; `None` if the rollout failed).
    pub amplitude_max: Option<f64>,
    /// Root mean square of that distance over the particles and the last half of the frames.
    pub amplitude_rms: Option<f64>,
    /// Root mean square of a particle's motion per frame over the last half, over dt (m/s):
    /// what jitters, as against a drift to another rest state.
    pub speed_rms: Option<f64>,
    /// The rollout's error, if any (a particle left the domain as NaN, …).
    pub error: Option<String>,
}

/// The eigenvalues a report describes, each with its eigenvector: the `k` largest and every one
/// above `growing`, a complex-conjugate pair once (the one with im ≥ 0), largest first. `ev` as
/// from [`eigenvalues`].
fn modes_of(j: &DMatrix<f64>, ev: &[Complex<f64>], k: usize, growing: f64) -> Vec<(Complex<f64>, Vec<Complex<f64>>)> {
    ev.iter()
        .copied()
        .filter(|l| l.im >= 0.0)
        .enumerate()
        .filter(|(i, l)| *i < k || l.norm() > growing)
        .map(|(_, l)| (l, eigenvector(j, l)))
        .collect()
}

/// Positions and velocities on `axes` ↔ a flat state `[x; v]` (`[2·N·D]`); the other axes of
/// the positions come from `template`, of the velocities 0.
pub struct StateLayout {
    pub axes: &'static [usize],
    pub template: Vec<Point>,
}

impl StateLayout {
    pub fn flatten(&self, pos: &[Point], vel: &[Point]) -> Vec<f64> {
        let axes = self.axes;
        let flat = |p: &[Point]| p.iter().flat_map(|q| axes.iter().map(move |&a| q[a] as f64)).collect::<Vec<_>>();
        let mut s = flat(pos);
        s.extend(flat(vel));
        s
    }
    pub fn unflatten(&self, s: &[f64]) -> (Vec<Point>, Vec<Point>) {
        let (n, d) = (self.template.len(), self.axes.len());
        let read = |part: &[f64], base: &[Point]| -> Vec<Point> {
            (0..n)
                .map(|i| {
                    let mut q = base[i];
                    for (k, &a) in self.axes.iter().enumerate() {
                        q[a] = part[i * d + k] as f32;
                    }
                    q
                })
                .collect()
        };
        let zero = vec![[0.0; 3]; n];
        (read(&s[..n * d], &self.template), read(&s[n * d..], &zero))
    }
}

/// One frame of `model` in `scene` as a map of flat states.
pub fn step_map<'a>(
    model: &'a Model,
    scene: &'a Scene,
    layout: &'a StateLayout,
) -> impl FnMut(&[f64]) -> Result<Vec<f64>, String> + 'a {
    move |s: &[f64]| {
        let (p, v) = layout.unflatten(s);
        let (p1, v1) = model.step_once(scene, &p, &v)?;
        Ok(layout.flatten(&p1, &v1))
    }
}

/// Linearises `model` at the rest state nearest frame 0 of `scene` (gravity times
/// `args.gravity_scale`).
pub fn linearise(model: &Model, cfg: &TrainConfig, scene: &SceneData, args: &LineariseArgs) -> Result<LinearReport> {
    let f0 = &scene.frames[0];
    if f0.pos.is_empty() {
        bail!("{}: the scene has no fluid particles", scene.file.display());
    }
    let axes = cfg.model.active_axes();
    let (n, d) = (f0.pos.len(), axes.len());
    let dim = 2 * n * d;
    if dim > args.max_dim {
        bail!(
            "{}: {n} particles × {d} axes give a {dim}-dimensional state, above --max-dim {} (the \
             dense Jacobian costs 2·{dim} + 1 steps and its eigenvalues O({dim}³)): take a smaller scene",
            scene.file.display(),
            args.max_dim
        );
    }
    if !(args.eps > 0.0 && args.eps.is_finite()) {
        bail!("--eps must be a positive number of spacings, got {}", args.eps);
    }
    let spacing = median_spacing(&f0.pos).unwrap_or(cfg.model.radii[0] / 2.0) as f64;
    let dt = cfg.model.dt as f64;
    let gravity = scene.scene.gravity.map(|c| c * args.gravity_scale);
    let sc = Scene { gravity, ..scene.scene.clone() };
    let layout = StateLayout { axes, template: f0.pos.clone() };
    let mut f = step_map(model, &sc, &layout);
    let s0 = layout.flatten(&f0.pos, &f0.vel);
    let eps = args.eps * spacing;
    let h: Vec<f64> = (0..dim).map(|k| if k < n * d { eps } else { eps / dt }).collect();
    let scale: Vec<f64> = (0..dim).map(|k| if k < n * d { 1.0 } else { dt }).collect();
    // f32 positions resolve ~1e-7 of their magnitude; the rest state cannot be closer than that.
    let tol = 1e-4 * spacing;
    let rest = rest_state(&mut f, &s0, &h, &scale, args.newton, tol).map_err(anyhow::Error::msg)?;
    let ev = eigenvalues(&rest.jacobian.matrix).context("the Jacobian's eigenvalues did not converge")?;
    let half: Vec<f64> = h.iter().map(|x| 0.5 * x).collect();
    let j_half = jacobian(&mut f, &rest.state, &half).map_err(anyhow::Error::msg)?;
    let ev_half = eigenvalues(&j_half.matrix).context("the Jacobian's eigenvalues did not converge")?;
    let rho = ev[0].norm();
    let growing_above = 1.0 + args.tolerance;
    let modes = modes_of(&rest.jacobian.matrix, &ev, 10, growing_above);
    let amp = amplitude(&modes[0].1, n, d);
    let (rest_pos, _) = layout.unflatten(&rest.state);
    let centre = centre_of(&rest_pos, &amp);
    let top: Vec<Mode> = modes
        .iter()
        .take(10)
        .map(|(l, v)| Mode { centre: Some(centre_of(&rest_pos, &amplitude(v, n, d))), ..Mode::of(*l) })
        .collect();
    let max_shift = rest_pos
        .iter()
        .zip(&f0.pos)
        .map(|(a, b)| (0..3).map(|k| ((a[k] - b[k]) as f64).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    let growing = ev.iter().filter(|l| l.norm() > growing_above).count();
    let seed = args.seed_amplitude * spacing;
    let seeded = seed_modes(&modes, growing_above, n * d, d);
    let saturation = grow(&mut f, &rest.state, &seeded, n * d, d, seed, args.grow_frames, dt);
    Ok(LinearReport {
        scene: scene.name(),
        model: String::new(),
        gravity,
        particles: n,
        dimension: dim,
        spacing,
        eps,
        newton_iterations: rest.iterations,
        residual: rest.residual,
        converged: rest.converged,
        max_shift,
        spectral_radius: rho,
        spectral_radius_half_eps: ev_half[0].norm(),
        tolerance: args.tolerance,
        non_smooth_columns: rest.jacobian.non_smooth.len(),
        top,
        growing,
        dominant_amplitude: amp,
        dominant_centre: centre,
        rest_positions: rest_pos,
        saturation,
        stable: growing == 0,
    })
}

/// The perturbation [`Saturation`] starts from: the sum of the real parts of the eigenvectors of
/// every mode above `growing`, each scaled so that its largest particle displacement is 1 (the
/// first, dominant, mode alone when none grows). `modes` as from [`modes_of`].
fn seed_modes(modes: &[(Complex<f64>, Vec<Complex<f64>>)], growing: f64, npos: usize, d: usize) -> Vec<Complex<f64>> {
    let chosen: Vec<&Vec<Complex<f64>>> = modes.iter().filter(|(l, _)| l.norm() > growing).map(|(_, v)| v).collect();
    let chosen = if chosen.is_empty() { vec![&modes[0].1] } else { chosen };
    let mut sum = vec![Complex::new(0.0, 0.0); modes[0].1.len()];
    for v in chosen {
        let top =
            (0..npos / d).map(|i| (0..d).map(|k| v[i * d + k].re.powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        if top > 0.0 {
            sum.iter_mut().zip(v).for_each(|(s, c)| *s += Complex::new(c.re / top, 0.0));
        }
    }
    sum
}

impl Saturation {
    /// `Err` when the modes ended farther than `bound` spacings (of `spacing` metres) from rest
    /// or their rollout failed (`--max-amplitude`).
    pub fn within(&self, bound: f64, spacing: f64) -> Result<(), String> {
        match self.amplitude_max {
            Some(a) if a <= bound * spacing => Ok(()),
            Some(a) => Err(format!(
                "the growing modes grew to {a:.2e} m = {:.3} spacings from rest, above --max-amplitude {bound}",
                a / spacing
            )),
            None => Err(format!("the seeded modes' rollout failed: {}", self.error.as_deref().unwrap_or("?"))),
        }
    }
}

/// [`Saturation`] of the mode `mode` (a complex eigenvector of the flat state, the first
/// `npos` entries positions of `d` axes) from `rest`.
#[allow(clippy::too_many_arguments)]
fn grow(
    f: &mut StepMap,
    rest: &[f64],
    mode: &[Complex<f64>],
    npos: usize,
    d: usize,
    seed: f64,
    frames: usize,
    dt: f64,
) -> Saturation {
    let dist = |s: &[f64], i: usize| (0..d).map(|k| (s[i * d + k] - rest[i * d + k]).powi(2)).sum::<f64>().sqrt();
    let u: Vec<f64> = mode.iter().map(|c| c.re).collect();
    let top = (0..npos / d).map(|i| (0..d).map(|k| u[i * d + k].powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
    let scale = if top > 0.0 { seed / top } else { 0.0 };
    let mut s: Vec<f64> = rest.iter().zip(&u).map(|(r, a)| r + scale * a).collect();
    let (mut max, mut sq, mut moved, mut count) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for k in 1..=frames {
        let next = match f(&s) {
            Ok(next) => next,
            Err(e) => {
                let error = Some(format!("frame {k}: {e}"));
                return Saturation { seed, frames, amplitude_max: None, amplitude_rms: None, speed_rms: None, error };
            }
        };
        if 2 * k > frames {
            for i in 0..npos / d {
                let r = dist(&next, i);
                max = max.max(r);
                sq += r * r;
                moved += (0..d).map(|a| (next[i * d + a] - s[i * d + a]).powi(2)).sum::<f64>();
                count += 1;
            }
        }
        s = next;
    }
    let mean = |x: f64| if count > 0 { (x / count as f64).sqrt() } else { 0.0 };
    Saturation {
        seed,
        frames,
        amplitude_max: Some(max),
        amplitude_rms: Some(mean(sq)),
        speed_rms: Some(mean(moved) / dt),
        error: None,
    }
}

/// Options of `dmcf linearise`.
#[derive(clap::Args, Debug)]
pub struct LineariseArgs {
    /// Training config (`configs/*.toml`): the model, its data and where its run lives.
    pub config: PathBuf,
    #[command(flatten)]
    pub checkpoint: crate::arg_values::CheckpointArg,
    /// Scene whose frame 0 starts the search for the rest state (default: the first scene of
    /// the evaluation split).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The scene's gravity times this (3: the stress suite's `gravity-x3`).
    #[arg(long, default_value_t = 1.0, value_parser = crate::arg_values::non_negative_f32, allow_hyphen_values = true)]
    pub gravity_scale: f32,
    /// Finite-difference step of the positions, in particle spacings (of the velocities: the
    /// same over dt).
    #[arg(long, default_value_t = 0.005, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub eps: f64,
    /// Newton iterations towards the model's rest state (0: linearise at frame 0 as it is).
    #[arg(long, default_value_t = 10)]
    pub newton: usize,
    /// The growing modes' seed, in spacings: the largest particle displacement it starts from.
    #[arg(long, default_value_t = 0.001, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub seed_amplitude: f64,
    /// Frames the seeded modes grow for.
    #[arg(long, default_value_t = 100, value_parser = crate::arg_values::at_least_one)]
    pub grow_frames: usize,
    /// A mode grows when |λ| > 1 + this.
    #[arg(long, default_value_t = 0.01, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub tolerance: f64,
    /// Largest state dimension 2·N·D accepted.
    #[arg(long, default_value_t = 2000, value_parser = crate::arg_values::at_least_one)]
    pub max_dim: usize,
    /// Report as JSON here (`-`: standard output; default `<train.out>/linearise.json`).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Exit non-zero when the seeded modes end farther than this many spacings from
    /// the rest state (or its rollout fails); without it the command only reports.
    #[arg(long, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub max_amplitude: Option<f64>,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Symplectic Euler of a chain of `n` unit masses between two fixed walls, springs `k`,
    /// damping `c`: `v' = v − dt (K x + c v)`, `x' = x + dt v'`, state `[x; v]`.
    fn chain(n: usize, k: f64, c: f64, dt: f64) -> impl FnMut(&[f64]) -> Result<Vec<f64>, String> {
        move |s: &[f64]| {
            let (x, v) = s.split_at(n);
            let at = |i: isize| if i < 0 || i as usize >= n { 0.0 } else { x[i as usize] };
            let v1: Vec<f64> = (0..n)
                .map(|i| {
                    let ii = i as isize;
                    let force = k * (at(ii - 1) - 2.0 * x[i] + at(ii + 1)) - c * v[i];
                    v[i] + dt * force
                })
                .collect();
            let mut out: Vec<f64> = x.iter().zip(&v1).map(|(xi, vi)| xi + dt * vi).collect();
            out.extend(v1);
            Ok(out)
        }
    }

    /// The chain's step eigenvalues: per normal mode ω² = 4k sin²(mπ / 2(n+1)), the roots of
    /// λ² − (2 − dt²ω² − c dt) λ + (1 − c dt).
    fn chain_eigenvalues(n: usize, k: f64, c: f64, dt: f64) -> Vec<Complex<f64>> {
        let mut out = Vec::new();
        for m in 1..=n {
            let w2 = 4.0 * k * (m as f64 * std::f64::consts::PI / (2.0 * (n as f64 + 1.0))).sin().powi(2);
            let (tr, det) = (2.0 - dt * dt * w2 - c * dt, 1.0 - c * dt);
            let disc = Complex::new(tr * tr - 4.0 * det, 0.0).sqrt();
            out.push((Complex::new(tr, 0.0) + disc) / 2.0);
            out.push((Complex::new(tr, 0.0) - disc) / 2.0);
        }
        out.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        out
    }

    #[test]
    fn the_spectrum_of_a_damped_chain_is_its_normal_modes() {
        // Stable: dt²ω² < 4 for every mode; damped: every |λ| = √(1 − c dt) or below.
        let (n, k, c, dt) = (12, 400.0, 2.0, 0.04);
        let mut f = chain(n, k, c, dt);
        let s: Vec<f64> = (0..2 * n).map(|i| 0.01 * (i as f64).sin()).collect();
        let j = jacobian(&mut f, &s, &vec![1e-4; 2 * n]).unwrap();
        assert!(j.non_smooth.is_empty());
        let ev = eigenvalues(&j.matrix).unwrap();
        let exact = chain_eigenvalues(n, k, c, dt);
        for (a, b) in ev.iter().zip(&exact) {
            assert!((a.norm() - b.norm()).abs() < 1e-8, "{a} vs {b}");
        }
        assert!((ev[0].norm() - (1.0 - c * dt).sqrt()).abs() < 1e-8);
        assert!(ev[0].norm() < 1.0);
        // Too stiff for the step: the fastest mode's dt²ω² = 16 k dt² sin²(…) > 4 − 2 c dt, a real
        // eigenvalue below −1 (a sign flip every step that grows).
        let (k, dt) = (1600.0, 0.05);
        let mut f = chain(n, k, c, dt);
        let j = jacobian(&mut f, &s, &vec![1e-4; 2 * n]).unwrap();
        let ev = eigenvalues(&j.matrix).unwrap();
        let exact = chain_eigenvalues(n, k, c, dt);
        assert!(exact[0].norm() > 1.0 && exact[0].re < -1.0);
        assert!((ev[0].norm() - exact[0].norm()).abs() < 1e-6 * exact[0].norm(), "{} vs {}", ev[0], exact[0]);
        let m = Mode::of(ev[0]);
        assert!((m.cycles_per_step - 0.5).abs() < 1e-9, "{m:?}");
        // Its eigenvector alternates in sign from mass to mass (the chain's fastest mode).
        let v = eigenvector(&j.matrix, ev[0]);
        let signs: Vec<bool> = v[..n].iter().map(|z| z.re > 0.0).collect();
        assert!(signs.windows(2).all(|w| w[0] != w[1]), "{signs:?}");
        let vj = j.matrix.map(|x| Complex::new(x, 0.0)) * DVector::from_vec(v.clone());
        for (a, b) in vj.iter().zip(&v) {
            assert!((a - b * ev[0]).norm() < 1e-6, "J v = λ v");
        }
    }

    #[test]
    fn newton_finds_a_standing_column_under_a_nonlinear_spring_law() {
        // n masses stacked on a floor at 0, springs of rest length 1 pushing with
        // F(d) = k (1 − d) + k3 (1 − d)³, gravity g, damped: the spring under the j-th mass from
        // the top carries j·g, so its length solves F(d) = j g (bisection below).
        let (n, k, k3, g, c, dt) = (6usize, 50.0, 400.0, 1.0, 1.0, 0.02);
        let spring = move |d: f64| k * (1.0 - d) + k3 * (1.0 - d).powi(3);
        let mut f = move |s: &[f64]| -> Result<Vec<f64>, String> {
            let (x, v) = s.split_at(n);
            let v1: Vec<f64> = (0..n)
                .map(|i| {
                    let below = if i == 0 { x[0] } else { x[i] - x[i - 1] };
                    let up = spring(below) - if i + 1 < n { spring(x[i + 1] - x[i]) } else { 0.0 };
                    v[i] + dt * (up - g - c * v[i])
                })
                .collect();
            let mut out: Vec<f64> = x.iter().zip(&v1).map(|(xi, vi)| xi + dt * vi).collect();
            out.extend(v1);
            Ok(out)
        };
        let mut expect = Vec::new();
        let mut top = 0.0;
        for i in 0..n {
            let load = (n - i) as f64 * g;
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if spring(mid) > load {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            top += 0.5 * (lo + hi);
            expect.push(top);
        }
        // Start from the uncompressed column at rest.
        let s0: Vec<f64> = (0..2 * n).map(|i| if i < n { (i + 1) as f64 } else { 0.0 }).collect();
        let scale: Vec<f64> = (0..2 * n).map(|i| if i < n { 1.0 } else { dt }).collect();
        let r = rest_state(&mut f, &s0, &vec![1e-6; 2 * n], &scale, 20, 1e-10).unwrap();
        assert!(r.converged && r.iterations >= 2, "{} iterations, residual {}", r.iterations, r.residual);
        for (a, b) in r.state[..n].iter().zip(&expect) {
            assert!((a - b).abs() < 1e-8, "{a} vs {b}");
        }
        assert!(r.state[n..].iter().all(|v| v.abs() < 1e-8));
        // The damped column is stable at rest.
        assert!(eigenvalues(&r.jacobian.matrix).unwrap()[0].norm() < 1.0);
    }

    #[test]
    fn a_flip_instability_saturates_on_its_two_cycle() {
        // x' = −a x + b x³: 0 is unstable (λ = −a, a sign flip that grows), the two-cycle
        // ±√((a − 1)/b) is stable for 1 < a < 2 (superstable at a = 1.5).
        let (a, b) = (1.5, 4.0);
        let mut f = move |s: &[f64]| -> Result<Vec<f64>, String> { Ok(vec![-a * s[0] + b * s[0].powi(3), 0.0]) };
        let rest = [0.0, 0.0];
        let j = jacobian(&mut f, &rest, &[1e-6, 1e-6]).unwrap();
        let ev = eigenvalues(&j.matrix).unwrap();
        assert!((ev[0].re + a).abs() < 1e-9 && Mode::of(ev[0]).cycles_per_step == 0.5);
        let mode = eigenvector(&j.matrix, ev[0]);
        let sat = grow(&mut f, &rest, &mode, 1, 1, 1e-6, 100, 0.5);
        let cycle = ((a - 1.0) / b).sqrt();
        let (max, rms) = (sat.amplitude_max.unwrap(), sat.amplitude_rms.unwrap());
        assert!((max - cycle).abs() < 1e-9 && (rms - cycle).abs() < 1e-9, "{sat:?} vs {cycle}");
        // `--max-amplitude` in spacings of 0.1: the cycle (0.354) is within 4 spacings, not 3.
        assert!(sat.within(4.0, 0.1).is_ok());
        let err = sat.within(3.0, 0.1).unwrap_err();
        assert!(err.contains("above --max-amplitude 3"), "{err}");
        // On the two-cycle every frame moves by twice the amplitude: 2 · cycle / dt.
        assert!((sat.speed_rms.unwrap() - 2.0 * cycle / 0.5).abs() < 1e-9, "{sat:?}");
        // Beyond the cycle's basin (|x| > √((a + 1)/b)) the rollout diverges: a clear error, not NaN.
        let mut f = move |s: &[f64]| -> Result<Vec<f64>, String> {
            let x = -a * s[0] + b * s[0].powi(3);
            if x.is_finite() {
                Ok(vec![x, 0.0])
            } else {
                Err("non-finite".into())
            }
        };
        let sat = grow(&mut f, &rest, &mode, 1, 1, 1.0, 100, 0.5);
        assert!(sat.amplitude_max.is_none() && sat.error.as_deref().unwrap().contains("non-finite"), "{sat:?}");
        // `--max-amplitude`: the failed rollout is an error naming it.
        assert!(sat.within(10.0, 1.0).unwrap_err().contains("non-finite"));
    }

    #[test]
    fn a_jump_within_the_step_is_reported_as_non_smooth() {
        // F jumps by 0.01 where s₀ crosses 0.1; at s₀ = 0.1 − h/2 only column 0 sees it.
        let mut f =
            |s: &[f64]| -> Result<Vec<f64>, String> { Ok(vec![0.5 * s[0] + 0.01 * (s[0] / 0.1).floor(), s[1]]) };
        let h = 1e-4;
        let j = jacobian(&mut f, &[0.1 - 0.5 * h, 0.3], &[h, h]).unwrap();
        assert_eq!(j.non_smooth, vec![0]);
        let j = jacobian(&mut f, &[0.05, 0.3], &[h, h]).unwrap();
        assert!(j.non_smooth.is_empty());
        assert!((j.matrix[(0, 0)] - 0.5).abs() < 1e-9 && (j.matrix[(1, 1)] - 1.0).abs() < 1e-9);
    }
}
