//! Dataset generation (`dmcf generate CONFIG`): a TOML config names a scene family, the splits
//! and the number of frames; every scene is simulated with the reference solver and written as
//! `<out>/<split>/sim_<index>_00.msgpack.zst`, next to a `manifest.json` with everything needed
//! to reproduce the run. Scenes run in parallel; a scene whose file exists is skipped (resume).

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::DataError;
use crate::format::{Boundary, Frame};
use crate::io::{write_atomic, write_frames};
use crate::scenes::Family;
use crate::sph::{Solver, SolverError};

/// Scenes per split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Splits {
    #[serde(default)]
    pub train: usize,
    #[serde(default)]
    pub valid: usize,
    #[serde(default)]
    pub test: usize,
}

/// The `[dataset]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSection {
    /// Output directory (relative paths are relative to the config file's directory).
    pub out: PathBuf,
    /// Seed of the scene generator.
    #[serde(default)]
    pub seed: u64,
    /// Stored frames per scene (the first is the initial state).
    pub frames: usize,
    pub splits: Splits,
}

/// The TOML file: `[dataset]` plus exactly one family section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GenerateFile {
    dataset: DatasetSection,
    column1d: Option<crate::scenes::Column1d>,
    droplets2d: Option<crate::scenes::Droplets2d>,
    obstacles2d: Option<crate::scenes::Obstacles2d>,
    liquid3d: Option<crate::scenes::Liquid3d>,
    block3d: Option<crate::scenes::Block3d>,
}

/// A generation config: `[dataset]` plus one family section (`[column1d]`, `[droplets2d]`,
/// `[obstacles2d]`, `[liquid3d]` or `[block3d]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateConfig {
    pub dataset: DatasetSection,
    pub family: Family,
}

/// Errors of generation.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("{}: {message}", file.display())]
    Config { file: PathBuf, message: String },
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("scene {scene}: {source}")]
    Solver { scene: String, source: SolverError },
}

impl GenerateConfig {
    /// Reads a config; errors name the file and the offending key.
    pub fn from_file(path: &Path) -> Result<Self, GenerateError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| GenerateError::Config { file: path.to_path_buf(), message: e.to_string() })?;
        let raw: GenerateFile = toml::from_str(&text)
            .map_err(|e| GenerateError::Config { file: path.to_path_buf(), message: e.to_string() })?;
        let mut families: Vec<Family> = [
            raw.column1d.map(Family::Column1d),
            raw.droplets2d.map(Family::Droplets2d),
            raw.obstacles2d.map(Family::Obstacles2d),
            raw.liquid3d.map(Family::Liquid3d),
            raw.block3d.map(Family::Block3d),
        ]
        .into_iter()
        .flatten()
        .collect();
        if families.len() != 1 {
            return Err(GenerateError::Config {
                file: path.to_path_buf(),
                message: format!(
                    "needs exactly one scene family section ([column1d], [droplets2d], [obstacles2d], [liquid3d] or [block3d]), found {}",
                    families.len()
                ),
            });
        }
        let mut cfg = GenerateConfig { dataset: raw.dataset, family: families.remove(0) };
        cfg.family.validate().map_err(|message| GenerateError::Config { file: path.to_path_buf(), message })?;
        if cfg.dataset.out.is_relative() {
            cfg.dataset.out = path.parent().unwrap_or(Path::new(".")).join(&cfg.dataset.out);
        }
        if cfg.dataset.frames == 0 {
            return Err(GenerateError::Config {
                file: path.to_path_buf(),
                message: "dataset.frames must be at least 1".into(),
            });
        }
        Ok(cfg)
    }
}

/// The manifest written next to the splits.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub generator: String,
    pub dims: usize,
    /// Time between frames, s.
    pub dt: f64,
    pub particle_radius: f64,
    /// `"fixed"` or `"varied"` (per scene, stored in each frame's `grav`).
    pub gravity_mode: String,
    pub seed: u64,
    pub config: GenerateConfig,
}

/// Simulates one scene into frames.
pub fn simulate_scene(
    family: &Family,
    seed: u64,
    index: usize,
    frames: usize,
    scene_id: &str,
) -> Result<Vec<Frame>, SolverError> {
    let init = family.scene(seed, index);
    let g = init.solver.gravity;
    let grav = Some([g[0] as f32, g[1] as f32, g[2] as f32]);
    let viscosity = init.solver.viscosity as f32;
    let to32 = |v: &[[f64; 3]]| v.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect::<Vec<_>>();
    let boundary = Boundary { pos: to32(&init.boundary), normals: to32(&init.boundary_normals) };
    let mut solver = Solver::new(init.solver, init.pos, init.vel, init.boundary)?;
    let mass = solver.mass as f32;
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        if f > 0 {
            solver.advance(init.frame_dt)?;
        }
        out.push(Frame {
            frame_id: f as i64,
            scene_id: scene_id.to_string(),
            pos: to32(&solver.x),
            vel: to32(&solver.v),
            m: vec![mass; solver.len()],
            viscosity: vec![viscosity; solver.len()],
            grav,
            boundary: (f == 0).then(|| boundary.clone()),
        });
    }
    Ok(out)
}

/// Generates the dataset of `cfg`; returns the number of scenes written (skipped ones excluded).
pub fn generate(cfg: &GenerateConfig, show_progress: bool) -> Result<usize, GenerateError> {
    let out = &cfg.dataset.out;
    let family = &cfg.family;
    let manifest = Manifest {
        generator: format!("dmcf-data {}", env!("CARGO_PKG_VERSION")),
        dims: family.dims(),
        dt: family.frame_dt(),
        particle_radius: family.particle_radius(),
        gravity_mode: if family.varies_gravity() { "varied" } else { "fixed" }.into(),
        seed: cfg.dataset.seed,
        config: cfg.clone(),
    };
    let manifest_path = out.join("manifest.json");
    write_atomic(&manifest_path, serde_json::to_string_pretty(&manifest).expect("manifest serialises").as_bytes())?;

    // Scene indices are global over the splits so that every scene of a dataset differs.
    let s = &cfg.dataset.splits;
    let mut jobs: Vec<(String, usize)> = Vec::new();
    let mut next = 0;
    for (split, count) in [("train", s.train), ("valid", s.valid), ("test", s.test)] {
        for _ in 0..count {
            jobs.push((split.to_string(), next));
            next += 1;
        }
    }
    let todo: Vec<(String, usize, PathBuf)> = jobs
        .into_iter()
        .map(|(split, i)| {
            let path = out.join(&split).join(format!("sim_{i:04}_00.msgpack.zst"));
            (split, i, path)
        })
        .filter(|(_, _, p)| !p.exists())
        .collect();
    let bar = if show_progress { ProgressBar::new(todo.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{spinner} generate [{bar:30}] {pos}/{len} scenes, {elapsed} elapsed, eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    todo.par_iter().try_for_each(|(_, i, path)| -> Result<(), GenerateError> {
        let scene_id = format!("sim_{i:04}");
        let frames = simulate_scene(family, cfg.dataset.seed, *i, cfg.dataset.frames, &scene_id)
            .map_err(|source| GenerateError::Solver { scene: scene_id.clone(), source })?;
        write_frames(path, &frames)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok(todo.len())
}
