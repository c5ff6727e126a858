//! The training config (`dmcf train CONFIG`): TOML with `[data]`, `[model]`, `[train]`,
//! `[eval]`. Every field is documented and defaulted except the dataset; unknown keys are an
//! error naming the key and the file; `--set section.key=value` overrides a key (the value is
//! read as TOML, else as a string).

use std::path::{Path, PathBuf};

use dmcf_core::device::BackendKind;
use dmcf_core::network::config::from_toml_table;
use dmcf_core::network::NetworkConfig;
use serde::{Deserialize, Serialize};

/// A config problem, naming the file (and the key where there is one).
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", file.display())]
pub struct ConfigFileError {
    pub file: PathBuf,
    pub message: String,
}

/// `[data]`: where the dataset is and how to make it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSection {
    /// Dataset directory with `train/`, `valid/`, `test/` (relative to the config file).
    pub dataset: PathBuf,
    /// Generation config (`configs/data/*.toml`) run by `dmcf train` when the dataset is missing.
    #[serde(default)]
    pub generate: Option<PathBuf>,
    /// More datasets whose `train/` splits join `dataset`'s in training (e.g. scenes the main
    /// family rarely draws); validation and evaluation use `dataset` alone.
    #[serde(default)]
    pub extra: Vec<ExtraData>,
}

/// One entry of `[data] extra`: `{ dataset = "…", generate = "…" }`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraData {
    /// Dataset directory with a `train/` split (relative to the config file).
    pub dataset: PathBuf,
    /// Generation config run by `dmcf train` when its `train/` is missing.
    #[serde(default)]
    pub generate: Option<PathBuf>,
}

fn d_steps() -> usize {
    50_000
}
fn d_batch() -> usize {
    4
}
fn d_lr() -> f64 {
    1e-3
}
fn d_lr_bounds() -> Vec<usize> {
    vec![20_000, 25_000, 30_000, 35_000, 40_000, 45_000]
}
fn d_windows() -> Vec<usize> {
    vec![3, 5]
}
fn d_window_bounds() -> Vec<usize> {
    vec![15_000]
}
fn d_blend() -> usize {
    200
}
fn d_warmup_max() -> Vec<usize> {
    vec![0, 5, 10, 20]
}
fn d_warmup_bounds() -> Vec<usize> {
    vec![10_000, 20_000, 30_000]
}
fn d_density() -> f64 {
    0.05
}
fn d_fac() -> f64 {
    1000.0
}
fn d_nscale() -> f64 {
    0.25
}
fn d_gamma() -> f64 {
    0.5
}
fn d_workers() -> usize {
    1
}
fn d_jitter() -> f32 {
    5e-4
}
fn d_every() -> usize {
    1000
}
fn d_out() -> PathBuf {
    PathBuf::from("runs/default")
}
fn d_vframes() -> usize {
    50
}

/// How frames added at a window change are blended in (`[train] window_blend_rule`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlendRule {
    /// Every added frame ramps from 1/blend to 1 over `window_blend` steps.
    #[default]
    Uniform,
    /// The original DMCF code (`pipelines/simulator.py`): with `a = (since + 1)/blend`, the
    /// k-th added frame of `diff` weighs `clamp(a − k/diff, 0, 1)`, so the later ones follow.
    Dmcf,
}

/// The random rotation of each training scene (`[train] rotation`), an augmentation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneRotation {
    /// Not rotated.
    #[default]
    None,
    /// About the gravity axis by a uniform angle (the paper's 3D augmentation).
    GravityAxis,
    /// The whole scene (fluid, boundary, normals and gravity), uniformly over all 3D rotations:
    /// every wall of the box meets gravity, not just the floor. Only in 3D and with `[model]
    /// rotation_normalisation = false` (the normalisation would undo it).
    Any,
    /// The whole scene, by one of the 24 rotations that map the coordinate axes onto themselves
    /// (the cube's): an axis-aligned box stays axis-aligned and each of its walls faces every
    /// direction the floor does. The same conditions as `Any`.
    Cube,
}

