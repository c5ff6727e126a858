//! The trainer (docs/method.md §6): batches of scenes, a warm-up of W steps with the current model
//! and no gradients (stopped early when the max-density error is above the bound and rising),
//! then T frames unrolled with gradients through the whole rollout against the ground truth
//! *after* the warm-up, Adam with the piecewise learning rate, checkpoints, validation, and a
//! JSON-lines log.
//!
//! Everything random in step k is drawn from a generator seeded by (seed, k), so a run resumed
//! from a checkpoint continues exactly as the uninterrupted run.

use dmcf_core::Point;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use dmcf_core::network::gns::{Statistics, StatisticsSums};
use dmcf_core::network::rotation::{rotate_points, Rotation};
use dmcf_core::simulator::rollout;
use dmcf_core::Network;
use dmcf_data::metrics::mean_distance;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::cluster::Collective;
use crate::train::allreduce::sum_step;
use crate::train::augment::{draw_rotation, rotate_scene};
use crate::train::checkpoint::{self, CheckpointMeta};
use crate::train::config::TrainConfig;
use crate::train::dataset::{read_split, SceneData};
use crate::train::run_files::{archive_previous_run, step_checkpoint_name, trim_log, LOG_FILE};
use crate::train::schedule::{learning_rate, warmup_max, window};
use crate::train::unroll::{unroll, State, UnrollSettings};
use dmcf_core::device::BackendKind;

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
    /// Velocity-noise increments (`[train] velocity_noise`), per particle, per velocity (oldest
    /// first) and active axis (empty: none), m/s.
    velocity_noise: Vec<f32>,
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
    /// The data-parallel workers' thread pools, one per worker, which split this process's
    /// threads between them (empty: 1 worker). A worker's kernels then run on its own cores:
    /// inside the shared pool every worker's parallel loops waited on each other's
    /// (docs/performance.md, *Training*).
    worker_pools: Vec<rayon::ThreadPool>,
    /// The processes training together (MPI ranks), `None`: this one alone. Rank r takes the
    /// batch elements b with b mod R = r; rank 0 alone writes the log, validates and saves.
    group: Option<Arc<dyn Collective>>,
    /// Ctrl-C was pressed here (or, in a group, on any process) during the last step: every
    /// process stops after the same step.
    stop: bool,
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

/// One thread pool per data-parallel worker, `threads / workers` threads each (at least 1);
/// none for a single worker, which runs in the caller's pool.
fn worker_pools(workers: usize, threads: usize) -> Result<Vec<rayon::ThreadPool>> {
    if workers <= 1 {
        return Ok(Vec::new());
    }
    let each = (threads / workers).max(1);
    (0..workers)
        .map(|w| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(each)
                .thread_name(move |i| format!("dmcf-worker{w}-{i}"))
                .build()
                .with_context(|| format!("the thread pool of training worker {w}"))
        })
        .collect()
}

/// The autodiff device of `[train] backend` (an error naming the config when that backend is
/// not compiled in).
pub fn train_device(cfg: &TrainConfig) -> Result<Device> {
    Ok(crate::eval::eval_device(cfg)?.autodiff())
}

/// GNS's normalisation statistics of the training scenes (every frame), `dt` seconds apart.
pub fn gns_statistics(train: &[SceneData], dt: f32) -> Statistics {
    let mut sums = StatisticsSums::default();
    for sd in train {
        let pos: Vec<&[Point]> = sd.frames.iter().map(|f| f.pos.as_slice()).collect();
        let vel: Vec<&[Point]> = sd.frames.iter().map(|f| f.vel.as_slice()).collect();
        sums.add_scene(&pos, &vel, dt, sd.scene.gravity);
    }
    sums.statistics()
}

