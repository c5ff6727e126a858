//! Summaries of dataset files and directories (`dmcf inspect`).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::DataError;
use crate::format::{decode_file_bytes, frame_keys, Frame};

/// What one `*.msgpack.zst` file holds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FileSummary {
    pub file: PathBuf,
    pub frames: usize,
    /// Scene ids in the file (usually one).
    pub scenes: Vec<String>,
    /// Fluid particles per frame: minimum and maximum over frames.
    pub fluid_particles: [usize; 2],
    /// Boundary particles (from the frame that stores them; 0 if none).
    pub boundary_particles: usize,
    /// Keys present in at least one frame, in first-seen order.
    pub fields: Vec<String>,
    /// Time step recorded for the file: the `dt` of the dataset's `manifest.json`
    /// (`<dataset>/<split>/<file>`), seconds.
    pub dt_manifest: Option<f64>,
    /// Time step estimated from the frames, seconds (see [`estimate_dt`]); `None` where the
    /// frames do not determine it.
    pub dt_estimate: Option<f64>,
    /// Gravity stored with the first frame, m/s².
    pub gravity: Option<[f32; 3]>,
    /// Bounding box of fluid (all frames) and boundary particles: `[min, max]`, metres.
    pub bbox: Option<[[f32; 3]; 2]>,
}

/// The time step of `frames` estimated from their motion, seconds: per pair of consecutive
/// frames (same particle count, moving), the least-squares `dt` of `x_{t+1} − x_t = dt · v_{t+1}`
/// (exact for data written by the DLF/DMCF integrators); their median, when it is positive and
/// at least half of the pairs agree with it within 10 %. `None` otherwise: fewer than two
/// frames, no motion, or velocities that do not explain the displacements (a solver's
/// sub-stepped contacts at rest), where any single figure would be noise.
pub fn estimate_dt(frames: &[Frame]) -> Option<f64> {
    let mut per_pair: Vec<f64> = frames
        .windows(2)
        .filter(|w| w[0].len() == w[1].len())
        .filter_map(|w| {
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for ((a, b), v) in w[0].pos.iter().zip(&w[1].pos).zip(&w[1].vel) {
                for c in 0..3 {
                    num += (b[c] as f64 - a[c] as f64) * v[c] as f64;
                    den += v[c] as f64 * v[c] as f64;
                }
            }
            (den > 0.0).then(|| num / den).filter(|r| r.is_finite())
        })
        .collect();
    if per_pair.is_empty() {
        return None;
    }
    per_pair.sort_by(f64::total_cmp);
    let median = per_pair[per_pair.len() / 2];
    let agree = per_pair.iter().filter(|&&r| (r - median).abs() <= 0.1 * median.abs()).count();
    (median > 0.0 && 2 * agree >= per_pair.len()).then_some(median)
}

/// The `dt` recorded in the `manifest.json` of the dataset `file` belongs to (two directories
/// up: `<dataset>/<split>/<file>`), seconds; `None` without a readable, positive one.
pub fn manifest_dt(file: &Path) -> Option<f64> {
    let manifest = file.parent()?.parent()?.join("manifest.json");
    let text = std::fs::read_to_string(manifest).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("dt")?.as_f64().filter(|dt| dt.is_finite() && *dt > 0.0)
}

/// The time step of `file`: its manifest's, else the estimate from its frames.
pub fn file_dt(file: &Path, frames: &[Frame]) -> Option<f64> {
    manifest_dt(file).or_else(|| estimate_dt(frames))
}

