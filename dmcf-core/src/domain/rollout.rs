//! Stepping one process's part of a decomposed scene (see [`crate::domain`]).

use burn::prelude::*;
use burn::tensor::TensorData;

use super::{Exchange, Slabs};
use crate::device::host_f32;
use crate::integrator::Integrator;
use crate::neighbors::Point;
use crate::network::frame::{scene_frame, FrameError};
use crate::network::{Network, Variant};
use crate::simulator::{first_non_finite, host_points, step_with_frame, tensor_points, Scene, SimError, StepTimes};

/// Why a decomposed rollout stopped.
#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("step {step}: {source}")]
    Frame { step: usize, source: FrameError },
    #[error("step {step}: the process of rank {rank} failed (its own message says why)")]
    Elsewhere { step: usize, rank: usize },
    #[error("{0}")]
    Input(String),
}

/// The particles one process owns: global ids (the row in the whole scene), positions (metres),
/// velocities (m/s) and, for a network that reads past velocities (GNS), those
/// (`history_width` values per row, most recent first).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Part {
    pub ids: Vec<u64>,
    pub pos: Vec<Point>,
    pub vel: Vec<Point>,
    pub history: Vec<f32>,
    pub history_width: usize,
}

impl Part {
    /// The rows of the whole scene `(pos, vel)` that slab `part` of `slabs` owns.
    pub fn of_scene(slabs: &Slabs, part: usize, pos: &[Point], vel: &[Point]) -> Part {
        let ids: Vec<u64> = (0..pos.len()).filter(|&i| slabs.owner(&pos[i]) == part).map(|i| i as u64).collect();
        Part {
            pos: ids.iter().map(|&i| pos[i as usize]).collect(),
            vel: ids.iter().map(|&i| vel[i as usize]).collect(),
            ids,
            history: Vec::new(),
            history_width: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    fn row_len(&self) -> usize {
        7 + self.history_width
    }

    /// Row `i` as sent: id, position, velocity, history.
    fn push_row(&self, i: usize, out: &mut Vec<f64>) {
        out.push(self.ids[i] as f64);
        out.extend(self.pos[i].iter().chain(&self.vel[i]).map(|&v| v as f64));
        let w = self.history_width;
        out.extend(self.history[i * w..(i + 1) * w].iter().map(|&v| v as f64));
    }

    fn push_from(&mut self, row: &[f64]) {
        self.ids.push(row[0] as u64);
        self.pos.push([row[1] as f32, row[2] as f32, row[3] as f32]);
        self.vel.push([row[4] as f32, row[5] as f32, row[6] as f32]);
        self.history.extend(row[7..].iter().map(|&v| v as f32));
    }

    /// Appends row `i` of `src` (same history width).
    fn copy_row(&mut self, src: &Part, i: usize) {
        let w = src.history_width;
        self.ids.push(src.ids[i]);
        self.pos.push(src.pos[i]);
        self.vel.push(src.vel[i]);
        self.history.extend_from_slice(&src.history[i * w..(i + 1) * w]);
    }

    /// The rows in order of id (the order a rollout keeps, whatever arrived when).
    fn sorted(self) -> Part {
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by_key(|&i| self.ids[i]);
        let w = self.history_width;
        Part {
            ids: order.iter().map(|&i| self.ids[i]).collect(),
            pos: order.iter().map(|&i| self.pos[i]).collect(),
            vel: order.iter().map(|&i| self.vel[i]).collect(),
            history: order.iter().flat_map(|&i| self.history[i * w..(i + 1) * w].iter().copied()).collect(),
            history_width: w,
        }
    }

    fn empty_like(&self) -> Part {
        Part { history_width: self.history_width, ..Part::default() }
    }

    fn append(&mut self, other: &Part) {
        self.ids.extend(&other.ids);
        self.pos.extend(&other.pos);
        self.vel.extend(&other.vel);
        self.history.extend(&other.history);
    }
}

/// The halo of one step: the network's receptive field plus twice the largest predictor move
/// of any particle along the cut axis (the network reads x*, the slabs are cut at x), with
/// a relative 1e-5 for rounding.
fn halo(network: &Network, slabs: &Slabs, part: &Part, gravity: [f32; 3], exchange: &dyn Exchange) -> f32 {
    let cfg = &network.config;
    let a = slabs.axis;
    let dtg = cfg.dt * gravity[a];
    let mut m = [0.0f64];
    for v in &part.vel {
        let vs = v[a] + dtg;
        let d = match cfg.integrator {
            Integrator::Euler => cfg.dt * vs,
            Integrator::Trapezoid => cfg.dt * (vs + v[a]) / 2.0,
        };
        m[0] = m[0].min(-(d.abs() as f64));
    }
    exchange.min(&mut m);
    let h = cfg.receptive_field() + 2.0 * (-m[0]) as f32;
    h * (1.0 + 1e-5)
}

/// Hands the rows that left slab `rank` to their owners and gathers the halo: returns the
/// owned part (in id order) and the halo (rows of the others within `halo` of this slab). Each
/// row goes only to the processes whose slab, widened by the halo, holds it.
fn exchange_rows(part: Part, slabs: &Slabs, halo: f32, exchange: &dyn Exchange) -> (Part, Part) {
    let me = exchange.rank();
    let mut send = vec![Vec::new(); exchange.size()];
    for i in 0..part.len() {
        let p = &part.pos[i];
        if slabs.needed_elsewhere(me, p, halo) {
            for (k, rows) in send.iter_mut().enumerate() {
                if k != me && slabs.near(k, p, halo) {
                    part.push_row(i, rows);
                }
            }
        }
    }
    let received = exchange.all_to_all(&send);
    let (mut owned, mut near) = (part.empty_like(), part.empty_like());
    for i in 0..part.len() {
        let p = &part.pos[i];
        let dest = if slabs.owner(p) == me {
            &mut owned
        } else if slabs.near(me, p, halo) {
            &mut near
        } else {
            continue;
        };
        dest.copy_row(&part, i);
    }
    let w = part.row_len();
    for rows in &received {
        for row in rows.chunks_exact(w) {
            let p = [row[1] as f32, row[2] as f32, row[3] as f32];
            if slabs.owner(&p) == me {
                owned.push_from(row);
            } else {
                near.push_from(row);
            }
        }
    }
    (owned.sorted(), near.sorted())
}

/// What one process held in one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PartStats {
    /// Fluid particles it owned (and stepped).
    pub owned: usize,
    /// Fluid particles of the others it read (the halo).
    pub halo: usize,
    /// Boundary particles within its slab and halo.
    pub walls: usize,
}

/// `[N, C]` host rows as a tensor.
fn rows_tensor(v: &[f32], n: usize, c: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [n, c]), device)
}

