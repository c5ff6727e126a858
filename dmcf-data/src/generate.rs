//! Dataset generation (`dmcf generate CONFIG`): a TOML config names a scene family, the splits
//! and the number of frames; every scene is simulated with the reference solver and written as
//! `<out>/<split>/sim_<index>_00.msgpack.zst`, next to a `manifest.json` with everything needed
//! to reproduce the run. Scenes run in parallel; a scene whose file exists is skipped (resume).
//!
//! A job split over R workers ([`Shard`]: `--shard K/R`, or MPI ranks) gives each its scenes
//! (index mod R = K); every scene depends on (seed, index) only, so the dataset is the same
//! bytes. While scenes are missing the manifest's content sits in `manifest.partial.json`
//! (checked against the config of every run, as the manifest is); `manifest.json` is written
//! once the last scene exists, by whichever run sees that.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::DataError;
use crate::format::{Boundary, Frame};
use crate::io::{write_atomic, write_frames};
use crate::scenes::Family;
use crate::shard::Shard;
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
    #[error(
        "{}: the dataset there was generated with another config ({}); its scenes would be kept under \
         a manifest that does not describe them: move the dataset away or set dataset.out to a new directory",
        dir.display(),
        differs.join(", ")
    )]
    OtherConfig { dir: PathBuf, differs: Vec<String> },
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
        cfg.family
            .validate()
            .map_err(|e| GenerateError::Config { file: path.to_path_buf(), message: e.to_string() })?;
        if cfg.dataset.out.is_relative() {
            cfg.dataset.out = crate::io::normalize(&path.parent().unwrap_or(Path::new(".")).join(&cfg.dataset.out));
        }
        if cfg.dataset.frames == 0 {
            return Err(GenerateError::Config {
                file: path.to_path_buf(),
                message: "dataset.frames must be at least 1".into(),
            });
        }
        let s = &cfg.dataset.splits;
        if s.train + s.valid + s.test == 0 {
            return Err(GenerateError::Config {
                file: path.to_path_buf(),
                message: "dataset.splits: every split is empty (a dataset of no scenes)".into(),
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
            id: None,
        });
    }
    Ok(out)
}

/// The keys (dotted) where two configs differ, `dataset.out` aside (where a dataset lives is not
/// what it holds).
fn config_differences(a: &GenerateConfig, b: &GenerateConfig) -> Vec<String> {
    fn walk(prefix: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let null = serde_json::Value::Null;
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), out);
                }
            }
            _ if a != b => out.push(format!("{prefix}: {a} there, {b} now")),
            _ => {}
        }
    }
    let value = |c: &GenerateConfig| {
        let mut v = serde_json::to_value(c).expect("a config serialises");
        if let Some(d) = v.get_mut("dataset").and_then(|d| d.as_object_mut()) {
            d.remove("out");
        }
        v
    };
    let mut out = Vec::new();
    walk("", &value(a), &value(b), &mut out);
    out
}

/// A dataset already at `manifest_path`'s directory must be the one `cfg` makes: existing scenes
/// are skipped, so they must come from the same config (an unreadable manifest beside scene
/// files is an error too). No manifest: a new dataset.
fn check_existing(manifest_path: &Path, cfg: &GenerateConfig) -> Result<(), GenerateError> {
    let dir = manifest_path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let text = match std::fs::read_to_string(manifest_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(DataError::io(manifest_path, e).into()),
    };
    let old: Manifest = serde_json::from_str(&text).map_err(|e| GenerateError::OtherConfig {
        dir: dir.clone(),
        differs: vec![format!("its manifest.json does not read as one: {e}")],
    })?;
    let differs = config_differences(&old.config, cfg);
    if differs.is_empty() {
        Ok(())
    } else {
        Err(GenerateError::OtherConfig { dir, differs })
    }
}

/// What one run of [`generate_shard`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GenerateReport {
    /// Scenes this run wrote.
    pub written: usize,
    /// Scenes of its shard that already existed.
    pub present: usize,
    /// Scenes of the whole dataset still missing after this run (other shards').
    pub missing: usize,
}

/// Generates the dataset of `cfg`; returns the number of scenes written (skipped ones excluded).
pub fn generate(cfg: &GenerateConfig, show_progress: bool) -> Result<usize, GenerateError> {
    Ok(generate_shard(cfg, Shard::WHOLE, show_progress)?.written)
}

/// Every scene of the dataset: (split, global index, file).
fn scene_files(cfg: &GenerateConfig) -> Vec<(String, usize, PathBuf)> {
    // Scene indices are global over the splits so that every scene of a dataset differs.
    let s = &cfg.dataset.splits;
    let mut jobs = Vec::new();
    let mut next = 0;
    for (split, count) in [("train", s.train), ("valid", s.valid), ("test", s.test)] {
        for _ in 0..count {
            let path = cfg.dataset.out.join(split).join(format!("sim_{next:04}_00.msgpack.zst"));
            jobs.push((split.to_string(), next, path));
            next += 1;
        }
    }
    jobs
}

