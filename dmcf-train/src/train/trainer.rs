//! The trainer (docs/method.md §6): batches of scenes, a warm-up of W steps with the current model
//! and no gradients (stopped early when the max-density error is above the bound and rising),
//! then T frames unrolled with gradients through the whole rollout against the ground truth
//! *after* the warm-up, Adam with the piecewise learning rate, checkpoints, validation, and a
//! JSON-lines log.
//!
//! Everything random in step k is drawn from a generator seeded by (seed, k), so a run resumed
//! from a checkpoint continues exactly as the uninterrupted run.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use dmcf_core::network::rotation::{rotate_points, Rotation};
use dmcf_core::simulator::{rollout, Scene};
use dmcf_core::Network;
use dmcf_data::metrics::mean_distance;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::train::checkpoint::{self, CheckpointMeta};
use crate::train::config::TrainConfig;
use crate::train::dataset::{read_split, SceneData};
use crate::train::schedule::{learning_rate, warmup_max, window};
use crate::train::unroll::{unroll, UnrollSettings};
use dmcf_core::device::BackendKind;

type P3 = [f32; 3];

/// What one optimiser step did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StepLog {
    pub step: usize,
    pub loss: f64,
    pub lr: f64,
    pub window: usize,
    pub warmup: usize,
    pub seconds: f64,
}

/// The random choices of one batch element (see `Trainer::plan_sample`).
struct SamplePlan {
    /// Index into the train split.
    scene: usize,
    /// Warm-up steps W (at most; stopped early on a rising density error).
    warmup: usize,
    /// Start frame.
    start: usize,
    /// Rotation of the scene (`[train] rotation`: about y, any, or one of the
    /// cube's 24; else the identity).
    rotation: Rotation,
    /// Jitter draws, one per particle and active axis (empty: no jitter), metres.
    jitter: Vec<f32>,
}

/// A training run.
pub struct Trainer {
    pub cfg: TrainConfig,
    pub model: Network,
    optim: ModuleOptimizer,
    pub step: usize,
    pub best_valid: Option<f64>,
    train: Vec<SceneData>,
    valid: Vec<SceneData>,
    device: Device,
    /// Autodiff devices of the data-parallel workers (`[train] devices`); empty: `device`.
    worker_devices: Vec<Device>,
}

/// `[model]` keys that change what the parameters are fed, not which parameters there are: a
/// fine-tuning (`train.init`) may change them, e.g. to learn every wall without rotation
/// normalisation from a network that had it.
const INIT_MAY_CHANGE: &[&str] = &["rotation_normalisation", "weightless_frame"];

/// Loading `ck` (read from `path`) into the config's network needs the same `[model]` (but for
/// the keys in `may_change`); `why` names what loads it (`resume`, `train.init`).
fn same_model(
    ck: &checkpoint::Loaded,
    cfg: &TrainConfig,
    path: &std::path::Path,
    why: &str,
    may_change: &[&str],
) -> Result<()> {
    let without = |t: &toml::Table| {
        let mut t = t.clone();
        for k in may_change {
            t.remove(*k);
        }
        t
    };
    if without(&ck.meta.model) != without(&cfg.model_table) {
        bail!(
            "{}: the checkpoint's [model] ({}) differs from the config's ({}); {why} needs the same model",
            path.display(),
            toml::Value::Table(ck.meta.model.clone()),
            toml::Value::Table(cfg.model_table.clone())
        );
    }
    Ok(())
}

/// Whether `ck` (read from `path`) can start a fine-tuning (`train.init`) of the config's network.
pub fn check_init(ck: &checkpoint::Loaded, cfg: &TrainConfig, path: &std::path::Path) -> Result<()> {
    same_model(ck, cfg, path, "train.init", INIT_MAY_CHANGE)
}

/// Whether `ck` (read from `path`) can be averaged into the config's network (`dmcf average`):
/// the same `[model]` but for the keys that do not change which parameters there are.
pub fn check_average(ck: &checkpoint::Loaded, cfg: &TrainConfig, path: &std::path::Path) -> Result<()> {
    same_model(ck, cfg, path, "averaging", INIT_MAY_CHANGE)
}

/// The autodiff device of `[train] backend` (an error naming the config when that backend is
/// not compiled in).
pub fn train_device(cfg: &TrainConfig) -> Result<Device> {
    Ok(crate::eval::eval_device(cfg)?.autodiff())
}

fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(0.9).with_beta_2(0.999).with_epsilon(1e-6).init()
}

impl Trainer {
    /// A fresh run (or, with `resume`, continuing from `out/last.ckpt`).
    pub fn new(cfg: TrainConfig, resume: bool) -> Result<Self> {
        let device = train_device(&cfg)?;
        let worker_devices = cfg
            .train
            .devices
            .iter()
            .map(|spec| {
                dmcf_core::device::device_from_spec(spec)
                    .map(|d| d.autodiff())
                    .map_err(|e| anyhow::anyhow!("{}: train.devices: {e}", cfg.file.display()))
            })
            .collect::<Result<Vec<_>>>()?;
        let data = cfg.data.as_ref().context("the config has no [data] section")?;
        let g = cfg.model.gravity;
        let mut train = read_split(&data.dataset, "train", g)?;
        if train.is_empty() {
            bail!("{}: the train split is empty", data.dataset.display());
        }
        for x in &data.extra {
            let more =
                read_split(&x.dataset, "train", g).with_context(|| format!("{}: data.extra", cfg.file.display()))?;
            if more.is_empty() {
                bail!("{}: data.extra: {}: the train split is empty", cfg.file.display(), x.dataset.display());
            }
            train.extend(more);
        }
        let valid = read_split(&data.dataset, "valid", g).unwrap_or_default();
        // Initialised on the CPU whatever the backend: the same seed gives the same weights on
        // every backend (each device has its own random generator), so runs compare.
        #[allow(deprecated)]
        let mut model = Network::init_seeded(&cfg.model, &Device::ndarray().autodiff(), cfg.train.seed);
        if cfg.train.backend != BackendKind::Ndarray {
            model = model.fork(&device);
        }
        let mut optim = adam();
        let mut step = 0;
        let mut best_valid = None;
        if resume {
            let path = cfg.train.out.join("last.ckpt");
            let ck = checkpoint::load(&path)?;
            same_model(&ck, &cfg, &path, "resume", &[])?;
            model = ck.model(model)?;
            optim = ck.optimizer(optim)?;
            step = ck.meta.step;
            best_valid = ck.meta.best_valid;
            trim_log(&cfg.train.out.join(LOG_FILE), step)?;
        } else {
            if let Some(path) = &cfg.train.init {
                let ck = checkpoint::load(path).with_context(|| format!("{}: train.init", cfg.file.display()))?;
                check_init(&ck, &cfg, path)?;
                model = ck.model(model)?;
            }
            archive_previous_run(&cfg.train.out)?;
        }
        Ok(Trainer { cfg, model, optim, step, best_valid, train, valid, device, worker_devices })
    }

    /// Scenes of the training set (`[data] dataset`'s `train/` and every `extra` one's).
    pub fn train_scenes(&self) -> usize {
        self.train.len()
    }

