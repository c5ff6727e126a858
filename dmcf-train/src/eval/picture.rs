//! PNG pictures of frames: an orthographic x–y view (3D: projected along z; 1D: the column at
//! the centre), prediction in blue over the truth in grey, boundary in black; and for 1D scenes,
//! where a frame is a line of dots, a space–time picture of the whole rollout
//! ([`trajectories`]: time to the right, the column's axis up).
//!
//! A picture is framed on the *scene* (boundary and initial fluid), not on wherever the points
//! went: a rollout that loses a few particles metres away would otherwise shrink the whole box
//! to a dot. Points outside the frame are drawn on its edge in red, where they left it.

use dmcf_core::Point;
use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

/// The x–y square a picture shows: `centre` ± `span`/2, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    centre: [f32; 2],
    span: f32,
}

impl Frame {
    /// The square around the finite points of `sets` with a 5 % margin; `None` when there are none.
    fn around(sets: &[&[Point]]) -> Option<Frame> {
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
    fn pixel(&self, p: &Point, size: u32) -> Option<((i32, i32), bool)> {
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
pub fn scatter_framed(path: &Path, frame_on: &[&[Point]], layers: &[(&[Point], [u8; 3])], size: u32) -> Result<()> {
    let (img, _, _) = render(frame_on, layers, size);
    save(&img, path)
}

/// The raw picture of [`scatter_framed`], its frame, and whether a point was outside it.
fn render(frame_on: &[&[Point]], layers: &[(&[Point], [u8; 3])], size: u32) -> (RgbImage, Frame, bool) {
    let all: Vec<&[Point]> = layers.iter().map(|(p, _)| *p).collect();
    let frame =
        Frame::around(frame_on).or_else(|| Frame::around(&all)).unwrap_or(Frame { centre: [0.5, 0.5], span: 1.0 });
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    let mut any_outside = false;
    for (pts, colour) in layers {
        for p in pts.iter() {
            let Some(((px, py), outside)) = frame.pixel(p, size) else { continue };
            any_outside |= outside;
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
    (img, frame, any_outside)
}

fn save(img: &RgbImage, path: &Path) -> Result<()> {
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Margins of an annotated picture around its `size`² data area, pixels: left (y axis), top
/// (title), right (legend), bottom (x axis).
const MARGIN: [u32; 4] = [84, 40, 190, 56];

/// [`scatter_framed`] with what a reader needs around it: x and y axes in metres with ticks, the
/// `title` (what, which frame, which time) above, and a legend naming each layer (`label`) and,
/// when a point left the frame, the red edge marks. Needs a TrueType font (see `plot`): without
/// one the bare picture is written.
pub fn picture(
    path: &Path,
    frame_on: &[&[Point]],
    layers: &[(&[Point], [u8; 3], &str)],
    size: u32,
    title: &str,
) -> Result<()> {
    let bare: Vec<(&[Point], [u8; 3])> = layers.iter().map(|(p, c, _)| (*p, *c)).collect();
    let (data, frame, outside) = render(frame_on, &bare, size);
    if !crate::eval::plot::font() {
        return save(&data, path);
    }
    let [left, top, right, bottom] = MARGIN;
    let (w, h) = (size + left + right, size + top + bottom);
    let mut canvas = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    image::imageops::replace(&mut canvas, &data, left as i64, top as i64);
    let mut legend: Vec<([u8; 3], String)> = layers.iter().map(|(_, c, l)| (*c, l.to_string())).collect();
    if outside {
        legend.push((OUTSIDE, "escaped (on the edge)".into()));
    }
    let mut buf = canvas.into_raw();
    annotate(&mut buf, (w, h), size, frame, title, &legend)
        .map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    let img = RgbImage::from_raw(w, h, buf).context("picture buffer")?;
    save(&img, path)
}

/// A tick step of at least a sixth of `span`: 1, 2 or 5 × 10^k.
fn tick_step(span: f32) -> f32 {
    let raw = (span / 6.0).max(f32::MIN_POSITIVE);
    let decade = 10f32.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * decade).find(|s| *s >= raw * 0.999).unwrap_or(10.0 * decade)
}

fn annotate(
    buf: &mut [u8],
    (w, h): (u32, u32),
    size: u32,
    frame: Frame,
    title: &str,
    legend: &[([u8; 3], String)],
) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
    let [left, top, _, _] = MARGIN.map(|m| m as i32);
    let s = size as i32;
    let black = RGBColor(0, 0, 0);
    let font = ("sans-serif", 14).into_font().color(&black);
    root.draw(&Rectangle::new([(left - 1, top - 1), (left + s, top + s)], black.stroke_width(1)))?;
    root.draw(&Text::new(title.to_string(), (left, 12), ("sans-serif", 17).into_font().color(&black)))?;
    // Ticks every `step` metres along both axes (the frame is square: the same scale on both).
    let step = tick_step(frame.span);
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let (lo, hi) = (|c: f32| c - frame.span / 2.0, |c: f32| c + frame.span / 2.0);
    let to_px = |v: f32, c: f32| ((v - lo(c)) / frame.span * size as f32) as i32;
    let first = |c: f32| (lo(c) / step).ceil() as i64;
    for k in first(frame.centre[0])..=(hi(frame.centre[0]) / step).floor() as i64 {
        let v = k as f32 * step;
        let x = left + to_px(v, frame.centre[0]);
        root.draw(&PathElement::new(vec![(x, top + s), (x, top + s + 6)], black))?;
        root.draw(&Text::new(format!("{v:.decimals$}"), (x - 14, top + s + 9), font.clone()))?;
    }
    for k in first(frame.centre[1])..=(hi(frame.centre[1]) / step).floor() as i64 {
        let v = k as f32 * step;
        let y = top + s - to_px(v, frame.centre[1]);
        root.draw(&PathElement::new(vec![(left - 6, y), (left, y)], black))?;
        root.draw(&Text::new(format!("{v:.decimals$}"), (left - 62, y - 7), font.clone()))?;
    }
    root.draw(&Text::new("x (m)", (left + s / 2 - 16, top + s + 30), font.clone()))?;
    root.draw(&Text::new("y (m)", (8, top - 24), font.clone()))?;
    // The legend, right of the picture.
    let lx = left + s + 16;
    for (i, (colour, label)) in legend.iter().enumerate() {
        let y = top + 8 + 22 * i as i32;
        let c = RGBColor(colour[0], colour[1], colour[2]);
        root.draw(&Rectangle::new([(lx, y), (lx + 12, y + 12)], c.filled()))?;
        root.draw(&Text::new(label.clone(), (lx + 18, y - 1), font.clone()))?;
    }
    root.present()?;
    Ok(())
}

/// A space–time picture of a 1D rollout in a `size`² image: frame k of `frames` (`[N]` positions
/// along the scene's axis, metres) is the pixel column `k · size / frames.len()`, height is up.
/// Framed on `frame_on` (the walls and the initial fluid, with a 5 % margin) like
/// [`scatter_framed`]; a position outside it is drawn on the top or bottom edge in [`OUTSIDE`].
/// `walls` (positions along the same axis) are black rows across the whole picture. A column
/// that holds still is a set of horizontal lines; one that jitters or loses particles shows where
/// and from which frame. Written to a temp file and renamed.
pub fn trajectories(path: &Path, frame_on: &[f32], walls: &[f32], frames: &[Vec<f32>], size: u32) -> Result<()> {
    let finite = || frame_on.iter().copied().filter(|y| y.is_finite());
    let (lo, hi) = finite().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), y| (l.min(y), h.max(y)));
    let (centre, span) = if lo.is_finite() { ((lo + hi) / 2.0, (hi - lo).max(1e-6) * 1.05) } else { (0.5, 1.0) };
    let s = size as f32;
    let edge = (size.max(1) - 1) as i32;
    // Pixel row of height `y`, and whether it lies outside the frame (then clamped onto the edge).
    let row = |y: f32| -> Option<(i32, bool)> {
        let py = (0.5 - (y - centre) / span) * s;
        py.is_finite().then(|| (py.clamp(0.0, edge as f32) as i32, !(0.0..=edge as f32).contains(&py)))
    };
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    for &w in walls {
        if let Some((py, _)) = row(w) {
            for x in 0..size {
                img.put_pixel(x, py as u32, Rgb(WALL));
            }
        }
    }
    let n = frames.len().max(1);
    for (k, frame) in frames.iter().enumerate() {
        let px = ((k as f32 + 0.5) / n as f32 * s) as i32;
        for &y in frame {
            let Some((py, outside)) = row(y) else { continue };
            let (colour, r) = if outside { (OUTSIDE, 1i32) } else { (PRED, 0) };
            for dx in -r..=r {
                for dy in -r..=r {
                    let (x, y) = (px + dx, py + dy);
                    if (0..=edge).contains(&x) && (0..=edge).contains(&y) {
                        img.put_pixel(x as u32, y as u32, Rgb(colour));
                    }
                }
            }
        }
    }
    save(&img, path)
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
        let walls: Vec<Point> =
            (0..=10).flat_map(|i| [[i as f32 * 0.1, 0.0, 0.0], [0.0, i as f32 * 0.1, 0.0]]).collect();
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

    /// A still particle is a horizontal line, a particle that falls through the floor leaves the
    /// picture in red at the bottom edge from the frame it left, and the walls are full rows.
    #[test]
    fn trajectories_show_time_to_the_right_and_escapes_in_red() {
        let dir = std::env::temp_dir().join(format!("dmcf-trajectories-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (walls, start) = (vec![-0.1f32], vec![0.5f32, 1.0]);
        // 64 frames: particle 0 holds still at 0.5; particle 1 falls 2 cm per frame from 1.0,
        // leaving the frame (bottom -0.1 - 5 % margin) after about 57 frames.
        let frames: Vec<Vec<f32>> = (0..64).map(|k| vec![0.5, 1.0 - 0.02 * k as f32]).collect();
        let path = dir.join("t.png");
        let mut frame_on = walls.clone();
        frame_on.extend(&start);
        trajectories(&path, &frame_on, &walls, &frames, 64).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let row_of = |y: f32| ((0.5 - (y - 0.45) / (1.1 * 1.05)) * 64.0) as u32;
        let still = row_of(0.5);
        assert!((0..64).all(|x| img.get_pixel(x, still).0 == PRED), "the still particle spans row {still}");
        let wall = row_of(-0.1);
        assert!((0..64).all(|x| [WALL, PRED, OUTSIDE].contains(&img.get_pixel(x, wall).0)));
        // Red only on the bottom rows and only on the right, after the particle left.
        let red: Vec<(u32, u32)> = img.enumerate_pixels().filter(|p| p.2 .0 == OUTSIDE).map(|p| (p.0, p.1)).collect();
        assert!(!red.is_empty());
        assert!(red.iter().all(|&(x, y)| y >= 62 && x >= 55), "{red:?}");
        // The falling particle starts at the top left.
        assert_eq!(img.get_pixel(0, row_of(1.0)).0, PRED);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// An annotated picture has the data area of the bare one inside axes, a title, and a
    /// legend swatch of every layer's colour (and of the edge marks when a point escaped).
    #[test]
    fn pictures_have_axes_a_title_and_a_legend() {
        if !crate::eval::plot::font() {
            eprintln!("no TrueType font: the bare picture is written (tested above)");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let dir = std::env::var("DMCF_KEEP_PICTURE").map(std::path::PathBuf::from).unwrap_or(dir.path().to_path_buf());
        let walls: Vec<Point> =
            (0..=10).flat_map(|i| [[i as f32 * 0.1, 0.0, 0.0], [0.0, i as f32 * 0.1, 0.0]]).collect();
        let truth = vec![[0.3, 0.3, 0.0]];
        let fluid = vec![[0.5, 0.5, 0.0], [100.0, -50.0, 0.0]];
        let path = dir.join("p.png");
        let layers =
            [(&walls[..], WALL, "walls"), (&truth[..], TRUTH, "ground truth"), (&fluid[..], PRED, "prediction")];
        picture(&path, &[&walls], &layers, 256, "scene: frame 10, t = 0.025 s").unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let [left, top, right, bottom] = MARGIN;
        assert_eq!((img.width(), img.height()), (256 + left + right, 256 + top + bottom));
        // The data area is the bare picture's.
        assert_eq!(img.get_pixel(left + 128, top + 128).0, PRED);
        // A tick below the x axis and text in the title row and the margins.
        let dark = |x0: u32, x1: u32, y0: u32, y1: u32| {
            let inked = |x: u32, y: u32| img.get_pixel(x, y).0.iter().all(|&c| c < 128);
            (x0..x1).flat_map(|x| (y0..y1).map(move |y| (x, y))).filter(|&(x, y)| inked(x, y)).count()
        };
        assert!(dark(left, left + 256, top + 256 + 1, top + 256 + 7) > 0, "ticks under the x axis");
        assert!(dark(0, img.width(), 0, top - 4) > 20, "a title");
        assert!(dark(0, left - 8, top, top + 256) > 20, "y tick labels");
        // Legend swatches: a 12 px square of each colour right of the picture, red included.
        let legend_x = left + 256 + 16 + 6;
        for (i, colour) in [WALL, TRUTH, PRED, OUTSIDE].into_iter().enumerate() {
            let y = top + 8 + 22 * i as u32 + 6;
            assert_eq!(img.get_pixel(legend_x, y).0, colour, "legend entry {i}");
        }
        for (span, step) in [(1.05, 0.2), (0.3, 0.05), (12.0, 2.0)] {
            assert!((tick_step(span) - step).abs() < 1e-6 * step, "{span}: {}", tick_step(span));
        }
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