/// `[train]`: docs/method.md §6 (defaults: the 1D column's settings).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSection {
    /// Optimiser steps.
    #[serde(default = "d_steps")]
    pub steps: usize,
    /// Scenes per batch.
    #[serde(default = "d_batch")]
    pub batch: usize,
    /// Initial learning rate.
    #[serde(default = "d_lr")]
    pub lr: f64,
    /// Steps at which the learning rate halves.
    #[serde(default = "d_lr_bounds")]
    pub lr_halve_at: Vec<usize>,
    /// Rollout lengths T (frames with gradients) …
    #[serde(default = "d_windows")]
    pub windows: Vec<usize>,
    /// … switching at these steps.
    #[serde(default = "d_window_bounds")]
    pub window_bounds: Vec<usize>,
    /// Steps over which a newly added frame is blended into the loss.
    #[serde(default = "d_blend")]
    pub window_blend: usize,
    /// How frames added at a window change are blended in: `uniform` (each ramps from
    /// 1/blend to 1) or `dmcf` (the original's: the later ones follow the earlier).
    #[serde(default)]
    pub window_blend_rule: BlendRule,
    /// Maximum warm-up W (frames without gradients) …
    #[serde(default = "d_warmup_max")]
    pub warmup_max: Vec<usize>,
    /// … switching at these steps.
    #[serde(default = "d_warmup_bounds")]
    pub warmup_bounds: Vec<usize>,
    /// Which ground-truth frames the warm-up and the unrolled steps are compared with: `dmcf`
    /// (the default: the original code's, one frame behind after a full warm-up) or `after`
    /// (the frames the state has reached); see `unroll::WarmupTargets`.
    #[serde(default)]
    pub warmup_targets: crate::train::unroll::WarmupTargets,
    /// Warm-up stops early when the max-density error exceeds this and is rising.
    #[serde(default = "d_density")]
    pub max_density_error: f64,
    /// Loss factor `fac`.
    #[serde(default = "d_fac")]
    pub loss_factor: f64,
    /// Neighbour weight `s` in `exp(−s·c_i)`.
    #[serde(default = "d_nscale")]
    pub neighbor_scale: f64,
    /// Exponent of the distance: `(|x − y|² + 1e-9)^gamma`.
    #[serde(default = "d_gamma")]
    pub gamma: f64,
    /// σ of the Gaussian jitter on input positions, metres.
    #[serde(default = "d_jitter")]
    pub jitter: f32,
    /// σ of GNS's random-walk noise on the input velocities, m/s (0: none, the default): the
    /// C velocities a sample starts from (the current one and the history) get the running sum
    /// of C draws of σ/√C each, oldest first, so that the current one's noise has σ.
    #[serde(default)]
    pub velocity_noise: f32,
    /// How each training scene is rotated: `"none"`, `"gravity_axis"` (the paper's 3D
    /// augmentation), `"any"` or `"cube"` ([`SceneRotation`]).
    #[serde(default)]
    pub rotation: SceneRotation,
    /// Seed of everything random in training.
    #[serde(default)]
    pub seed: u64,
    /// Data-parallel workers: the scenes of a batch are split over this many threads, each
    /// with its own replica of the model (its own autodiff graph), and their gradients are
    /// summed before the optimiser step. 1 = one graph for the whole batch. The random draws
    /// and the loss are those of 1 worker; gradients agree to float round-off.
    #[serde(default = "d_workers")]
    pub workers: usize,
    /// Checkpoint every N steps.
    #[serde(default = "d_every")]
    pub checkpoint_every: usize,
    /// Also keep each checkpoint as `step<N>.ckpt` (parameters only, for `dmcf eval`, `stress`
    /// or `average` of any step; `--resume` continues from `last.ckpt`). Off: only `last.ckpt`
    /// and `best.ckpt` are kept.
    #[serde(default)]
    pub keep_checkpoints: bool,
    /// Validate every N steps (0: never).
    #[serde(default = "d_every")]
    pub validate_every: usize,
    /// Frames of each validation rollout.
    #[serde(default = "d_vframes")]
    pub validate_frames: usize,
    /// Run directory (relative to the config file): checkpoints, log, metrics.
    #[serde(default = "d_out")]
    pub out: PathBuf,
    /// Checkpoint whose parameters a fresh run starts from (fine-tuning; relative to the config
    /// file). Its `[model]` must equal the config's; the optimiser state, the step count (and so
    /// every schedule) and the best validation start afresh. `--resume` ignores it: a resumed
    /// run continues from its own `last.ckpt`.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Backend that training, evaluation, rollouts, `stress` and `bench` run the network on:
    /// `ndarray` (CPU, the default), `wgpu` (a binary built with `--features wgpu`) or `flex`
    /// (Burn's other CPU backend, `--features flex`).
    #[serde(default)]
    pub backend: BackendKind,
    /// Devices of the data-parallel workers (worker w on `devices[w mod len]`; specs as
    /// `dmcf_core::device::device_from_spec`: `ndarray`, `flex`, `wgpu`, `wgpu:N` for the N-th
    /// discrete GPU, `wgpu:cpu`, …). Each worker's replica and its part of the batch run there; the
    /// gradients are moved to `backend`'s device, where the model and optimiser live, and summed.
    /// Empty (the default): every worker on `backend`.
    #[serde(default)]
    pub devices: Vec<String>,
}

