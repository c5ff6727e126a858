//! `dmcf eval` (rollouts on the test split with every metric) and `dmcf rollout` (one scene,
//! frames written in the original format).

pub mod baseline;
pub mod curves;
pub mod decomposed;
pub mod picture;
pub mod plot;
pub mod rollout_checks;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_core::device::device;
use dmcf_core::network::import::{import_dlf, import_dmcf};
use dmcf_core::simulator::{host_points, rollout, step, tensor_points, StepTimes};
use dmcf_core::Network;
use dmcf_data::compare::{compare, CompareOptions, FrameMetrics, MetricSet};
use dmcf_data::metrics::{mean_distance, rmse};
use dmcf_data::{write_frames, Frame};
use serde::Serialize;

use crate::eval::picture::{picture, PRED, TRUTH, WALL};
use crate::train::checkpoint;
use crate::train::config::{TrainConfig, WeightsFormat};
use crate::train::dataset::{read_split, SceneData};

/// The inference device of `[train] backend` (an error naming the config when that backend
/// is not compiled in).
pub fn eval_device(cfg: &TrainConfig) -> Result<burn::tensor::Device> {
    device(cfg.train.backend).map_err(|e| anyhow::anyhow!("{}: train.backend: {e}", cfg.file.display()))
}

/// The network of a config on its backend (`[train] backend`): from `checkpoint` if given,
/// else from `[weights]`, else the run's `best.ckpt`.
pub fn load_network(cfg: &TrainConfig, ckpt: Option<&Path>) -> Result<Network> {
    let dev = eval_device(cfg)?;
    if let Some(p) = ckpt {
        return checkpoint::load(p)?.model(Network::init(&cfg.model, &dev)).with_context(|| p.display().to_string());
    }
    if let Some(w) = &cfg.weights {
        return Ok(match w.format {
            WeightsFormat::Dlf => import_dlf(&w.file, &cfg.model, &dev)?,
            WeightsFormat::Dmcf => import_dmcf(&w.file, &cfg.model, &dev)?,
        });
    }
    let best = cfg.train.out.join("best.ckpt");
    if best.exists() {
        return checkpoint::load(&best)?.model(Network::init(&cfg.model, &dev));
    }
    bail!("no model: pass --checkpoint, add a [weights] section, or train first ({} is missing)", best.display())
}

/// The predicted frames of a rollout from frame 0 of `sd` (frame 0 = the initial state).
pub fn predict(net: &Network, sd: &SceneData, steps: usize) -> Result<(Vec<Frame>, f64)> {
    let t0 = std::time::Instant::now();
    let (frames, _, _) = predict_timed(net, sd, steps)?;
    Ok((frames, t0.elapsed().as_secs_f64() / steps.max(1) as f64))
}

/// Hierarchy levels over a rollout.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LevelStats {
    /// Points per level at the first step (level 0 = fluid + kept boundary).
    pub first_counts: Vec<usize>,
    /// Levels used per step, averaged over the steps (fewer than all where coarse levels were
    /// dropped, `model.min_level_points`).
    pub mean_used: f64,
}

/// [`predict`] with the timings of every step and the hierarchy levels it used.
pub fn predict_timed(net: &Network, sd: &SceneData, steps: usize) -> Result<(Vec<Frame>, Vec<StepTimes>, LevelStats)> {
    let f0 = &sd.frames[0];
    let mut frames = vec![f0.clone()];
    let mut levels = LevelStats::default();
    let times = rollout(net, &sd.scene, &f0.pos, &f0.vel, steps, &net.device(), |k, p, v, out| {
        if k == 1 {
            levels.first_counts = out.level_counts.clone();
        }
        levels.mean_used += out.levels_used as f64 / steps.max(1) as f64;
        frames.push(crate::eval::rollout_checks::frame_from(f0, k, p, v));
    })
    .with_context(|| format!("rollout of {}", sd.file.display()))?;
    Ok((frames, times, levels))
}

/// One-step errors: the mean over frames k of the distance (m) and RMSE (m) between the model's
/// step from ground-truth frame k and ground-truth frame k + 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OneStep {
    pub mean_distance: f64,
    pub rmse: f64,
}

