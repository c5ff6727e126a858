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
    /// Time step estimated from the frames, seconds: the least-squares `dt` of
    /// `x_{t+1} − x_t = dt · v_{t+1}` (exact for data written by the DLF/DMCF integrators).
    pub dt_estimate: Option<f64>,
    /// Gravity stored with the first frame, m/s².
    pub gravity: Option<[f32; 3]>,
    /// Bounding box of fluid (all frames) and boundary particles: `[min, max]`, metres.
    pub bbox: Option<[[f32; 3]; 2]>,
}

/// Least-squares `dt` from consecutive frames with the same particle count.
pub fn estimate_dt(frames: &[Frame]) -> Option<f64> {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for w in frames.windows(2) {
        if w[0].len() != w[1].len() {
            continue;
        }
        for ((a, b), v) in w[0].pos.iter().zip(&w[1].pos).zip(&w[1].vel) {
            for c in 0..3 {
                num += (b[c] as f64 - a[c] as f64) * v[c] as f64;
                den += v[c] as f64 * v[c] as f64;
            }
        }
    }
    (den > 0.0).then(|| num / den)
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