fn d_eframes() -> usize {
    200
}
fn d_emd_max() -> usize {
    5000
}

/// `[eval]`: rollouts on the test split.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSection {
    /// Split to evaluate.
    #[serde(default = "d_split")]
    pub split: String,
    /// Frames per rollout (capped by the scene's length).
    #[serde(default = "d_eframes")]
    pub frames: usize,
    /// Skip the exact EMD above this many particles.
    #[serde(default = "d_emd_max")]
    pub emd_max_particles: usize,
    /// Dataset to evaluate on, if not `[data] dataset` (relative to the config file).
    #[serde(default)]
    pub dataset: Option<PathBuf>,
    /// Generation config for `dataset` when it is missing.
    #[serde(default)]
    pub generate: Option<PathBuf>,
    /// Metrics to compute (`distance`, `emd`, `velocity`, `density`, `com`, `momentum`); empty
    /// = all. The others are reported as null.
    #[serde(default)]
    pub metrics: Vec<String>,
    /// One-step errors as well (networks): the model steps once from every ground-truth frame
    /// and is scored against the next (mean distance and RMSE), as many steps again as the
    /// rollout.
    #[serde(default = "d_one_step")]
    pub one_step: bool,
}
fn d_one_step() -> bool {
    true
}
fn d_split() -> String {
    "test".into()
}

impl TrainSection {
    /// The per-frame loss's `fac`, `s` and `γ`.
    pub fn loss_terms(&self) -> crate::train::unroll::LossTerms {
        crate::train::unroll::LossTerms {
            factor: self.loss_factor,
            neighbor_scale: self.neighbor_scale,
            gamma: self.gamma,
        }
    }
}

impl Default for EvalSection {
    fn default() -> Self {
        EvalSection {
            split: d_split(),
            frames: d_eframes(),
            emd_max_particles: d_emd_max(),
            dataset: None,
            generate: None,
            metrics: Vec::new(),
            one_step: d_one_step(),
        }
    }
}

/// Published weights to import instead of training (`[weights]`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsSection {
    /// safetensors file (relative to the config file).
    pub file: PathBuf,
    /// `dlf` (DeepLagrangianFluids state dict) or `dmcf` (DMCF TensorFlow variables).
    pub format: WeightsFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightsFormat {
    Dlf,
    Dmcf,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    data: Option<DataSection>,
    #[serde(default)]
    weights: Option<WeightsSection>,
    model: toml::Table,
    #[serde(default)]
    train: Option<toml::Table>,
    #[serde(default)]
    eval: Option<EvalSection>,
}