    fn rng(&self, step: usize) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.cfg.train.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ step as u64)
    }

    /// The random choices of one batch element of step `k`, drawn in the order of a sequential
    /// batch (scene, warm-up, start frame, rotation, jitter), so that any split of the batch
    /// over workers sees the same numbers.
    fn plan_sample(&self, rng: &mut ChaCha8Rng, len: usize, wmax: usize) -> Result<SamplePlan> {
        let t = &self.cfg.train;
        let scene = rng.gen_range(0..self.train.len());
        let sd = &self.train[scene];
        let frames = sd.frames.len();
        if frames < len + 1 {
            bail!("{}: {frames} frames, training needs at least T + 1 = {}", sd.file.display(), len + 1);
        }
        let warmup = rng.gen_range(0..=wmax).min(frames - 1 - len);
        let start = rng.gen_range(0..=frames - 1 - len - warmup);
        let rotation = draw_rotation(t, rng);
        let mut jitter = Vec::new();
        if t.jitter > 0.0 {
            let normal = Normal::new(0.0f32, t.jitter).expect("positive σ");
            let axes = self.cfg.model.active_axes().len();
            jitter = (0..sd.frames[start].pos.len() * axes).map(|_| normal.sample(rng)).collect();
        }
        Ok(SamplePlan { scene, warmup, start, rotation, jitter })
    }

    /// The loss of one batch element (`[1]`, weighted mean over its T frames) through `model`,
    /// and the warm-up steps it took; `inference` runs the warm-up.
    fn sample_loss(
        &self,
        model: &Network,
        inference: &Network,
        plan: &SamplePlan,
        k: usize,
        weights: &[f64],
    ) -> Result<(Tensor<1>, usize)> {
        let t = &self.cfg.train;
        let sd = &self.train[plan.scene];
        let start = plan.start;
        let scene = rotate_scene(&sd.scene, &plan.rotation);
        let rot = |p: &[P3]| rotate_points(&plan.rotation, p);
        let truth = |offset: usize| rot(&sd.frames[start + offset].pos);
        let axes = self.cfg.model.active_axes();
        let jitter = |pos: &mut [P3]| {
            let mut noise = plan.jitter.iter();
            if plan.jitter.is_empty() {
                return;
            }
            for p in pos.iter_mut() {
                for &a in axes {
                    p[a] += *noise.next().expect("one draw per particle and axis");
                }
            }
        };
        let settings = UnrollSettings {
            warmup: plan.warmup,
            max_density_error: t.max_density_error,
            density_radius: self.cfg.model.radii[0],
            weights,
            loss: t.loss_terms(),
            targets: t.warmup_targets,
        };
        let label = format!("step {k}: scene {} from frame {start}", sd.name());
        let u = unroll(
            model,
            inference,
            &scene,
            rot(&sd.frames[start].pos),
            rot(&sd.frames[start].vel),
            &truth,
            jitter,
            &settings,
            &label,
        )?;
        Ok((u.loss, u.warm))
    }

    /// Sum of the batch elements `plans` through `model`, divided by the batch size: this
    /// part's share of the batch loss, and the warm-up steps taken.
    fn part_loss(
        &self,
        model: &Network,
        plans: &[&SamplePlan],
        k: usize,
        weights: &[f64],
    ) -> Result<(Tensor<1>, usize)> {
        let inference = model.valid();
        let mut total: Option<Tensor<1>> = None;
        let mut warm_sum = 0;
        for plan in plans {
            let (sample, warm) = self.sample_loss(model, &inference, plan, k, weights)?;
            warm_sum += warm;
            total = Some(match total {
                Some(a) => a + sample,
                None => sample,
            });
        }
        Ok((total.expect("a part has a sample").div_scalar(self.cfg.train.batch as f64), warm_sum))
    }

    /// [`Self::part_loss`] through `model` and back: the part's loss value, the gradients of
    /// `model`'s parameters, and the warm-up steps taken.
    fn part_gradients(
        &self,
        model: &Network,
        plans: &[&SamplePlan],
        k: usize,
        weights: &[f64],
    ) -> Result<(f64, GradientsParams, usize)> {
        let (loss, warm) = self.part_loss(model, plans, k, weights)?;
        let value = dmcf_core::device::host_f32(loss.clone().detach())[0] as f64;
        Ok((value, GradientsParams::from_grads(loss.backward(), model), warm))
    }

    /// One optimiser step.
    pub fn train_step(&mut self) -> Result<StepLog> {
        let t0 = Instant::now();
        let k = self.step;
        let t = self.cfg.train.clone();
        let mut rng = self.rng(k);
        let (len, weights) = window(&t, k);
        let wmax = warmup_max(&t, k);
        let lr = learning_rate(&t, k);
        let plans = (0..t.batch).map(|_| self.plan_sample(&mut rng, len, wmax)).collect::<Result<Vec<_>>>()?;
        let workers = t.workers.min(t.batch);
        let (value, grads, warm_sum) = if workers == 1 && self.worker_devices.is_empty() {
            self.part_gradients(&self.model, &plans.iter().collect::<Vec<_>>(), k, &weights)?
        } else {
            // Data parallel: element b goes to worker b mod W. Each worker forks the model (new
            // autodiff leaves, same parameter ids), so its graph is its own and the backward
            // passes run concurrently; the parameter gradients are then summed by id. With
            // `[train] devices`, worker w's replica lives on devices[w mod len], and its
            // gradients come back to the model's device before the sum.
            let parts: Vec<Vec<&SamplePlan>> =
                (0..workers).map(|w| plans.iter().skip(w).step_by(workers).collect()).collect();
            let this: &Trainer = self;
            let results: Vec<Result<(f64, GradientsParams, usize)>> = std::thread::scope(|scope| {
                let handles: Vec<_> = parts
                    .iter()
                    .enumerate()
                    .map(|(w, part)| {
                        let dev = match this.worker_devices.len() {
                            0 => &this.device,
                            n => &this.worker_devices[w % n],
                        };
                        let replica = this.model.clone().fork(dev);
                        let weights = &weights;
                        scope.spawn(move || {
                            let (v, g, warm) = this.part_gradients(&replica, part, k, weights)?;
                            Ok((v, g.to_device(&this.device, &this.model), warm))
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("step {k}: a training worker panicked"))))
                    .collect()
            });
            let mut acc = GradientsAccumulator::<Network>::new();
            let (mut value, mut warm) = (0.0, 0);
            for r in results {
                let (v, g, w) = r?;
                value += v;
                warm += w;
                acc.accumulate(&self.model, g);
            }
            (value, acc.grads(), warm)
        };
        self.model = self.optim.step(lr, self.model.clone(), grads);
        self.step += 1;
        Ok(StepLog {
            step: self.step,
            loss: value,
            lr,
            window: len,
            warmup: warm_sum / t.batch,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// Mean distance (m) of rollouts of `frames` frames on the valid split.
    pub fn validate(&self) -> Result<Option<f64>> {
        if self.valid.is_empty() || self.cfg.train.validate_frames == 0 {
            return Ok(None);
        }
        let net = self.model.valid();
        let dev = self.device.clone().inner();
        let mut sum = 0.0;
        let mut count = 0usize;
        for sd in &self.valid {
            let frames = self.cfg.train.validate_frames.min(sd.frames.len() - 1);
            let mut err = 0.0;
            rollout(&net, &sd.scene, &sd.frames[0].pos, &sd.frames[0].vel, frames, &dev, |k, p, _, _| {
                err += mean_distance(p, &sd.frames[k].pos);
            })
            .with_context(|| format!("validation rollout of {}", sd.name()))?;
            sum += err / frames.max(1) as f64;
            count += 1;
        }
        Ok(Some(sum / count as f64))
    }

    /// The metadata of a checkpoint of the current state.
    fn meta(&self) -> CheckpointMeta {
        CheckpointMeta {
            step: self.step,
            best_valid: self.best_valid,
            model: self.cfg.model_table.clone(),
            averaged_from: Vec::new(),
        }
    }

    /// Writes `out/last.ckpt` (and `out/best.ckpt` when `best`, `out/step<N>.ckpt` with
    /// `train.keep_checkpoints`).
    pub fn save(&self, best: bool) -> Result<()> {
        let meta = self.meta();
        let out = &self.cfg.train.out;
        checkpoint::save(&out.join("last.ckpt"), &meta, &self.model, Some(&self.optim))?;
        if best {
            checkpoint::save(&out.join("best.ckpt"), &meta, &self.model, None)?;
        }
        if self.cfg.train.keep_checkpoints {
            checkpoint::save(&out.join(step_checkpoint_name(self.step)), &meta, &self.model, None)?;
        }
        Ok(())
    }

    /// Trains until `train.steps` (or `until`), with progress bar, log and checkpoints.
    pub fn run(&mut self, until: Option<usize>, show_progress: bool) -> Result<PathBuf> {
        let end = until.unwrap_or(self.cfg.train.steps).min(self.cfg.train.steps);
        let out = self.cfg.train.out.clone();
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let log_path = out.join(LOG_FILE);
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .with_context(|| format!("opening {}", log_path.display()))?;
        let bar = dmcf_data::progress::Progress::new(
            "train",
            "steps",
            end as u64,
            show_progress,
            "{bar:30} {pos}/{len} {msg} ETA {eta}",
        );
        bar.set_position(self.step as u64);
        while self.step < end {
            let s = match self.train_step() {
                Ok(s) => s,
                Err(e) => {
                    bar.abandon();
                    return Err(e.context(format!(
                        "training stopped; the last good checkpoint is {}",
                        out.join("last.ckpt").display()
                    )));
                }
            };
            bar.set_message(format!("loss {:.4} lr {:.1e} T {} W {}", s.loss, s.lr, s.window, s.warmup));
            bar.set_position(self.step as u64);
            let mut rec = serde_json::to_value(&s)?;
            let last = self.step == end;
            let mut best = false;
            if self.cfg.train.validate_every > 0 && (self.step % self.cfg.train.validate_every == 0 || last) {
                if let Some(v) = self.validate()? {
                    rec["valid_mean_distance"] = v.into();
                    if self.best_valid.is_none_or(|b| v < b) {
                        self.best_valid = Some(v);
                        best = true;
                    }
                }
            }
            writeln!(log, "{rec}")?;
            if self.step % self.cfg.train.checkpoint_every == 0 || last {
                self.save(best)?;
            } else if best {
                checkpoint::save(&out.join("best.ckpt"), &self.meta(), &self.model, None)?;
            }
            if crate::interrupt::requested() {
                bar.abandon();
                if !(self.step % self.cfg.train.checkpoint_every == 0 || last) {
                    self.save(false)?;
                }
                bail!(
                    "interrupted after step {}: saved {} (continue with --resume)",
                    self.step,
                    out.join("last.ckpt").display()
                );
            }
        }
        bar.finish();
        if !out.join("best.ckpt").exists() {
            checkpoint::save(&out.join("best.ckpt"), &self.meta(), &self.model, None)?;
        }
        Ok(out)
    }
}

/// The per-step log in a run's `train.out`: one JSON record per line.
const LOG_FILE: &str = "train.jsonl";

/// What a run leaves in its `train.out`: checkpoints, log, `dmcf train`'s test report, and
/// `dmcf eval`'s outputs (`eval-[sph-]<dataset>-<split>[.json]`, scored beside those weights).
fn is_run_output(name: &str) -> bool {
    matches!(name, "last.ckpt" | "best.ckpt" | LOG_FILE | "eval.json" | "eval")
        || name.starts_with("eval-")
        || name
            .strip_prefix("step")
            .and_then(|n| n.strip_suffix(".ckpt"))
            .and_then(|n| n.parse::<usize>().ok())
            .is_some_and(|step| step_checkpoint_name(step) == name)
}

/// The file name of the checkpoint kept for `step` (`train.keep_checkpoints`).
pub fn step_checkpoint_name(step: usize) -> String {
    format!("step{step}.ckpt")
}

/// A fresh run in a directory that holds an earlier run moves the earlier run's files into
/// `previous-N/` (nothing written is lost, and no stale checkpoint is taken for this run's).
fn archive_previous_run(out: &std::path::Path) -> Result<()> {
    // A missing directory holds nothing to move.
    let Ok(dir) = std::fs::read_dir(out) else { return Ok(()) };
    let names: Vec<String> = dir
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_run_output(n))
        .collect();
    if names.is_empty() {
        return Ok(());
    }
    let dest = (1..).map(|k| out.join(format!("previous-{k}"))).find(|d| !d.exists()).expect("a free name");
    std::fs::create_dir_all(&dest).with_context(|| format!("creating {}", dest.display()))?;
    for n in &names {
        let p = out.join(n);
        std::fs::rename(&p, dest.join(n)).with_context(|| format!("moving {} to {}", p.display(), dest.display()))?;
    }
    eprintln!("{} held an earlier run: moved to {} (use --resume to continue a run)", out.display(), dest.display());
    Ok(())
}

/// On resume, `train.jsonl` keeps only the records of the steps the checkpoint holds: a run
/// stopped after its last checkpoint has logged steps that the resumed run does again (the
/// same, as each step's randomness is seeded by its index), which would otherwise be logged
/// twice. Rewritten through a temporary file; a missing log is left missing.
fn trim_log(path: &std::path::Path, step: usize) -> Result<()> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let kept = log_records_up_to(&text, step)
        .map_err(|(line, why)| anyhow::anyhow!("{}: line {line}: {why}; cannot resume its log", path.display()))?;
    if kept.len() != text.len() {
        dmcf_data::io::write_atomic(path, kept.as_bytes())?;
    }
    Ok(())
}

/// The lines of a training log (one JSON record with a `step` per line) up to and including
/// `step`. A last line without its newline is a record torn by a killed process and is dropped;
/// any other line that is not a record is an error `(line number, why)`.
fn log_records_up_to(text: &str, step: usize) -> std::result::Result<String, (usize, String)> {
    let mut kept = String::with_capacity(text.len());
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            break;
        }
        let record: serde_json::Value = serde_json::from_str(line).map_err(|e| (i + 1, e.to_string()))?;
        let s = record.get("step").and_then(|s| s.as_u64()).ok_or((i + 1, "no `step`".to_string()))?;
        if s as usize <= step {
            kept.push_str(line);
        }
    }
    Ok(kept)
}

