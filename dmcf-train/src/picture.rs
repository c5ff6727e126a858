//! PNG pictures of frames: an orthographic x–y view (3D: projected along z; 1D: the column at
//! the centre), prediction in blue over the truth in grey, boundary in black.
//!
//! A picture is framed on the *scene* (boundary and initial fluid), not on wherever the points
//! went: a rollout that loses a few particles metres away would otherwise shrink the whole box
//! to a dot. Points outside the frame are drawn on its edge in red, where they left it.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

type P3 = [f32; 3];

/// The x–y square a picture shows: `centre` ± `span`/2, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    centre: [f32; 2],
    span: f32,
}

impl Frame {
    /// The square around the finite points of `sets` with a 5 % margin; `None` when there are none.
    fn around(sets: &[&[P3]]) -> Option<Frame> {
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for p in sets.iter().flat_map(|s| s.iter()) {
            if p[0].is_finite() && p[1].is_finite() {
                for a in 0..2 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        lo[0].is_finite().then(|| Frame {
            centre: [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
            span: (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6) * 1.05,
        })
    }

    /// Pixel of `p` in a `size`² image (y up), and whether `p` lies outside the frame (then the
    /// pixel is clamped onto the edge); `None` for a non-finite point.
    fn pixel(&self, p: &P3, size: u32) -> Option<((i32, i32), bool)> {
        let s = size as f32;
        let px = ((p[0] - self.centre[0]) / self.span + 0.5) * s;
        let py = (0.5 - (p[1] - self.centre[1]) / self.span) * s;
        if !(px.is_finite() && py.is_finite()) {
            return None;
        }
        let edge = (s - 1.0).max(0.0);
        let outside = !(0.0..=edge).contains(&px) || !(0.0..=edge).contains(&py);
        Some(((px.clamp(0.0, edge) as i32, py.clamp(0.0, edge) as i32), outside))
    }
}

/// Draws the layers (points, colour) into a `size`² image framed on the x–y bbox of `frame_on`
/// (all layers when that has no finite point); points outside the frame are drawn on its edge in
/// [`OUTSIDE`]. Written to a temp file and renamed.
pub fn scatter_framed(path: &Path, frame_on: &[&[P3]], layers: &[(&[P3], [u8; 3])], size: u32) -> Result<()> {
    let all: Vec<&[P3]> = layers.iter().map(|(p, _)| *p).collect();
    let frame =
        Frame::around(frame_on).or_else(|| Frame::around(&all)).unwrap_or(Frame { centre: [0.5, 0.5], span: 1.0 });
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    for (pts, colour) in layers {
        for p in pts.iter() {
            let Some(((px, py), outside)) = frame.pixel(p, size) else { continue };
            // Escapees get a larger mark: a few of them must be visible beside a full box.
            let (colour, r) = if outside { (OUTSIDE, 2i32) } else { (*colour, 1) };
            for dx in -r..=r {
                for dy in -r..=r {
                    let (x, y) = (px + dx, py + dy);
                    if x >= 0 && y >= 0 && (x as u32) < size && (y as u32) < size {
                        img.put_pixel(x as u32, y as u32, Rgb(colour));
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
/// Points outside the picture's frame (escaped particles), drawn on its edge.
pub const OUTSIDE: [u8; 3] = [220, 30, 30];

#[cfg(test)]
mod tests {
    use super::*;

    fn count(img: &RgbImage, colour: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == colour).count()
    }

    /// Columns from the leftmost to the rightmost pixel of `colour`.
    fn width(img: &RgbImage, colour: [u8; 3]) -> u32 {
        let cols: Vec<u32> =
            (0..img.width()).filter(|&x| (0..img.height()).any(|y| img.get_pixel(x, y).0 == colour)).collect();
        cols.last().map_or(0, |l| l - cols[0] + 1)
    }

    #[test]
    fn an_escaped_point_is_red_on_the_edge_and_leaves_the_scene_its_size() {
        let dir = std::env::temp_dir().join(format!("dmcf-picture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let walls: Vec<P3> = (0..=10).flat_map(|i| [[i as f32 * 0.1, 0.0, 0.0], [0.0, i as f32 * 0.1, 0.0]]).collect();
        let fluid = vec![[0.5, 0.5, 0.0], [100.0, -50.0, 0.0]];
        let path = dir.join("framed.png");
        scatter_framed(&path, &[&walls], &[(&walls, WALL), (&fluid, PRED)], 64).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        // The inside point keeps its colour at the centre; the one 100 m away sits on the
        // right/bottom corner in red; the walls still span the picture (1 m in a 1.05 m frame).
        assert_eq!(img.get_pixel(32, 32).0, PRED);
        assert_eq!(img.get_pixel(63, 63).0, OUTSIDE);
        assert!(count(&img, OUTSIDE) >= 4, "the escaped point is drawn");
        let w = width(&img, WALL);
        assert!(w >= 58, "walls span {w} of 64 columns");
        // Fitted to every point instead, the same walls shrink to a few pixels and nothing is red.
        let fitted = dir.join("fitted.png");
        scatter_framed(&fitted, &[&walls, &fluid], &[(&walls, WALL), (&fluid, PRED)], 64).unwrap();
        let img = image::open(&fitted).unwrap().to_rgb8();
        let w = width(&img, WALL);
        assert!(w <= 4, "walls span {w} columns when fitted to the escapee");
        assert_eq!(count(&img, OUTSIDE), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_frame_without_finite_points_falls_back_to_the_layers() {
        let nan = vec![[f32::NAN, 0.0, 0.0]];
        let pts = vec![[2.0, 3.0, 0.0], [4.0, 5.0, 0.0]];
        assert_eq!(Frame::around(&[&nan]), None);
        let f = Frame::around(&[&nan, &pts]).unwrap();
        assert_eq!(f.centre, [3.0, 4.0]);
        assert!((f.span - 2.1).abs() < 1e-6);
        assert!(f.pixel(&[f32::NAN, 0.0, 0.0], 64).is_none());
        assert_eq!(f.pixel(&[3.0, 4.0, 0.0], 64), Some(((32, 32), false)));
    }
}