/// A whole training config, paths resolved against the config file's directory.
#[derive(Debug, Clone, Serialize)]
pub struct TrainConfig {
    pub file: PathBuf,
    pub data: Option<DataSection>,
    pub weights: Option<WeightsSection>,
    pub model: NetworkConfig,
    /// The `[model]` table as given (with overrides), for the checkpoint.
    pub model_table: toml::Table,
    pub train: TrainSection,
    pub eval: EvalSection,
}

/// Applies `key.path=value` to a table.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (path, value) = assignment.split_once('=').ok_or_else(|| format!("--set {assignment}: expected key=value"))?;
    let value: toml::Value = format!("v = {value}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let keys: Vec<&str> = path.trim().split('.').collect();
    let mut t = table;
    for k in &keys[..keys.len() - 1] {
        t = t
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("--set {assignment}: `{k}` is not a table"))?;
    }
    t.insert(keys[keys.len() - 1].to_string(), value);
    Ok(())
}

/// The keys whose values are paths (relative to the config file in the file).
const PATH_KEYS: [&str; 7] =
    ["data.dataset", "data.generate", "train.out", "train.init", "eval.dataset", "eval.generate", "weights.file"];

/// A `--set` of a path key with a relative path, made absolute from the current directory: a
/// path typed on the command line means what the shell around it means.
fn cwd_relative(assignment: &str) -> String {
    match assignment.split_once('=') {
        Some((key, value)) if PATH_KEYS.contains(&key.trim()) => {
            let raw = value.trim().trim_matches(|c| c == '"' || c == '\'');
            let p = Path::new(raw);
            match std::env::current_dir() {
                Ok(cwd) if p.is_relative() => {
                    let abs = normalize(&cwd.join(p));
                    format!("{}={}", key.trim(), toml::Value::String(abs.display().to_string()))
                }
                _ => assignment.to_string(),
            }
        }
        _ => assignment.to_string(),
    }
}

pub use dmcf_data::io::normalize;

/// Joins config-relative paths onto the config's directory, normalised.
struct Resolver<'a>(&'a Path);

impl Resolver<'_> {
    fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        normalize(&self.0.join(p))
    }
}

impl TrainConfig {
    /// [`TrainConfig::from_file`] with overrides typed on the command line: a relative path
    /// given to a path key (`--set train.out=runs/x`) is from the current directory, as the
    /// shell around it means it; in the file, and in [`TrainConfig::from_file`]'s overrides,
    /// paths are from the config file's directory.
    pub fn from_command_line(path: &Path, overrides: &[String]) -> Result<Self, ConfigFileError> {
        let overrides: Vec<String> = overrides.iter().map(|o| cwd_relative(o)).collect();
        Self::from_file(path, &overrides)
    }

    /// Reads `path` and applies `overrides` (`section.key=value`).
    pub fn from_file(path: &Path, overrides: &[String]) -> Result<Self, ConfigFileError> {
        let e = |message: String| ConfigFileError { file: path.to_path_buf(), message };
        let text = std::fs::read_to_string(path).map_err(|x| e(x.to_string()))?;
        let mut table: toml::Table = text.parse().map_err(|x: toml::de::Error| e(x.to_string()))?;
        for o in overrides {
            apply_override(&mut table, o).map_err(e)?;
        }
        let raw: RawFile = from_toml_table(table).map_err(|(key, msg)| e(format!("{key}: {msg}")))?;
        let model = NetworkConfig::from_table(raw.model.clone()).map_err(|x| e(x.to_string()))?;
        let train: TrainSection =
            from_toml_table(raw.train.unwrap_or_default()).map_err(|(key, msg)| e(format!("train.{key}: {msg}")))?;
        let dir = &Resolver(path.parent().unwrap_or(Path::new(".")));
        let mut data = raw.data;
        if let Some(d) = &mut data {
            d.dataset = dir.join(&d.dataset);
            d.generate = d.generate.as_ref().map(|g| dir.join(g));
            for x in &mut d.extra {
                x.dataset = dir.join(&x.dataset);
                x.generate = x.generate.as_ref().map(|g| dir.join(g));
            }
        }
        let mut weights = raw.weights;
        if let Some(w) = &mut weights {
            w.file = dir.join(&w.file);
        }
        let mut train = train;
        train.out = dir.join(&train.out);
        train.init = train.init.map(|i| dir.join(i));
        let mut eval = raw.eval.unwrap_or_default();
        eval.dataset = eval.dataset.map(|d| dir.join(d));
        eval.generate = eval.generate.map(|g| dir.join(g));
        let cfg = TrainConfig { file: path.to_path_buf(), data, weights, model, model_table: raw.model, train, eval };
        cfg.validate().map_err(e)?;
        Ok(cfg)
    }

