//! Baselines for `dmcf eval --baseline`: the reference solver itself at a coarser time step
//! (the "explicit SPH" column of the paper's tables: the same physics, cheaper), and "none"
//! (the predictor alone, Δx = 0: free fall).

use std::path::Path;

use anyhow::{Context, Result};
use dmcf_data::generate::Manifest;
use dmcf_data::sph::{Solver, SolverConfig};
use dmcf_data::Frame;

use crate::train::dataset::SceneData;

/// Reads `dataset/manifest.json`.
pub fn manifest(dataset: &Path) -> Result<Manifest> {
    let p = dataset.join("manifest.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a dataset manifest", p.display()))
}

/// Scene index from a file name `sim_XXXX_00.msgpack.zst`.
fn scene_index(sd: &SceneData) -> Result<usize> {
    let name = sd.name();
    name.strip_prefix("sim_")
        .and_then(|s| s.get(..4))
        .and_then(|s| s.parse().ok())
        .with_context(|| format!("{name}: expected a generated scene name sim_XXXX_00.msgpack.zst"))
}

/// Our solver from `pos`, `vel` (f32 host rows) with static `boundary`, advanced `frames`
/// frames of `frame_dt`; calls `each(k, x, v)` after frame k with the state in f32.
pub fn sph_frames(
    cfg: SolverConfig,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    boundary: &[[f32; 3]],
    frame_dt: f64,
    frames: usize,
    each: &mut dyn FnMut(usize, &[[f32; 3]], &[[f32; 3]]),
) -> Result<(), String> {
    let to64 = |v: &[[f32; 3]]| v.iter().map(|p| p.map(|c| c as f64)).collect::<Vec<_>>();
    let to32 = |v: &[[f64; 3]]| v.iter().map(|p| p.map(|c| c as f32)).collect::<Vec<_>>();
    let mut solver = Solver::new(cfg, to64(pos), to64(vel), to64(boundary)).map_err(|e| e.to_string())?;
    for k in 1..=frames {
        solver.advance(frame_dt).map_err(|e| format!("frame {k}: {e}"))?;
        each(k, &to32(&solver.x), &to32(&solver.v));
    }
    Ok(())
}

/// Our solver from frame 0 of `sd` with sub-steps of at most `max_dt` seconds, `steps` frames;
/// returns the frames (frame 0 included) and seconds per frame.
pub fn sph_rollout(m: &Manifest, sd: &SceneData, steps: usize, max_dt: f64) -> Result<(Vec<Frame>, f64)> {
    let init = m.config.family.scene(m.seed, scene_index(sd)?);
    let mut cfg = init.solver.clone();
    cfg.max_dt = Some(max_dt);
    let f0 = &sd.frames[0];
    let mut frames = vec![f0.clone()];
    let t0 = std::time::Instant::now();
    sph_frames(cfg, &f0.pos, &f0.vel, &sd.scene.boundary, init.frame_dt, steps, &mut |k, x, v| {
        frames.push(Frame { frame_id: k as i64, pos: x.to_vec(), vel: v.to_vec(), boundary: None, ..f0.clone() })
    })
    .map_err(|e| anyhow::anyhow!("{}: SPH baseline failed: {e}", sd.name()))?;
    Ok((frames, t0.elapsed().as_secs_f64() / steps.max(1) as f64))
}