/// GNS's random-walk noise on the C velocities of `state` (`c` = C): `draws` holds, per particle,
/// C increments per active axis, oldest velocity first; the velocity of age j (0 = current)
/// gets the sum of the first C − j increments.
fn add_velocity_noise(state: &mut State, draws: &[f32], c: usize, axes: &[usize]) {
    let d = axes.len();
    for (i, v) in state.vel.iter_mut().enumerate() {
        let mine = &draws[i * c * d..(i + 1) * c * d];
        for (k, &a) in axes.iter().enumerate() {
            let mut walk = 0.0f32;
            for step in 0..c {
                walk += mine[step * d + k];
                let age = c - 1 - step;
                if age == 0 {
                    v[a] += walk;
                } else if let Some(h) = state.history.as_mut() {
                    h[i * 3 * (c - 1) + 3 * (age - 1) + a] += walk;
                }
            }
        }
    }
}

fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(0.9).with_beta_2(0.999).with_epsilon(1e-6).init()
}

impl Trainer {
    /// A fresh run (or, with `resume`, continuing from `out/last.ckpt`).
    pub fn new(cfg: TrainConfig, resume: bool) -> Result<Self> {
        Self::new_in(cfg, resume, None)
    }

    /// [`Trainer::new`] as one process of `group` (every process with the same config: they
    /// start from the same weights or the same checkpoint).
    pub fn new_in(cfg: TrainConfig, resume: bool, group: Option<Arc<dyn Collective>>) -> Result<Self> {
        let lead = group.as_ref().is_none_or(|g| g.rank() == 0);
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
        let worker_pools = worker_pools(cfg.train.workers.min(cfg.train.batch), rayon::current_num_threads())?;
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
            if lead {
                trim_log(&cfg.train.out.join(LOG_FILE), step)?;
            }
        } else {
            if let Some(path) = &cfg.train.init {
                let ck = checkpoint::load(path).with_context(|| format!("{}: train.init", cfg.file.display()))?;
                check_init(&ck, &cfg, path)?;
                model = ck.model(model)?;
            }
            if cfg.model.variant == dmcf_core::Variant::Gns && cfg.train.init.is_none() {
                let stats = gns_statistics(&train, cfg.model.dt);
                model.gns.as_mut().expect("gns variant").set_statistics(&stats);
            }
            if lead {
                archive_previous_run(&cfg.train.out)?;
            }
        }
        Ok(Trainer {
            cfg,
            model,
            optim,
            step,
            best_valid,
            train,
            valid,
            device,
            worker_devices,
            worker_pools,
            group,
            stop: false,
        })
    }

    /// Velocities per sample the network reads, C: the current one and the history (GNS's
    /// `velocities`; 1 for the other variants).
    fn velocities(&self) -> usize {
        match self.cfg.model.variant {
            dmcf_core::Variant::Gns => self.cfg.model.gns().velocities,
            _ => 1,
        }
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
        let mut velocity_noise = Vec::new();
        if t.velocity_noise > 0.0 {
            let c = self.velocities();
            let normal = Normal::new(0.0f32, t.velocity_noise / (c as f32).sqrt()).expect("positive σ");
            let axes = self.cfg.model.active_axes().len();
            velocity_noise = (0..sd.frames[start].pos.len() * c * axes).map(|_| normal.sample(rng)).collect();
        }
        Ok(SamplePlan { scene, warmup, start, rotation, jitter, velocity_noise })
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
        let rot = |p: &[Point]| rotate_points(&plan.rotation, p);
        let truth = |offset: usize| rot(&sd.frames[start + offset].pos);
        let axes = self.cfg.model.active_axes();
        let c = self.velocities();
        let perturb = |state: &mut State| {
            if !plan.jitter.is_empty() {
                let mut noise = plan.jitter.iter();
                for p in state.pos.iter_mut() {
                    for &a in axes {
                        p[a] += *noise.next().expect("one draw per particle and axis");
                    }
                }
            }
            if !plan.velocity_noise.is_empty() {
                add_velocity_noise(state, &plan.velocity_noise, c, axes);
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
        let mut state = State::new(rot(&sd.frames[start].pos), rot(&sd.frames[start].vel));
        if c > 1 {
            // The velocities of the frames before the start, the first frame's where there are
            // none (as a rollout from frame 0 starts).
            let past: Vec<Vec<Point>> = (1..c).map(|j| rot(&sd.frames[start.saturating_sub(j)].vel)).collect();
            let n = state.pos.len();
            let mut h = Vec::with_capacity(n * 3 * (c - 1));
            for i in 0..n {
                for v in &past {
                    h.extend_from_slice(&v[i]);
                }
            }
            state.history = Some(h);
        }
        let u = unroll(model, inference, &scene, state, &truth, perturb, &settings, &label)?;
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
        let all = (0..t.batch).map(|_| self.plan_sample(&mut rng, len, wmax)).collect::<Result<Vec<_>>>()?;
        // This process's share of the batch (all of it alone).
        let (rank, ranks) = self.group.as_ref().map_or((0, 1), |g| (g.rank(), g.size()));
        let plans: Vec<&SamplePlan> = all.iter().skip(rank).step_by(ranks).collect();
        let workers = t.workers.min(plans.len());
        let (value, grads, warm_sum) = if plans.is_empty() {
            (0.0, GradientsParams::new(), 0)
        } else if workers == 1 && self.worker_devices.is_empty() {
            self.part_gradients(&self.model, &plans, k, &weights)?
        } else {
            // Data parallel: element b goes to worker b mod W. Each worker forks the model (new
            // autodiff leaves, same parameter ids), so its graph is its own and the backward
            // passes run concurrently; the parameter gradients are then summed by id. With
            // `[train] devices`, worker w's replica lives on devices[w mod len], and its
            // gradients come back to the model's device before the sum.
            let parts: Vec<Vec<&SamplePlan>> =
                (0..workers).map(|w| plans.iter().skip(w).step_by(workers).copied().collect()).collect();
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
                        let pool = this.worker_pools.get(w);
                        scope.spawn(move || {
                            let run = || this.part_gradients(&replica, part, k, weights);
                            let (v, g, warm) = match pool {
                                Some(p) => p.install(run)?,
                                None => run()?,
                            };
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
        let stop = crate::interrupt::requested();
        let (value, grads, warm_sum, stop) = match &self.group {
            Some(g) if g.size() > 1 => sum_step(&self.model, (value, grads, warm_sum, stop), g.as_ref()),
            _ => (value, grads, warm_sum, stop),
        };
        self.stop = stop;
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
        // Rank 0 of a group writes; the others only compute their share of each step.
        let lead = self.group.as_ref().is_none_or(|g| g.rank() == 0);
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let log_path = out.join(LOG_FILE);
        let mut log: Box<dyn Write> = if lead {
            Box::new(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&log_path)
                    .with_context(|| format!("opening {}", log_path.display()))?,
            )
        } else {
            Box::new(std::io::sink())
        };
        let bar = dmcf_data::progress::Progress::new(
            "train",
            "steps",
            end as u64,
            show_progress && lead,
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
            if !lead {
                if self.stop {
                    bail!("interrupted after step {}: rank 0 saved the checkpoint", self.step);
                }
                continue;
            }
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
            if self.stop {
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
        if lead && !out.join("best.ckpt").exists() {
            checkpoint::save(&out.join("best.ckpt"), &self.meta(), &self.model, None)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::worker_pools;

    /// The workers split the threads: each pool has `threads / workers` of them (at least one),
    /// a worker's parallel loops run on its own pool's threads, and one worker gets none.
    #[test]
    fn workers_split_the_threads() {
        assert!(worker_pools(1, 4).unwrap().is_empty());
        for (workers, threads, each) in [(2, 2, 1), (2, 5, 2), (3, 2, 1), (4, 16, 4)] {
            let pools = worker_pools(workers, threads).unwrap();
            assert_eq!(pools.len(), workers);
            for (w, p) in pools.iter().enumerate() {
                assert_eq!(p.current_num_threads(), each, "{workers} workers on {threads} threads");
                let name = p.install(|| std::thread::current().name().map(str::to_owned)).unwrap_or_default();
                assert!(name.starts_with(&format!("dmcf-worker{w}-")), "worker {w} ran on {name}");
            }
        }
    }
}