    /// The dataset of the evaluation and the config that generates it.
    pub fn eval_dataset(&self) -> Option<(PathBuf, Option<PathBuf>)> {
        match &self.eval.dataset {
            Some(d) => Some((d.clone(), self.eval.generate.clone())),
            None => self.data.as_ref().map(|d| (d.dataset.clone(), d.generate.clone())),
        }
    }

    fn validate(&self) -> Result<(), String> {
        let t = &self.train;
        if t.batch == 0 {
            return Err("train.batch: must be at least 1".into());
        }
        if t.workers == 0 {
            return Err("train.workers: must be at least 1".into());
        }
        if t.windows.is_empty() || t.windows.contains(&0) || t.window_bounds.len() + 1 != t.windows.len() {
            return Err("train.windows / train.window_bounds: need k+1 positive windows for k bounds".into());
        }
        if t.warmup_max.is_empty() || t.warmup_bounds.len() + 1 != t.warmup_max.len() {
            return Err("train.warmup_max / train.warmup_bounds: need k+1 values for k bounds".into());
        }
        if !(t.lr.is_finite() && t.lr > 0.0) {
            return Err(format!("train.lr: must be positive, got {}", t.lr));
        }
        if t.checkpoint_every == 0 {
            return Err("train.checkpoint_every: must be at least 1".into());
        }
        // Counts that would make a run or a report of nothing.
        for (key, v) in
            [("train.steps", t.steps), ("train.validate_every", t.validate_every), ("eval.frames", self.eval.frames)]
        {
            if v == 0 {
                return Err(format!("{key}: must be at least 1"));
            }
        }
        let positive = [
            ("train.max_density_error", t.max_density_error),
            ("train.loss_factor", t.loss_factor),
            ("train.gamma", t.gamma),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{key}: must be positive and finite, got {v}"));
            }
        }
        for (key, v) in [
            ("train.neighbor_scale", t.neighbor_scale),
            ("train.jitter", t.jitter as f64),
            ("train.velocity_noise", t.velocity_noise as f64),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key}: must be zero or positive and finite, got {v}"));
            }
        }
        if let r @ (SceneRotation::Any | SceneRotation::Cube) = t.rotation {
            let key = format!("train.rotation = {:?}", format!("{r:?}").to_lowercase());
            if self.model.rotation_normalisation {
                return Err(format!(
                    "{key}: needs [model] rotation_normalisation = false, \
                     which would rotate every scene back to gravity along -y"
                ));
            }
            if self.model.active_axes().len() != 3 {
                return Err(format!("{key}: only for 3D models (it turns the scene out of its plane)"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_normalised_and_command_line_ones_are_from_the_current_directory() {
        assert_eq!(normalize(Path::new("a/b/../../configs/../data/x")), PathBuf::from("data/x"));
        assert_eq!(normalize(Path::new("/w/e/../c/./d")), PathBuf::from("/w/c/d"));
        assert_eq!(normalize(Path::new("../x")), PathBuf::from("../x"));
        let (_d, path) = write("[data]\ndataset = '../ds'\n[model]\npreset = 'column1d'\n[train]\nout = 'runs/a'\n");
        let cwd = std::env::current_dir().unwrap();
        let sets = ["train.out=runs/x".to_string(), "data.dataset='/abs/ds'".into()];
        let c = TrainConfig::from_command_line(&path, &sets).unwrap();
        assert_eq!(c.train.out, cwd.join("runs/x"), "--set paths are from the current directory");
        assert_eq!(c.data.unwrap().dataset, PathBuf::from("/abs/ds"));
        let c = TrainConfig::from_file(&path, &sets).unwrap();
        assert_eq!(c.train.out, path.parent().unwrap().join("runs/x"), "the library's overrides: from the file");
        let c = TrainConfig::from_file(&path, &[]).unwrap();
        assert_eq!(c.train.out, path.parent().unwrap().join("runs/a"), "file paths are from the file");
        let ds = c.data.unwrap().dataset;
        assert!(!ds.components().any(|c| c == std::path::Component::ParentDir), "normalised: {}", ds.display());
    }

    fn write(text: &str) -> (tempfile::TempDir, PathBuf) {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.toml");
        std::fs::write(&p, text).unwrap();
        (d, p)
    }

    #[test]
    fn defaults_overrides_and_errors_name_key_and_file() {
        let (_d, p) = write("[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\n[train]\nsteps = 10\n");
        let c = TrainConfig::from_file(&p, &[]).unwrap();
        assert_eq!(c.train.steps, 10);
        assert_eq!(c.train.batch, 4);
        let c = TrainConfig::from_file(&p, &["train.lr=5e-4".into(), "model.variant=nosym".into()]).unwrap();
        assert_eq!(c.train.lr, 5e-4);
        assert_eq!(c.model.variant, dmcf_core::Variant::Nosym);

        // The error of a config file that fails to load.
        let err = |text: &str| {
            let (_d, p) = write(text);
            TrainConfig::from_file(&p, &[]).unwrap_err().to_string()
        };
        let msg = err("[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\n[train]\nstepz = 10\n");
        assert!(msg.contains("stepz") && msg.contains("c.toml"), "{msg}");
        let msg = err("[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\nradiis = [1]\n");
        assert!(msg.contains("radiis") && msg.contains("c.toml"), "{msg}");
        let msg = err("[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\n[evall]\n");
        assert!(msg.contains("evall"), "{msg}");
        // A wrong value names its key (with its section), not only the value.
        let msg = err("[data]\ndataset = 'ds'\n[model]\npreset = 'column1d'\n[train]\nsteps = 'many'\n");
        assert!(msg.contains("train.steps:") && msg.contains("c.toml"), "{msg}");
        let msg = err("[data]\ndataset = 3\n[model]\npreset = 'column1d'\n");
        assert!(msg.contains("data.dataset:") && msg.contains("c.toml"), "{msg}");
    }

    #[test]
    fn extra_datasets_and_init_are_relative_to_the_config_and_checked() {
        let (d, p) = write(
            "[data]\ndataset = 'ds'\nextra = [{ dataset = 'more', generate = 'g.toml' }, { dataset = 'x' }]\n\
             [model]\npreset = 'column1d'\n[train]\ninit = 'runs/a/best.ckpt'\n",
        );
        let c = TrainConfig::from_file(&p, &[]).unwrap();
        let data = c.data.unwrap();
        assert_eq!(data.extra.len(), 2);
        assert_eq!(data.extra[0].dataset, d.path().join("more"));
        assert_eq!(data.extra[0].generate.as_deref(), Some(d.path().join("g.toml").as_path()));
        assert_eq!(data.extra[1].generate, None);
        assert_eq!(c.train.init, Some(d.path().join("runs/a/best.ckpt")));

        let (_d, p) = write("[data]\ndataset = 'ds'\nextra = [{ datset = 'more' }]\n[model]\npreset = 'column1d'\n");
        let msg = TrainConfig::from_file(&p, &[]).unwrap_err().to_string();
        assert!(msg.contains("datset") && msg.contains("c.toml"), "{msg}");
    }
}