/// Summarises one file.
pub fn summarize_file(path: &Path) -> Result<FileSummary, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let frames = decode_file_bytes(&bytes, path)?;
    let mut fields: Vec<String> = Vec::new();
    for keys in frame_keys(&bytes, path)? {
        for k in keys {
            if !fields.contains(&k) {
                fields.push(k);
            }
        }
    }
    let mut scenes: Vec<String> = Vec::new();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut grow = |p: &[f32; 3]| {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    };
    let mut boundary_particles = 0;
    for f in &frames {
        if !scenes.contains(&f.scene_id) {
            scenes.push(f.scene_id.clone());
        }
        f.pos.iter().for_each(&mut grow);
        if let Some(b) = &f.boundary {
            boundary_particles = boundary_particles.max(b.pos.len());
            b.pos.iter().for_each(&mut grow);
        }
    }
    let counts = frames.iter().map(Frame::len);
    Ok(FileSummary {
        file: path.to_path_buf(),
        frames: frames.len(),
        scenes,
        fluid_particles: [counts.clone().min().unwrap_or(0), counts.max().unwrap_or(0)],
        boundary_particles,
        fields,
        dt_manifest: manifest_dt(path),
        dt_estimate: estimate_dt(&frames),
        gravity: frames.first().and_then(|f| f.grav),
        bbox: (lo[0] <= hi[0]).then_some([lo, hi]),
    })
}

/// Every `*.msgpack.zst` file below `dir`, sorted.
pub fn dataset_files(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| DataError::io(&d, e))? {
            let path = entry.map_err(|e| DataError::io(&d, e))?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.to_string_lossy().ends_with(".msgpack.zst") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(pos: Vec<[f32; 3]>, vel: Vec<[f32; 3]>) -> Frame {
        let n = pos.len();
        Frame { pos, vel, m: vec![1.0; n], ..Default::default() }
    }

    /// Frames written by the DMCF integrator (`v' = v + dt g`, `x' = x + dt v'`) give their
    /// `dt`; frames at rest, or whose velocities do not explain the displacements, give none.
    #[test]
    fn the_time_step_is_estimated_only_where_the_frames_determine_it() {
        let dt = 0.0025f32;
        let (mut x, mut v) = (vec![[0.0f32, 1.0, 0.0], [0.3, 0.5, 0.0]], vec![[0.2f32, 0.0, 0.0], [-0.1, 0.4, 0.0]]);
        let mut frames = vec![frame(x.clone(), v.clone())];
        for _ in 0..20 {
            for (p, u) in x.iter_mut().zip(v.iter_mut()) {
                u[1] -= dt * 9.81;
                for c in 0..3 {
                    p[c] += dt * u[c];
                }
            }
            frames.push(frame(x.clone(), v.clone()));
        }
        let est = estimate_dt(&frames).unwrap();
        assert!((est - dt as f64).abs() < 1e-6, "{est}");
        let rest = vec![frame(vec![[0.0; 3]], vec![[0.0; 3]]); 5];
        assert_eq!(estimate_dt(&rest), None, "no motion");
        // Jitter at rest: displacements and velocities drawn independently (an LCG).
        let mut state = 12345u64;
        let mut draw = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) as f32 / (1u64 << 31) as f32) - 0.5
        };
        let mut jitter = Vec::new();
        for _ in 0..40 {
            let pos: Vec<[f32; 3]> = (0..8).map(|i| [i as f32 * 0.01, 1e-6 * draw(), 0.0]).collect();
            let vel: Vec<[f32; 3]> = (0..8).map(|_| [0.0, 1e-3 * draw(), 0.0]).collect();
            jitter.push(frame(pos, vel));
        }
        assert_eq!(estimate_dt(&jitter), None, "velocities that do not explain the motion");
        assert_eq!(estimate_dt(&frames[..1]), None, "one frame");
    }

    #[test]
    fn the_manifest_time_step_is_read_two_directories_up() {
        let d = tempfile::tempdir().unwrap();
        let file = d.path().join("test/sim_0000_00.msgpack.zst");
        assert_eq!(manifest_dt(&file), None);
        std::fs::write(d.path().join("manifest.json"), r#"{"dt": 0.0025, "dims": 1}"#).unwrap();
        assert_eq!(manifest_dt(&file), Some(0.0025));
        std::fs::write(d.path().join("manifest.json"), r#"{"dt": -1}"#).unwrap();
        assert_eq!(manifest_dt(&file), None, "a non-positive dt is not a time step");
    }
}