/// The rotation of one training scene that `[train] rotation` asks for (none: the identity,
/// drawing nothing).
fn draw_rotation(t: &crate::train::config::TrainSection, rng: &mut impl Rng) -> Rotation {
    use crate::train::config::SceneRotation;
    match t.rotation {
        SceneRotation::Any => random_rotation(rng),
        SceneRotation::Cube => cube_rotations()[rng.gen_range(0..24)],
        SceneRotation::GravityAxis => rotation_about_y(rng.gen_range(0.0..std::f32::consts::TAU)),
        SceneRotation::None => Rotation::IDENTITY,
    }
}

/// Rotation about y (the gravity axis) by `angle` radians.
pub fn rotation_about_y(angle: f32) -> Rotation {
    let (s, c) = angle.sin_cos();
    Rotation([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
}

/// A rotation drawn uniformly over SO(3): the unit quaternion of four standard normal draws
/// (its direction is uniform on the 3-sphere, which covers SO(3) twice, evenly).
pub fn random_rotation(rng: &mut impl Rng) -> Rotation {
    let q: [f64; 4] = std::array::from_fn(|_| rng.sample::<f64, _>(rand_distr::StandardNormal));
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    let [w, x, y, z] = q.map(|v| v / n);
    let m = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ];
    Rotation(m.map(|r| r.map(|v| v as f32)))
}

/// The 24 rotations that map the coordinate axes onto themselves: the signed permutation
/// matrices of determinant +1.
pub fn cube_rotations() -> Vec<Rotation> {
    let perms = [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]];
    let mut out = Vec::with_capacity(24);
    for (i, perm) in perms.iter().enumerate() {
        // The first three are even permutations, the last three odd.
        let parity = if i < 3 { 1.0 } else { -1.0 };
        for signs in 0..8u32 {
            let sign = |k: usize| if signs >> k & 1 == 1 { -1.0f32 } else { 1.0 };
            if sign(0) * sign(1) * sign(2) != parity {
                continue;
            }
            let mut m = [[0.0f32; 3]; 3];
            for (row, &col) in perm.iter().enumerate() {
                m[row][col] = sign(row);
            }
            out.push(Rotation(m));
        }
    }
    out
}

