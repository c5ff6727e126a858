//! Baselines for `dmcf eval --baseline`: the reference solver itself at a coarser time step
//! (the "explicit SPH" column of the paper's tables: the same physics, cheaper), and "none"
//! (the predictor alone, Δx = 0: free fall).

use std::path::Path;

use anyhow::{bail, Context, Result};
use dmcf_data::generate::Manifest;
use dmcf_data::sph::Solver;
use dmcf_data::Frame;

use crate::dataset::SceneData;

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

/// Our solver from frame 0 of `sd` with sub-steps of at most `max_dt` seconds, `steps` frames;
/// returns the frames (frame 0 included) and seconds per frame.
pub fn sph_rollout(m: &Manifest, sd: &SceneData, steps: usize, max_dt: f64) -> Result<(Vec<Frame>, f64)> {
    let init = m.config.family.scene(m.seed, scene_index(sd)?);
    let mut cfg = init.solver.clone();
    cfg.max_dt = Some(max_dt);
    let f0 = &sd.frames[0];
    let to64 = |v: &[[f32; 3]]| v.iter().map(|p| p.map(|c| c as f64)).collect::<Vec<_>>();
    let boundary = to64(&sd.scene.boundary);
    let mut solver = Solver::new(cfg, to64(&f0.pos), to64(&f0.vel), boundary)?;
    let mut frames = vec![f0.clone()];
    let t0 = std::time::Instant::now();
    for k in 1..=steps {
        if let Err(e) = solver.advance(init.frame_dt) {
            bail!("{}: SPH baseline failed at frame {k}: {e}", sd.name());
        }
        let to32 = |v: &[[f64; 3]]| v.iter().map(|p| p.map(|c| c as f32)).collect::<Vec<_>>();
        frames.push(Frame {
            frame_id: k as i64,
            pos: to32(&solver.x),
            vel: to32(&solver.v),
            boundary: None,
            ..f0.clone()
        });
    }
    Ok((frames, t0.elapsed().as_secs_f64() / steps.max(1) as f64))
}
