//! PNG pictures of frames: an orthographic x–y view (3D: projected along z; 1D: the column at
//! the centre), prediction in blue over the truth in grey, boundary in black.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

type P3 = [f32; 3];

/// Draws the layers (points, colour) into a `size`² image fitted to their joint x–y bbox.
pub fn scatter(path: &Path, layers: &[(&[P3], [u8; 3])], size: u32) -> Result<()> {
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for (pts, _) in layers {
        for p in pts.iter() {
            for a in 0..2 {
                if p[a].is_finite() {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
    }
    if !lo[0].is_finite() {
        lo = [0.0; 2];
        hi = [1.0; 2];
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6) * 1.05;
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    let s = size as f32;
    for (pts, colour) in layers {
        for p in pts.iter() {
            let px = ((p[0] - centre[0]) / span + 0.5) * s;
            let py = (0.5 - (p[1] - centre[1]) / span) * s;
            if !(px.is_finite() && py.is_finite()) {
                continue;
            }
            for dx in -1i32..=1 {
                for dy in -1i32..=1 {
                    let (x, y) = (px as i32 + dx, py as i32 + dy);
                    if x >= 0 && y >= 0 && (x as u32) < size && (y as u32) < size {
                        img.put_pixel(x as u32, y as u32, Rgb(*colour));
                    }
                }
            }
        }
    }
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

pub const PRED: [u8; 3] = [30, 90, 220];
pub const TRUTH: [u8; 3] = [170, 170, 170];
pub const WALL: [u8; 3] = [0, 0, 0];
