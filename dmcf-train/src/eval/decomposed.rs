//! `dmcf rollout` on several processes (`mpirun -np R`, feature `mpi`): the scene cut into R
//! slabs, one per rank ([`dmcf_core::domain`]). Each rank writes the frames of the particles it
//! owns to its own file (`<scene>_pred.rank<r>of<R>.msgpack.zst`, rows numbered by `id`);
//! unless the parts are to be kept, rank 0 then merges them into the file one process writes.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_core::domain::{rollout_part, Exchange, Part, PartStats, Slabs};
use dmcf_core::Network;
use dmcf_data::parts::merge_parts;
use dmcf_data::{read_frames, write_frames, Frame};

use crate::eval::rollout_checks::{check_scene, Watch};
use crate::eval::{close_bar, write_rollout, RolloutJob};
use crate::train::config::TrainConfig;
use crate::train::dataset::SceneData;

/// The frame of `part` at step `k` of the scene whose first frame is `f0`.
fn part_frame(f0: &Frame, k: usize, part: &Part) -> Frame {
    let by_id = |v: &[f32]| part.ids.iter().map(|&i| v.get(i as usize).copied().unwrap_or(f32::NAN)).collect();
    Frame {
        frame_id: f0.frame_id + k as i64,
        scene_id: f0.scene_id.clone(),
        pos: part.pos.clone(),
        vel: part.vel.clone(),
        m: by_id(&f0.m),
        viscosity: by_id(&f0.viscosity),
        grav: f0.grav,
        boundary: None,
        id: Some(part.ids.iter().map(|&i| i as u32).collect()),
    }
}

/// Writes rank `rank`'s frames to `out/<stem>_pred.rank<r>of<R>.msgpack.zst` (and its `.vtp`
/// series with `vtk`).
fn write_part(
    cfg: &TrainConfig,
    frames: &[Frame],
    out: &Path,
    stem: &str,
    rank: usize,
    size: usize,
    vtk: bool,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_frames(&out.join(format!("{stem}_pred.rank{rank}of{size}.msgpack.zst")), frames)?;
    if vtk {
        dmcf_data::vtk::write_vtp_series(frames, out, &format!("{stem}_rank{rank}"), None, Some(cfg.model.dt as f64))?;
    }
    Ok(())
}

/// Rolls out `scene` for `steps` steps as rank `ex.rank()` of `ex.size()`; see the module.
/// Returns the merged file (on rank 0, unless `keep_parts`).
pub fn rollout_scene_decomposed(
    cfg: &TrainConfig,
    net: &Network,
    job: &RolloutJob,
    keep_parts: bool,
    ex: &dyn Exchange,
) -> Result<Option<PathBuf>> {
    let RolloutJob { scene, steps, out, vtk, png } = *job;
    let (rank, size) = (ex.rank(), ex.size());
    if png && keep_parts {
        bail!("--png draws the whole scene, which needs the merged frames: leave out --parts");
    }
    let sd = SceneData::read(scene, cfg.model.gravity)?;
    let f0 = &sd.frames[0];
    if f0.len() >= u32::MAX as usize {
        bail!("{}: {} particles; a decomposed rollout numbers them in 32 bits", scene.display(), f0.len());
    }
    for w in check_scene(&cfg.model, &sd).map_err(anyhow::Error::msg)? {
        if rank == 0 {
            eprintln!("warning: {w}");
        }
    }
    let slabs = Slabs::balanced(&f0.pos, cfg.model.active_axes(), size);
    let part = Part::of_scene(&slabs, rank, &f0.pos, &f0.vel);
    let mut frames = vec![part_frame(f0, 0, &part)];
    let bar = dmcf_data::progress::Progress::new(
        "rollout",
        "steps",
        steps as u64,
        rank == 0,
        "{bar:30} {pos}/{len} steps ETA {eta}",
    );
    let mut held = PartStats::default();
    let t0 = std::time::Instant::now();
    let result = rollout_part(net, &sd.scene, &slabs, part, steps, ex, &net.device(), |k, p, st| {
        frames.push(part_frame(f0, k, p));
        held.owned += st.owned;
        held.halo += st.halo;
        held.walls += st.walls;
        bar.inc(1);
        !crate::interrupt::requested()
    });
    let done = frames.len() - 1;
    close_bar(&bar, done, steps);
    let sps = t0.elapsed().as_secs_f64() / done.max(1) as f64;
    let stem = sd.name().trim_end_matches(".msgpack.zst").to_string();
    frames[0].boundary = f0.boundary.clone().filter(|_| rank == 0);
    let written = write_part(cfg, &frames, out, &stem, rank, size, vtk && keep_parts);
    let (lo, hi) = slabs.bounds(rank);
    let per = |n: usize| n as f64 / done.max(1) as f64;
    println!(
        "rank {rank} of {size}: slab [{lo:.4}, {hi:.4}) m on axis {}; per step {:.0} fluid owned, {:.0} in the halo, {:.0} walls; {sps:.4} s per step",
        slabs.axis,
        per(held.owned),
        per(held.halo),
        per(held.walls)
    );
    // Every part is written before rank 0 reads them (also after a failed step: those frames
    // are kept); a rank that could not write its part stops every rank here.
    let mut flag = [if written.is_ok() { 0.0 } else { -((rank + 1) as f64) }];
    ex.min(&mut flag);
    written?;
    if flag[0] < 0.0 {
        bail!("rank {} of {size} could not write its frames (its own message says why)", (-flag[0]) as usize - 1);
    }
    result.with_context(|| {
        format!("decomposed rollout of {} stopped after {done} steps (those are written)", sd.file.display())
    })?;
    if done < steps {
        bail!("interrupted after {done} of {steps} steps (each rank's are in {})", out.display());
    }
    if keep_parts || rank != 0 {
        return Ok(None);
    }
    let files: Vec<PathBuf> = (0..size).map(|r| out.join(format!("{stem}_pred.rank{r}of{size}.msgpack.zst"))).collect();
    let parts = files.iter().map(|f| read_frames(f)).collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    let mut pred = merge_parts(&parts, &refs)?;
    let mut watch = Watch::new(&cfg.model, &sd);
    for (k, f) in pred.iter().enumerate().skip(1) {
        watch.frame(k, &f.pos, &f.vel);
    }
    let file = write_rollout(cfg, &sd, &mut pred, out, vtk, png)?;
    for f in &files {
        std::fs::remove_file(f).with_context(|| format!("removing the merged part {}", f.display()))?;
    }
    println!("{}: {done} steps on {size} ranks, {sps:.4} s per step → {}", sd.name(), file.display());
    if let Some(why) = watch.verdict() {
        bail!("the rollout of {} blew up: {why} (the frames are written to {})", sd.name(), file.display());
    }
    Ok(Some(file))
}