fn rotate_scene(scene: &Scene, r: &Rotation) -> Scene {
    Scene {
        boundary: rotate_points(r, &scene.boundary),
        normals: rotate_points(r, &scene.normals),
        gravity: r.apply(&scene.gravity),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_log_keeps_the_checkpointed_steps_only() {
        let log = "{\"step\":1}\n{\"step\":2,\"loss\":0.5}\n{\"step\":3}\n{\"step\":4}\n";
        assert_eq!(log_records_up_to(log, 2).unwrap(), "{\"step\":1}\n{\"step\":2,\"loss\":0.5}\n");
        assert_eq!(log_records_up_to(log, 9).unwrap(), log, "nothing past the checkpoint: unchanged");
        let torn = "{\"step\":1}\n{\"step\":2}\n{\"st";
        assert_eq!(log_records_up_to(torn, 9).unwrap(), "{\"step\":1}\n{\"step\":2}\n");
        assert_eq!(log_records_up_to("{\"step\":1}\ngarbage\n{\"step\":2}\n", 9).unwrap_err().0, 2);
        let e = log_records_up_to("{\"loss\":1}\n", 9).unwrap_err();
        assert_eq!(e, (1, "no `step`".to_string()));
    }

    #[test]
    fn trimming_a_log_names_the_file_and_line() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("train.jsonl");
        trim_log(&p, 3).unwrap();
        assert!(!p.exists(), "a missing log stays missing");
        std::fs::write(&p, "{\"step\":3}\n{\"step\":4}\n").unwrap();
        trim_log(&p, 3).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{\"step\":3}\n");
        std::fs::write(&p, b"{\"step\":3}\n\xff\n").unwrap();
        let e = format!("{:#}", trim_log(&p, 3).unwrap_err());
        assert!(e.contains("reading") && e.contains("train.jsonl"), "a log that is not text: {e}");
        std::fs::write(&p, "{\"step\":3}\n[1]\n").unwrap();
        let e = trim_log(&p, 3).unwrap_err().to_string();
        assert!(e.contains("train.jsonl: line 2"), "{e}");
    }

    #[test]
    fn a_fresh_run_moves_the_previous_runs_files_aside() {
        let d = tempfile::tempdir().unwrap();
        archive_previous_run(d.path()).unwrap();
        assert!(!d.path().join("previous-1").exists(), "nothing to move in an empty directory");
        std::fs::write(d.path().join("last.ckpt"), b"old").unwrap();
        std::fs::write(d.path().join("train.jsonl"), b"{}").unwrap();
        archive_previous_run(d.path()).unwrap();
        assert_eq!(std::fs::read(d.path().join("previous-1/last.ckpt")).unwrap(), b"old");
        assert!(d.path().join("previous-1/train.jsonl").exists());
        assert!(!d.path().join("last.ckpt").exists());
        std::fs::write(d.path().join("best.ckpt"), b"older").unwrap();
        std::fs::write(d.path().join("eval-droplets2d-test.json"), b"{}").unwrap();
        std::fs::create_dir(d.path().join("eval-droplets2d-test")).unwrap();
        std::fs::write(d.path().join("evaluation-notes.txt"), b"mine").unwrap();
        std::fs::write(d.path().join(step_checkpoint_name(100)), b"kept").unwrap();
        std::fs::write(d.path().join("step-notes.ckpt"), b"mine").unwrap();
        archive_previous_run(d.path()).unwrap();
        assert!(d.path().join("previous-2/step100.ckpt").exists(), "kept step checkpoints move too");
        assert!(d.path().join("step-notes.ckpt").exists(), "a file the trainer does not write stays");
        assert!(d.path().join("previous-2/best.ckpt").exists(), "earlier archives are kept");
        assert!(d.path().join("previous-2/eval-droplets2d-test.json").exists(), "dmcf eval's reports move too");
        assert!(d.path().join("previous-2/eval-droplets2d-test").is_dir());
        assert!(d.path().join("evaluation-notes.txt").exists(), "files that are not the run's stay");
        assert!(d.path().join("previous-1/last.ckpt").exists(), "no archive moves into another");
    }

    #[test]
    fn rotation_about_gravity_keeps_heights_and_distances() {
        let p = vec![[1.0f32, 2.0, 0.5], [-0.3, 0.1, 0.7]];
        let q = rotate_points(&rotation_about_y(1.234), &p);
        for (a, b) in p.iter().zip(&q) {
            assert_eq!(a[1], b[1]);
            assert!(((a[0] * a[0] + a[2] * a[2]) - (b[0] * b[0] + b[2] * b[2])).abs() < 1e-6);
        }
        let d = |u: &[f32; 3], v: &[f32; 3]| (0..3).map(|k| (u[k] - v[k]).powi(2)).sum::<f32>();
        assert!((d(&p[0], &p[1]) - d(&q[0], &q[1])).abs() < 1e-5);
    }

    fn det3(m: &[[f64; 3]; 3]) -> f64 {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// Random rotations are proper (orthonormal, det +1) and send gravity every way: over 4000
    /// draws the image of −y averages to ~0 (σ of each component ≈ 1/√(3·4000) ≈ 0.009) and
    /// lands within 30° of each of the six axis directions about as often as a uniform
    /// direction does (the cap's share of the sphere, (1 − cos 30°)/2 = 6.7 %, σ ≈ 0.4 %).
    #[test]
    fn random_rotations_are_proper_and_uniform() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 4000;
        let mut mean = [0.0f64; 3];
        let mut near = [0usize; 6];
        for _ in 0..n {
            let r = random_rotation(&mut rng);
            let m = r.0.map(|row| row.map(|v| v as f64));
            for i in 0..3 {
                for j in 0..3 {
                    let dot: f64 = (0..3).map(|k| m[i][k] * m[j][k]).sum();
                    assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5, "R Rᵀ = I: {m:?}");
                }
            }
            let det = det3(&m);
            assert!((det - 1.0).abs() < 1e-5, "a rotation, not a reflection: det {det}");
            let g = r.apply(&[0.0, -1.0, 0.0]);
            for k in 0..3 {
                mean[k] += g[k] as f64 / n as f64;
                if g[k] as f64 > 30f64.to_radians().cos() {
                    near[2 * k] += 1;
                }
                if (-g[k] as f64) > 30f64.to_radians().cos() {
                    near[2 * k + 1] += 1;
                }
            }
        }
        assert!(mean.iter().all(|m| m.abs() < 0.05), "mean image of -y: {mean:?}");
        for c in near {
            let f = c as f64 / n as f64;
            assert!((f - 0.067).abs() < 0.015, "fraction within 30 degrees of an axis direction: {f} ({near:?})");
        }
    }

    /// 24 distinct proper rotations, each a signed permutation, closed under composition, and
    /// between them they turn -y into each of the six axis directions four times.
    #[test]
    fn the_cube_has_24_rotations_that_send_gravity_to_each_wall() {
        let rs = cube_rotations();
        assert_eq!(rs.len(), 24);
        let mul = |a: &Rotation, b: &Rotation| {
            Rotation(std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a.0[i][k] * b.0[k][j]).sum())))
        };
        for (i, a) in rs.iter().enumerate() {
            let m = a.0.map(|row| row.map(|v| v as f64));
            assert_eq!(det3(&m), 1.0, "{m:?}");
            assert!(rs[..i].iter().all(|b| b != a), "distinct");
            for b in &rs {
                assert!(rs.contains(&mul(a, b)), "closed under composition");
            }
        }
        let mut hits = std::collections::HashMap::new();
        for r in &rs {
            let g = r.apply(&[0.0, -1.0, 0.0]);
            *hits.entry(g.map(|v| v as i32)).or_insert(0) += 1;
        }
        assert_eq!(hits.len(), 6, "{hits:?}");
        assert!(hits.values().all(|&n| n == 4), "{hits:?}");
    }

    /// Each `[train] rotation` gives its kind of rotation: none the identity, `gravity_axis` one
    /// that keeps y, `cube` one of the cube's (sending gravity to every axis direction over 200
    /// draws), `any` one that sends gravity off the axes.
    #[test]
    fn each_rotation_key_draws_its_kind_of_rotation() {
        let section = |text: &str| toml::from_str::<crate::train::config::TrainSection>(text).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let draws = |t: &crate::train::config::TrainSection, rng: &mut ChaCha8Rng| {
            (0..200).map(|_| draw_rotation(t, rng).apply(&[0.0, -1.0, 0.0])).collect::<Vec<_>>()
        };
        assert!(draws(&section(""), &mut rng).iter().all(|g| *g == [0.0, -1.0, 0.0]));
        assert!(draws(&section("rotation = 'gravity_axis'"), &mut rng).iter().all(|g| (g[1] + 1.0).abs() < 1e-6));
        let cube = cube_rotations();
        let t = section("rotation = 'cube'");
        let mut seen = std::collections::HashSet::new();
        for _ in 0..200 {
            let r = draw_rotation(&t, &mut rng);
            assert!(cube.contains(&r));
            seen.insert(r.apply(&[0.0, -1.0, 0.0]).map(|v| v as i32));
        }
        assert_eq!(seen.len(), 6, "gravity along every axis direction: {seen:?}");
        let off_axis =
            draws(&section("rotation = 'any'"), &mut rng).iter().filter(|g| g.iter().all(|v| v.abs() < 0.9)).count();
        assert!(off_axis > 100, "{off_axis} of 200 off the axes");
    }

    #[test]
    fn rotation_any_needs_3d_and_no_rotation_normalisation() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.toml");
        let write = |model: &str| {
            std::fs::write(&p, format!("[data]\ndataset = 'ds'\n[model]\n{model}\n[train]\nrotation = 'any'\n"))
                .unwrap();
            crate::train::config::TrainConfig::from_file(&p, &[])
        };
        let e = write("preset = 'liquid3d'\nrotation_normalisation = true").unwrap_err().to_string();
        assert!(
            e.contains("train.rotation = \"any\"") && e.contains("rotation_normalisation") && e.contains("c.toml"),
            "{e}"
        );
        let e = write("preset = 'column1d'\nrotation_normalisation = false").unwrap_err().to_string();
        assert!(e.contains("train.rotation = \"any\"") && e.contains("3D"), "{e}");
        let c = write("preset = 'liquid3d'\nrotation_normalisation = false").unwrap();
        assert_eq!(c.train.rotation, crate::train::config::SceneRotation::Any);
        // One key, one rotation: the booleans it replaced are unknown keys, named.
        std::fs::write(&p, "[data]\ndataset = 'ds'\n[model]\npreset = 'liquid3d'\n[train]\nrotate_cube = true\n")
            .unwrap();
        let e = crate::train::config::TrainConfig::from_file(&p, &[]).unwrap_err().to_string();
        assert!(e.contains("rotate_cube") && e.contains("c.toml"), "{e}");
    }
}