/// Rolls out this process's `part` of a scene cut into `slabs` (one slab per process of
/// `exchange`, which every process calls with the whole static `scene`) for `frames` steps,
/// calling `each(k, part, stats)` after step k (1-based) with the rows it owns then. Every process
/// stops after the same step: the first where one fails (each returns an error, the failed one
/// its own), or where `each` returns false on any. Returns this process's step times.
pub fn rollout_part(
    network: &Network,
    scene: &Scene,
    slabs: &Slabs,
    mut part: Part,
    frames: usize,
    exchange: &dyn Exchange,
    device: &Device,
    mut each: impl FnMut(usize, &Part, &PartStats) -> bool,
) -> Result<Vec<StepTimes>, DomainError> {
    let cfg = &network.config;
    if slabs.parts() != exchange.size() {
        return Err(DomainError::Input(format!(
            "{} slabs for {} processes: one slab per process",
            slabs.parts(),
            exchange.size()
        )));
    }
    let me = exchange.rank();
    let hierarchical = matches!(cfg.variant, Variant::Ascc | Variant::Nosym);
    // The walls this process owns, for the scene frame (each wall is owned by one process).
    let owned_walls: Vec<Point> = scene.boundary.iter().copied().filter(|q| slabs.owner(q) == me).collect();
    let mut times = Vec::with_capacity(frames);
    for k in 0..frames {
        let t0 = std::time::Instant::now();
        let h = halo(network, slabs, &part, scene.gravity, exchange);
        let (owned, near) = exchange_rows(part, slabs, h, exchange);
        let n_own = owned.len();
        let mut local = owned.clone();
        local.append(&near);
        // Walls within the halo, this process's own first.
        let (mut bnd, mut nrm) = (Vec::new(), Vec::new());
        let mut owned_first: Vec<usize> =
            (0..scene.boundary.len()).filter(|&i| slabs.near(me, &scene.boundary[i], h)).collect();
        owned_first.sort_by_key(|&i| slabs.owner(&scene.boundary[i]) != me);
        for i in owned_first {
            bnd.push(scene.boundary[i]);
            nrm.push(scene.normals[i]);
        }
        let stats = PartStats { owned: n_own, halo: near.len(), walls: bnd.len() };
        let local_scene = Scene { boundary: bnd, normals: nrm, gravity: scene.gravity };

        let mut failure: Option<DomainError> = None;
        let mut next = local.empty_like();
        let mut search = 0.0;
        let mut stencils = 0.0;
        let mut integrate = 0.0;
        if local.is_empty() {
            if hierarchical {
                if let Err(source) = scene_frame(cfg, &[], &[], &owned_walls, scene.gravity, exchange) {
                    failure = Some(DomainError::Frame { step: k, source });
                }
            }
        } else {
            let n = local.len();
            let pos = tensor_points(&local.pos, device);
            let vel = tensor_points(&local.vel, device);
            let w = local.history_width;
            let history = (w > 0).then(|| rows_tensor(&local.history, n, w, device));
            let mut frame_error = None;
            let result = step_with_frame(network, &local_scene, pos, vel, history, k, |pos_star, vel_star| {
                if !hierarchical {
                    return None;
                }
                let vs = host_points(vel_star.clone().slice([0..n_own, 0..3]));
                match scene_frame(cfg, &pos_star[..n_own], &vs, &owned_walls, scene.gravity, exchange) {
                    Ok(f) => Some(f),
                    Err(source) => {
                        frame_error = Some(source);
                        None
                    }
                }
            });
            match (result, frame_error) {
                (_, Some(source)) => failure = Some(DomainError::Frame { step: k, source }),
                (Err(e), None) => failure = Some(e.into()),
                (Ok(s), None) => {
                    let p = host_points(s.pos.slice([0..n_own, 0..3]));
                    let v = host_points(s.vel.slice([0..n_own, 0..3]));
                    let (hist, hw) = match s.output.next_history {
                        Some(t) => {
                            let hw = t.dims()[1];
                            (host_f32(t.slice([0..n_own, 0..hw])), hw)
                        }
                        None => (Vec::new(), 0),
                    };
                    search = s.output.timings.search.as_secs_f64();
                    stencils = s.output.timings.stencils.as_secs_f64();
                    integrate = s.integrate.as_secs_f64();
                    let bad = |field: &'static str, rows: &[Point]| {
                        first_non_finite(rows).map(|i| {
                            let particle = owned.ids[i] as usize;
                            DomainError::from(SimError::NonFinite { step: k, particle, field, value: rows[i] })
                        })
                    };
                    failure = bad("position", &p).or_else(|| bad("velocity", &v));
                    next = Part { ids: owned.ids.clone(), pos: p, vel: v, history: hist, history_width: hw };
                }
            }
        }
        if n_own == 0 {
            // Every process carries the same history width from the first step on.
            next.history_width = history_width_after_step(network);
        }
        let go_on = failure.is_none() && each(k + 1, &next, &stats);
        // [−(failed rank + 1) (0: none failed), −(stop)], over every process.
        let mut flags = [if failure.is_some() { -((me + 1) as f64) } else { 0.0 }, if go_on { 0.0 } else { -1.0 }];
        exchange.min(&mut flags);
        times.push(StepTimes { search, stencils, integrate, host: 0.0, total: t0.elapsed().as_secs_f64() });
        if let Some(e) = failure {
            return Err(e);
        }
        if flags[0] < 0.0 {
            return Err(DomainError::Elsewhere { step: k, rank: (-flags[0]) as usize - 1 });
        }
        if flags[1] < 0.0 {
            break;
        }
        part = next;
    }
    Ok(times)
}