fn manifest_of(cfg: &GenerateConfig) -> Manifest {
    let family = &cfg.family;
    Manifest {
        generator: format!("dmcf-data {}", env!("CARGO_PKG_VERSION")),
        dims: family.dims(),
        dt: family.frame_dt(),
        particle_radius: family.particle_radius(),
        gravity_mode: if family.varies_gravity() { "varied" } else { "fixed" }.into(),
        seed: cfg.dataset.seed,
        config: cfg.clone(),
    }
}

/// `manifest.json` once every scene of `cfg` exists (and `manifest.partial.json` removed);
/// returns the scenes still missing (0: the manifest is written).
pub fn finish_manifest(cfg: &GenerateConfig) -> Result<usize, GenerateError> {
    let out = &cfg.dataset.out;
    let missing = scene_files(cfg).iter().filter(|(_, _, p)| !p.exists()).count();
    if missing > 0 {
        return Ok(missing);
    }
    let text = serde_json::to_string_pretty(&manifest_of(cfg)).expect("manifest serialises");
    write_atomic(&out.join("manifest.json"), text.as_bytes())?;
    let partial = out.join(PARTIAL);
    match std::fs::remove_file(&partial) {
        // Another shard that finished at the same time removed it.
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(DataError::io(&partial, e).into()),
        _ => {}
    }
    Ok(0)
}

/// The manifest of a dataset still being generated.
const PARTIAL: &str = "manifest.partial.json";

/// Generates the scenes of `shard` of the dataset of `cfg` (skipping those that exist), then the
/// manifest if the dataset is complete.
pub fn generate_shard(
    cfg: &GenerateConfig,
    shard: Shard,
    show_progress: bool,
) -> Result<GenerateReport, GenerateError> {
    let out = &cfg.dataset.out;
    let family = &cfg.family;
    check_existing(&out.join("manifest.json"), cfg)?;
    check_existing(&out.join(PARTIAL), cfg)?;
    let all = scene_files(cfg);
    let mine: Vec<&(String, usize, PathBuf)> = all.iter().filter(|(_, i, _)| shard.owns(*i)).collect();
    let todo: Vec<&(String, usize, PathBuf)> = mine.iter().copied().filter(|(_, _, p)| !p.exists()).collect();
    if !todo.is_empty() && !out.join("manifest.json").exists() {
        let text = serde_json::to_string_pretty(&manifest_of(cfg)).expect("manifest serialises");
        write_atomic(&out.join(PARTIAL), text.as_bytes())?;
    }
    let bar = crate::progress::Progress::new(
        "generate",
        "scenes",
        todo.len() as u64,
        show_progress,
        "{spinner} generate [{bar:30}] {pos}/{len} scenes, {elapsed} elapsed, eta {eta}",
    );
    bar.set_position(0);
    todo.par_iter().try_for_each(|(_, i, path)| -> Result<(), GenerateError> {
        let scene_id = format!("sim_{i:04}");
        let frames = simulate_scene(family, cfg.dataset.seed, *i, cfg.dataset.frames, &scene_id)
            .map_err(|source| GenerateError::Solver { scene: scene_id.clone(), source })?;
        write_frames(path, &frames)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish();
    let missing = finish_manifest(cfg)?;
    Ok(GenerateReport { written: todo.len(), present: mine.len() - todo.len(), missing })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(dir: &Path, frames: usize) -> GenerateConfig {
        let path = dir.join("gen.toml");
        std::fs::write(
            &path,
            format!(
                "[dataset]\nout = 'ds'\nframes = {frames}\nsplits = {{ train = 1 }}\n\
                 [column1d]\nmin_particles = 2\nmax_particles = 3\n"
            ),
        )
        .unwrap();
        GenerateConfig::from_file(&path).unwrap()
    }

    /// A rerun of the same config skips what exists; another config over an existing dataset is
    /// an error naming what differs, and leaves the manifest as it was.
    #[test]
    fn regenerating_with_another_config_is_an_error_not_a_lying_manifest() {
        let d = tempfile::tempdir().unwrap();
        assert_eq!(generate(&config(d.path(), 4), false).unwrap(), 1);
        assert_eq!(generate(&config(d.path(), 4), false).unwrap(), 0, "the same config skips what exists");
        let manifest = std::fs::read_to_string(d.path().join("ds/manifest.json")).unwrap();
        let e = generate(&config(d.path(), 6), false).unwrap_err().to_string();
        let empty = d.path().join("empty.toml");
        std::fs::write(&empty, "[dataset]\nout = 'e'\nframes = 3\nsplits = { train = 0 }\n[column1d]\n").unwrap();
        let err = GenerateConfig::from_file(&empty).unwrap_err().to_string();
        assert!(err.contains("dataset.splits") && err.contains("empty.toml"), "{err}");
        assert!(e.contains("dataset.frames: 4 there, 6 now") && e.contains("another config"), "{e}");
        assert_eq!(std::fs::read_to_string(d.path().join("ds/manifest.json")).unwrap(), manifest, "unchanged");
        // Moved elsewhere, the same config is the same dataset.
        let mut moved = config(d.path(), 4);
        moved.dataset.out = d.path().join("elsewhere");
        std::fs::rename(d.path().join("ds"), &moved.dataset.out).unwrap();
        assert_eq!(generate(&moved, false).unwrap(), 0);
    }
}