/// [`OneStep`] of `net` over the first `steps` frames of `sd`.
pub fn one_step(net: &Network, sd: &SceneData, steps: usize) -> Result<OneStep> {
    let dev = net.device();
    let (mut dist, mut err) = (0.0, 0.0);
    for k in 0..steps {
        let (f, next) = (&sd.frames[k], &sd.frames[k + 1]);
        let s = step(net, &sd.scene, tensor_points(&f.pos, &dev), tensor_points(&f.vel, &dev), k)
            .with_context(|| format!("one-step prediction of {} from frame {k}", sd.file.display()))?;
        let p = host_points(s.pos);
        dist += mean_distance(&p, &next.pos);
        err += rmse(&p, &next.pos);
    }
    let n = steps.max(1) as f64;
    Ok(OneStep { mean_distance: dist / n, rmse: err / n })
}

/// Per-scene result of `dmcf eval`.
#[derive(Debug, Serialize)]
pub struct SceneEval {
    pub scene: String,
    pub frames: usize,
    pub seconds_per_step: f64,
    pub mean: FrameMetrics,
    /// One-step errors (networks, with `[eval] one_step`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub one_step: Option<OneStep>,
}

/// The whole evaluation.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    pub split: String,
    pub scenes: Vec<SceneEval>,
    /// Means over scenes (EMD over the scenes where it was computed).
    pub mean: FrameMetrics,
    /// Mean one-step errors over the scenes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub one_step: Option<OneStep>,
}

/// A one-step predictor `(scene, steps) → one-step errors`.
pub type OneStepFn<'a> = &'a dyn Fn(&SceneData, usize) -> Result<OneStep>;