/// The width of the velocity history a network keeps after its first step (0 for none).
fn history_width_after_step(network: &Network) -> usize {
    match network.config.variant {
        Variant::Gns => 3 * network.config.gns().velocities.saturating_sub(1),
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::LocalGroup;
    use crate::network::{NetworkConfig, Preset};
    use crate::simulator::rollout;
    use crate::testing::rng;
    use rand::Rng;

    #[allow(deprecated)]
    fn dev() -> Device {
        Device::ndarray()
    }

    /// A 2D fluid layer `cols × rows` at spacing `h` (jittered), small random velocities, on a
    /// floor of two wall rows (normals up) when `walls`.
    fn layer(cols: usize, rows: usize, h: f32, walls: bool, seed: u64) -> (Scene, Vec<Point>, Vec<Point>) {
        let mut r = rng(seed);
        let mut pos = Vec::new();
        for i in 0..cols {
            for j in 0..rows {
                pos.push([
                    i as f32 * h + r.gen_range(-0.1..0.1) * h,
                    (j as f32 + 0.5) * h + r.gen_range(-0.1..0.1) * h,
                    0.0,
                ]);
            }
        }
        let vel = pos.iter().map(|_| [r.gen_range(-0.2..0.2), r.gen_range(-0.2..0.2), 0.0]).collect();
        let mut scene = Scene { gravity: [1.5, -9.81, 0.0], ..Scene::default() };
        if walls {
            for i in 0..cols + 8 {
                for j in 0..2 {
                    scene.boundary.push([(i as f32 - 4.0) * h, -(j as f32) * h, 0.0]);
                    scene.normals.push([0.0, 1.0, 0.0]);
                }
            }
        }
        (scene, pos, vel)
    }

    type Frames = Vec<(Vec<Point>, Vec<Point>)>;

    /// The one-process rollout: positions and velocities after each step.
    fn whole(net: &Network, scene: &Scene, pos: &[Point], vel: &[Point], frames: usize) -> Frames {
        let mut out = Vec::new();
        rollout(net, scene, pos, vel, frames, &dev(), |_, p, v, _| out.push((p.to_vec(), v.to_vec()))).unwrap();
        out
    }

    /// The same rollout cut into `parts` slabs, one thread each; the rows put back in id order.
    fn decomposed(net: &Network, scene: &Scene, pos: &[Point], vel: &[Point], frames: usize, parts: usize) -> Frames {
        let slabs = Slabs::balanced(pos, net.config.active_axes(), parts);
        let per_rank: Vec<Vec<Part>> = std::thread::scope(|s| {
            let hs: Vec<_> = LocalGroup::new(parts)
                .into_iter()
                .map(|g| {
                    let (net, slabs) = (net.clone(), slabs.clone());
                    s.spawn(move || {
                        let part = Part::of_scene(&slabs, g.rank(), pos, vel);
                        let mut seen = Vec::new();
                        rollout_part(&net, scene, &slabs, part, frames, &g, &dev(), |_, p, _| {
                            seen.push(p.clone());
                            true
                        })
                        .unwrap();
                        seen
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        (0..frames)
            .map(|k| {
                let mut p = vec![[f32::NAN; 3]; pos.len()];
                let mut v = p.clone();
                for rank in &per_rank {
                    let part = &rank[k];
                    for (i, &id) in part.ids.iter().enumerate() {
                        assert!(p[id as usize][0].is_nan(), "particle {id} owned twice");
                        p[id as usize] = part.pos[i];
                        v[id as usize] = part.vel[i];
                    }
                }
                assert!(first_non_finite(&p).is_none(), "a particle is owned by nobody");
                (p, v)
            })
            .collect()
    }

    /// Largest |a − b| beyond 4 f32 ulps of the reference b (the sums run in another order).
    fn excess(a: &[Point], b: &[Point]) -> f32 {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| ((x - y).abs() - 4.0 * f32::EPSILON * y.abs()).max(0.0))
            .fold(0.0, f32::max)
    }

    /// Largest position correction of the one-process rollout over its steps: what the network
    /// contributed (positions minus the predictor's).
    fn correction_scale(net: &Network, scene: &Scene, pos0: &[Point], vel0: &[Point], frames: &Frames) -> f32 {
        let dt = net.config.dt;
        let mut prev = (pos0.to_vec(), vel0.to_vec());
        let mut m = 0.0f32;
        for f in frames {
            for i in 0..pos0.len() {
                for a in 0..3 {
                    let star = prev.0[i][a] + dt * (prev.1[i][a] + dt * scene.gravity[a]);
                    m = m.max((f.0[i][a] - star).abs());
                }
            }
            prev = f.clone();
        }
        m
    }

    /// 2 and 4 slabs give the one-process rollout, for the hierarchical ASCC (the paper's 2D
    /// network: 4 levels, rotation normalisation under tilted gravity, walls across every cut),
    /// No-Sym, DLF's CConv network and a small GNS (its velocity history crosses the cuts too).
    /// Tolerance: 4 f32 ulps of each coordinate plus 1e-4 of the largest correction (measured:
    /// within the ulps; the sums run in another order).
    #[test]
    fn slabs_give_the_one_process_rollout() {
        let d = dev();
        let mut cases = Vec::new();
        let mut paper = NetworkConfig::preset(Preset::Obstacles2d);
        paper.out_scale = [1e-3, 1e-3, 0.0];
        cases.push(("ascc", paper.clone()));
        cases.push(("nosym", NetworkConfig { variant: Variant::Nosym, ..paper.clone() }));
        let mut dlf = NetworkConfig::preset(Preset::Dlf);
        dlf.dims = 2;
        dlf.kernel_size = [1, 4, 4];
        dlf.radii = vec![0.0125];
        dlf.out_scale = [1e-3, 1e-3, 0.0];
        dlf.dt = 0.0025;
        cases.push(("cconv", dlf));
        let mut gns = NetworkConfig::preset(Preset::Gns2d);
        gns.gns = Some(crate::network::GnsConfig { latent: 16, message_passing: 3, ..gns.gns() });
        // Δx = dt²·a: a longer step makes the corrections large against a coordinate's ulp.
        gns.dt = 0.02;
        cases.push(("gns", gns));
        for (name, cfg) in cases {
            let (scene, pos, vel) = layer(220, 6, 0.005, true, 5);
            let net = Network::init_seeded(&cfg, &d, 11);
            let frames = 3;
            let reference = whole(&net, &scene, &pos, &vel, frames);
            let scale = correction_scale(&net, &scene, &pos, &vel, &reference);
            assert!(scale > 1e-5, "{name}: the network corrects by {scale} m only");
            // Half the scene plus the halo is less than all of it: no part holds every particle.
            assert!(0.5 * 1.1 + cfg.receptive_field() < 1.0, "{name}");
            for parts in [2, 4] {
                let got = decomposed(&net, &scene, &pos, &vel, frames, parts);
                for k in 0..frames {
                    let (ep, ev) = (excess(&got[k].0, &reference[k].0), excess(&got[k].1, &reference[k].1));
                    let tol = 1e-4 * scale;
                    assert!(
                        ep <= tol,
                        "{name}, {parts} parts, step {}: positions differ by {ep} beyond 4 ulps (tolerance {tol})",
                        k + 1
                    );
                    assert!(
                        ev <= tol / cfg.dt,
                        "{name}, {parts} parts, step {}: velocities differ by {ev} beyond 4 ulps",
                        k + 1
                    );
                }
            }
        }
    }

    /// Total momentum Σ v of every part together, per axis.
    fn momentum(v: &[Point]) -> [f64; 3] {
        std::array::from_fn(|a| v.iter().map(|r| r[a] as f64).sum())
    }

    /// Largest |ΔP| / Σ|Δv| of one step over `frames` (per axis; P = Σ v), from velocities `v0`.
    fn momentum_drift(v0: &[Point], frames: &Frames) -> f64 {
        let mut prev = v0.to_vec();
        let mut worst = 0.0f64;
        for (_, v) in frames {
            let (a, b) = (momentum(&prev), momentum(v));
            let moved: f64 = v.iter().flatten().zip(prev.iter().flatten()).map(|(x, y)| (x - y).abs() as f64).sum();
            assert!(moved > 1.0, "the network changed Σ|Δv| by {moved} only");
            worst = worst.max((0..3).map(|k| (b[k] - a[k]).abs()).fold(0.0, f64::max) / moved);
            prev = v.clone();
        }
        worst
    }

    /// A wall-free weightless layer cut into 4 slabs (the velocity frame: the mean velocity is
    /// summed over the parts): the ASCC keeps the total momentum to round-off (|ΔP| / Σ|Δv| per
    /// step at most 1e-4 and twice the one-process rollout's: f32 velocities (x' − x)/dt of
    /// metre-sized coordinates carry that much), and equals the one-process rollout; No-Sym's
    /// momentum changes by more than 1e-2 (so the check can fail).
    #[test]
    fn slabs_keep_the_ascc_momentum_on_a_wall_free_scene() {
        let d = dev();
        let (mut scene, pos, vel) = layer(220, 6, 0.005, false, 8);
        scene.gravity = [0.0; 3];
        let mut cfg = NetworkConfig::preset(Preset::Obstacles2d);
        cfg.out_scale = [1e-3, 1e-3, 0.0];
        cfg.weightless_frame = crate::network::WeightlessFrame::Velocity;
        for (variant, conserves) in [(Variant::Ascc, true), (Variant::Nosym, false)] {
            let net = Network::init_seeded(&NetworkConfig { variant, ..cfg.clone() }, &d, 12);
            let frames = 3;
            let got = decomposed(&net, &scene, &pos, &vel, frames, 4);
            let reference = whole(&net, &scene, &pos, &vel, frames);
            let (worst, one) = (momentum_drift(&vel, &got), momentum_drift(&vel, &reference));
            eprintln!(
                "{variant:?}: |ΔP| / Σ|Δv| ≤ {worst:.2e} over {frames} steps on 4 parts, {one:.2e} in one process"
            );
            if conserves {
                assert!(
                    worst <= 1e-4 && worst <= 2.0 * one + 1e-6,
                    "ASCC on 4 parts: |ΔP| / Σ|Δv| = {worst} ({one} in one process)"
                );
                let scale = correction_scale(&net, &scene, &pos, &vel, &reference);
                let e = excess(&got[frames - 1].0, &reference[frames - 1].0);
                assert!(
                    e <= 1e-4 * scale,
                    "ASCC on 4 parts: positions differ by {e} beyond 4 ulps (correction scale {scale})"
                );
            } else {
                assert!(worst > 1e-2, "No-Sym has no guarantee, yet |ΔP| / Σ|Δv| = {worst}");
            }
        }
    }

    /// More processes than particles: most own nothing (and hold nothing) in some steps, yet
    /// take part in every exchange; the rollout is the one process's.
    #[test]
    fn more_slabs_than_particles_is_the_one_process_rollout() {
        let d = dev();
        let mut cfg = NetworkConfig::preset(Preset::Obstacles2d);
        cfg.out_scale = [1e-3, 1e-3, 0.0];
        let net = Network::init_seeded(&cfg, &d, 13);
        let (scene, pos, vel) = layer(5, 1, 0.005, true, 9);
        let reference = whole(&net, &scene, &pos, &vel, 2);
        let got = decomposed(&net, &scene, &pos, &vel, 2, 8);
        let scale = correction_scale(&net, &scene, &pos, &vel, &reference);
        for k in 0..2 {
            assert!(excess(&got[k].0, &reference[k].0) <= 1e-4 * scale, "step {}", k + 1);
        }
    }
}
