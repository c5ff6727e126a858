//! A dataset split in memory: each scene's frames plus its static boundary and gravity.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_core::simulator::Scene;
use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_data::{read_frames, Frame};

use crate::train::config::TrainConfig;

/// Generates `dataset` from `gen` unless its `split/` exists.
pub fn ensure(dataset: &std::path::Path, gen: Option<&std::path::Path>, split: &str) -> Result<()> {
    if dataset.join(split).is_dir() {
        return Ok(());
    }
    let gen =
        gen.with_context(|| format!("{} has no {split}/ split and no `generate` config is named", dataset.display()))?;
    let mut g = GenerateConfig::from_file(gen)?;
    g.dataset.out = dataset.to_path_buf();
    println!("generating the dataset {} from {}", dataset.display(), gen.display());
    generate(&g, true)?;
    Ok(())
}

/// Generates every dataset the config trains on (and its evaluation set) that is missing.
pub fn ensure_dataset(cfg: &TrainConfig) -> Result<()> {
    let data = cfg.data.as_ref().context("the config has no [data] section")?;
    ensure(&data.dataset, data.generate.as_deref(), "train")?;
    for x in &data.extra {
        ensure(&x.dataset, x.generate.as_deref(), "train")?;
    }
    ensure_eval_dataset(cfg)
}

/// Generates the config's evaluation dataset if it is missing.
pub fn ensure_eval_dataset(cfg: &TrainConfig) -> Result<()> {
    let (d, g) = cfg.eval_dataset().context("the config has no [data] or [eval] dataset")?;
    ensure(&d, g.as_deref(), &cfg.eval.split)
}

/// One scene of a split.
pub struct SceneData {
    pub file: PathBuf,
    pub frames: Vec<Frame>,
    pub scene: Scene,
}

impl SceneData {
    /// Reads a scene file; gravity from the frames (`grav`), else `default_gravity`.
    pub fn read(file: &Path, default_gravity: [f32; 3]) -> Result<Self> {
        let frames = read_frames(file)?;
        if frames.is_empty() {
            bail!("{}: no frames", file.display());
        }
        let n = frames[0].len();
        if let Some((k, f)) = frames.iter().enumerate().find(|(_, f)| f.len() != n || f.vel.len() != n) {
            bail!(
                "{}: frame {k} has {} positions and {} velocities, frame 0 has {n}",
                file.display(),
                f.len(),
                f.vel.len()
            );
        }
        for (k, f) in frames.iter().enumerate() {
            if let Some(i) = f.pos.iter().chain(&f.vel).position(|p| p.iter().any(|v| !v.is_finite())) {
                bail!("{}: frame {k}: field pos/vel row {} is not finite", file.display(), i % n.max(1));
            }
        }
        let b = frames[0].boundary.clone().unwrap_or_default();
        let gravity = frames[0].grav.unwrap_or(default_gravity);
        Ok(SceneData {
            file: file.to_path_buf(),
            scene: Scene { boundary: b.pos, normals: b.normals, gravity },
            frames,
        })
    }

    pub fn name(&self) -> String {
        self.file.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    }
}

/// All scene files of `dir/split` (sorted).
pub fn split_files(dir: &Path, split: &str) -> Result<Vec<PathBuf>> {
    let d = dir.join(split);
    let files =
        dmcf_data::summary::dataset_files(&d).with_context(|| format!("split `{split}` of {}", dir.display()))?;
    Ok(files)
}

/// Reads every scene of a split.
pub fn read_split(dir: &Path, split: &str, default_gravity: [f32; 3]) -> Result<Vec<SceneData>> {
    split_files(dir, split)?.iter().map(|f| SceneData::read(f, default_gravity)).collect()
}