fn average(ms: &[&FrameMetrics]) -> FrameMetrics {
    let n = ms.len().max(1) as f64;
    let avg = |f: &dyn Fn(&FrameMetrics) -> f64| ms.iter().map(|m| f(m)).sum::<f64>() / n;
    let opt = |f: &dyn Fn(&FrameMetrics) -> Option<f64>| {
        let v: Vec<f64> = ms.iter().filter_map(|m| f(m)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    FrameMetrics {
        frame: 0,
        particles: ms.iter().map(|m| m.particles).max().unwrap_or(0),
        mean_distance: avg(&|m| m.mean_distance),
        rmse: avg(&|m| m.rmse),
        emd: opt(&|m| m.emd),
        velocity_jsd: avg(&|m| m.velocity_jsd),
        velocity_kl_components: avg(&|m| m.velocity_kl_components),
        max_density_deviation: avg(&|m| m.max_density_deviation),
        centre_of_mass_error: avg(&|m| m.centre_of_mass_error),
        momentum_change: opt(&|m| m.momentum_change),
    }
}

/// Rollouts of `net` on `cfg.eval.split`; writes a picture of each scene's last frame into
/// `out_dir`.
/// With `[eval] one_step`, also the one-step errors.
pub fn evaluate(cfg: &TrainConfig, net: &Network, out_dir: &Path) -> Result<EvalReport> {
    let one: OneStepFn = &|sd, steps| one_step(net, sd, steps);
    evaluate_with(cfg, out_dir, |sd, steps| predict(net, sd, steps), cfg.eval.one_step.then_some(one))
}

/// Like [`evaluate`] with any predictor `(scene, steps) → (frames incl. frame 0, s/step)`, and
/// optionally a one-step predictor.
pub fn evaluate_with(
    cfg: &TrainConfig,
    out_dir: &Path,
    predictor: impl Fn(&SceneData, usize) -> Result<(Vec<Frame>, f64)>,
    one_step: Option<OneStepFn>,
) -> Result<EvalReport> {
    let (dataset, _) = cfg.eval_dataset().context("the config has no [data] or [eval] dataset")?;
    let scenes = read_split(&dataset, &cfg.eval.split, cfg.model.gravity)?;
    if scenes.is_empty() {
        bail!("{}: split `{}` is empty", dataset.display(), cfg.eval.split);
    }
    std::fs::create_dir_all(out_dir)?;
    let mut out = Vec::new();
    for sd in &scenes {
        let steps = cfg.eval.frames.min(sd.frames.len() - 1);
        let (pred, sps) = predictor(sd, steps)?;
        let opt = CompareOptions {
            density_radius: cfg.model.radii[0],
            bins: 64,
            dt: Some(cfg.model.dt as f64),
            gravity: sd.scene.gravity,
            emd_max_particles: cfg.eval.emd_max_particles,
            metrics: MetricSet::parse(&cfg.eval.metrics)?,
        };
        let c = compare(&pred, &sd.frames[..=steps], &opt)?;
        let png = out_dir.join(format!("{}.png", sd.name().trim_end_matches(".msgpack.zst")));
        let last = pred.last().expect("frame 0 at least");
        let (wall, truth) = (&sd.scene.boundary[..], &sd.frames[steps].pos[..]);
        let scene = [wall, &sd.frames[0].pos[..], truth];
        let title = format!("{}: frame {steps}, t = {:.3} s", sd.name(), steps as f64 * cfg.model.dt as f64);
        let layers = [(wall, WALL, "walls"), (truth, TRUTH, "ground truth"), (&last.pos[..], PRED, "prediction")];
        picture(&png, &scene, &layers, 512, &title)?;
        let one = one_step.map(|f| f(sd, steps)).transpose()?;
        out.push(SceneEval { scene: sd.name(), frames: steps, seconds_per_step: sps, mean: c.mean, one_step: one });
    }
    let mean = average(&out.iter().map(|s| &s.mean).collect::<Vec<_>>());
    let ones: Vec<OneStep> = out.iter().filter_map(|s| s.one_step).collect();
    let one_step = (!ones.is_empty()).then(|| {
        let n = ones.len() as f64;
        OneStep {
            mean_distance: ones.iter().map(|o| o.mean_distance).sum::<f64>() / n,
            rmse: ones.iter().map(|o| o.rmse).sum::<f64>() / n,
        }
    });
    Ok(EvalReport { split: cfg.eval.split.clone(), scenes: out, mean, one_step })
}

/// Prints a report as a table.
pub fn print_report(r: &EvalReport) {
    use dmcf_data::compare::labels as l;
    println!(
        "{:<28} {:>6} {:>13} {:>11} {:>11} {:>9} {:>9} {:>13} {:>9}",
        "scene",
        "frames",
        l::MEAN_DISTANCE,
        l::RMSE,
        l::EMD,
        l::VELOCITY_JSD,
        l::MAX_DENSITY,
        l::MOMENTUM,
        "s/step"
    );
    let row = |name: &str, frames: String, m: &FrameMetrics, sps: String| {
        println!(
            "{:<28} {:>6} {:>13.3e} {:>11.3e} {:>11} {:>9.4} {:>9.4} {:>13} {:>9}",
            name,
            frames,
            m.mean_distance,
            m.rmse,
            m.emd.map(|e| format!("{e:.3e}")).unwrap_or("-".into()),
            m.velocity_jsd,
            m.max_density_deviation,
            m.momentum_change.map(|e| format!("{e:.2e}")).unwrap_or("-".into()),
            sps
        )
    };
    for s in &r.scenes {
        row(&s.scene, s.frames.to_string(), &s.mean, format!("{:.4}", s.seconds_per_step));
    }
    row("mean", String::new(), &r.mean, String::new());
    if let Some(o) = r.one_step {
        println!("one step (from every ground-truth frame): mean dist {:.3e}, RMSE {:.3e}", o.mean_distance, o.rmse);
    }
}

/// What `dmcf rollout` is asked for: the scene file (its first frame is the start), the steps,
/// and where the frames go (with `.vtp`/`.pvd` and PNG frames when asked).
#[derive(Debug, Clone, Copy)]
pub struct RolloutJob<'a> {
    pub scene: &'a Path,
    pub steps: usize,
    pub out: &'a Path,
    pub vtk: bool,
    pub png: bool,
}

/// Ends a rollout's progress bar: finished after all `steps`, abandoned after `done` of them.
pub fn close_bar(bar: &dmcf_data::progress::Progress, done: usize, steps: usize) {
    if done < steps {
        bar.abandon();
    } else {
        bar.finish();
    }
}

/// Writes a rollout's frames `pred` (frame 0 first) of the scene `sd` to
/// `out/<scene>_pred.msgpack.zst`, with the boundary in frame 0, and, when asked, as VTK and PNG
/// frames; returns the file.
pub fn write_rollout(
    cfg: &TrainConfig,
    sd: &SceneData,
    pred: &mut [Frame],
    out: &Path,
    vtk: bool,
    png: bool,
) -> Result<PathBuf> {
    if let Some(b) = sd.frames[0].boundary.clone() {
        pred[0].boundary = Some(b);
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let stem = sd.name().trim_end_matches(".msgpack.zst").to_string();
    let file = out.join(format!("{stem}_pred.msgpack.zst"));
    write_frames(&file, pred)?;
    if vtk {
        dmcf_data::vtk::write_vtp_series(pred, out, &stem, None, Some(cfg.model.dt as f64))?;
    }
    if png {
        // Every frame in the same frame (the scene's walls and initial fluid), so they animate.
        let scene = [&sd.scene.boundary[..], &sd.frames[0].pos[..]];
        for (k, f) in pred.iter().enumerate() {
            let layers = [(&sd.scene.boundary[..], WALL, "walls"), (&f.pos[..], PRED, "fluid (prediction)")];
            let title = format!("{stem}: frame {k}, t = {:.3} s", k as f64 * cfg.model.dt as f64);
            picture(&out.join(format!("{stem}_{k:05}.png")), &scene, &layers, 512, &title)?;
        }
    }
    Ok(file)
}

/// `dmcf rollout`: rolls `scene` out for `steps` steps with `net` after checking the scene
/// against the model (an error where it cannot run it, warnings where it was not made for it),
/// with progress, and writes the predicted frames to `out/<scene>_pred.msgpack.zst` (plus
/// `.vtp`/`.pvd` and PNG frames when asked). The frames computed are written also when the
/// rollout stops early (a non-finite state, Ctrl-C); a rollout that stopped or blew up (particles
/// left the domain, energy above the stress suite's bound) is an error after the write.
pub fn rollout_scene(cfg: &TrainConfig, net: &Network, job: &RolloutJob) -> Result<PathBuf> {
    let RolloutJob { scene, steps, out, vtk, png } = *job;
    let sd = SceneData::read(scene, cfg.model.gravity)?;
    for w in crate::eval::rollout_checks::check_scene(&cfg.model, &sd).map_err(anyhow::Error::msg)? {
        eprintln!("warning: {w}");
    }
    let f0 = &sd.frames[0];
    let mut pred = vec![f0.clone()];
    let mut watch = crate::eval::rollout_checks::Watch::new(&cfg.model, &sd);
    let bar = dmcf_data::progress::Progress::new(
        "rollout",
        "steps",
        steps as u64,
        true,
        "{bar:30} {pos}/{len} steps ETA {eta}",
    );
    bar.set_position(0);
    let t0 = std::time::Instant::now();
    let result =
        dmcf_core::simulator::rollout_while(net, &sd.scene, &f0.pos, &f0.vel, steps, &net.device(), |k, p, v, _| {
            pred.push(crate::eval::rollout_checks::frame_from(f0, k, p, v));
            watch.frame(k, p, v);
            bar.inc(1);
            !crate::interrupt::requested()
        });
    let done = pred.len() - 1;
    close_bar(&bar, done, steps);
    let sps = t0.elapsed().as_secs_f64() / done.max(1) as f64;
    let file = write_rollout(cfg, &sd, &mut pred, out, vtk, png)?;
    println!("{}: {done} of {steps} steps, {sps:.4} s per step → {}", sd.name(), file.display());
    result
        .with_context(|| format!("rollout of {} stopped after {done} steps (those are written)", sd.file.display()))?;
    if done < steps {
        bail!("interrupted after {done} of {steps} steps (those are written to {})", file.display());
    }
    if let Some(why) = watch.verdict() {
        bail!("the rollout of {} blew up: {why} (the frames are written to {})", sd.name(), file.display());
    }
    Ok(file)
}
