//! Learning curves of training runs: each run's validation mean distance and its training
//! loss (a moving mean) against the step, read from the `train.jsonl` that `dmcf train` writes,
//! drawn in two panels with log-scaled values (`dmcf curves`).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use plotters::prelude::*;
use serde::Deserialize;

use super::plot::font;

/// One run's curves.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The run's name in the legend (its directory's name).
    pub name: String,
    /// `(step, validation mean distance in metres)`, in the log's order.
    pub validation: Vec<(u64, f64)>,
    /// `(step, training loss)`, in the log's order.
    pub loss: Vec<(u64, f64)>,
}

/// The fields of a `train.jsonl` record the curves read (others are ignored).
#[derive(Deserialize)]
struct Record {
    step: u64,
    loss: Option<f64>,
    valid_mean_distance: Option<f64>,
}

/// The log of a run: `run/train.jsonl` for a directory, else `run` itself.
pub fn log_path(run: &Path) -> PathBuf {
    if run.is_dir() {
        run.join("train.jsonl")
    } else {
        run.to_path_buf()
    }
}

/// A run's name: its directory's name (a log's parent directory).
fn run_name(run: &Path) -> String {
    let dir = if run.is_dir() { run } else { run.parent().unwrap_or(run) };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Reads a run's curves from its log (see [`log_path`]). Errors name the file and the line of
/// a record that is not one of `dmcf train`'s; a log without records is an error. A record whose
/// loss or validation is not finite keeps its step out of that curve (a diverged step is
/// visible as a gap, not as a value off the axis).
pub fn read_curve(run: &Path) -> Result<Curve> {
    let path = log_path(run);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let (mut validation, mut loss) = (Vec::new(), Vec::new());
    let mut records = 0;
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r: Record = serde_json::from_str(line)
            .with_context(|| format!("{} line {}: not a training record", path.display(), n + 1))?;
        records += 1;
        if let Some(l) = r.loss.filter(|l| l.is_finite()) {
            loss.push((r.step, l));
        }
        if let Some(v) = r.valid_mean_distance.filter(|v| v.is_finite()) {
            validation.push((r.step, v));
        }
    }
    if records == 0 {
        bail!("{}: no training records", path.display());
    }
    Ok(Curve { name: run_name(run), validation, loss })
}

/// The mean of each run of `window` consecutive points (the last run may be shorter), at the
/// run's last step: a loss that varies from step to step with the scenes drawn, made readable.
/// `window` 0 or 1 keeps every point.
pub fn moving_mean(points: &[(u64, f64)], window: usize) -> Vec<(u64, f64)> {
    if window <= 1 {
        return points.to_vec();
    }
    points.chunks(window).map(|c| (c[c.len() - 1].0, c.iter().map(|p| p.1).sum::<f64>() / c.len() as f64)).collect()
}

/// Draws the curves into a `width × height` PNG at `path` (written to a temp file and renamed):
/// validation mean distance above, the training loss's moving mean over `loss_window` steps
/// below, one colour per run. Values ≤ 0 are left out (the axes are logarithmic). An error when
/// no curve has a point to draw.
pub fn plot_curves(path: &Path, curves: &[Curve], loss_window: usize, (width, height): (u32, u32)) -> Result<()> {
    let losses: Vec<Vec<(u64, f64)>> = curves.iter().map(|c| positive(&moving_mean(&c.loss, loss_window))).collect();
    let vals: Vec<Vec<(u64, f64)>> = curves.iter().map(|c| positive(&c.validation)).collect();
    if losses.iter().chain(&vals).all(|v| v.is_empty()) {
        bail!("nothing to plot: no run has a positive, finite loss or validation");
    }
    if width < 200 || height < 200 {
        bail!("the plot needs at least 200 × 200 pixels, got {width} × {height}");
    }
    let mut buf = vec![255u8; (width * height * 3) as usize];
    let names: Vec<&str> = curves.iter().map(|c| c.name.as_str()).collect();
    draw(&mut buf, (width, height), &names, &vals, &losses, loss_window, font())
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    let img = image::RgbImage::from_raw(width, height, buf).context("plot buffer")?;
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn positive(points: &[(u64, f64)]) -> Vec<(u64, f64)> {
    points.iter().copied().filter(|p| p.1 > 0.0 && p.1.is_finite()).collect()
}

/// Whole decades around the values, so that a log axis always has labelled ticks.
fn decades(series: &[Vec<(u64, f64)>]) -> std::ops::Range<f64> {
    let v = series.iter().flatten().map(|p| p.1);
    let lo = v.clone().fold(f64::INFINITY, f64::min);
    let hi = v.fold(0.0, f64::max);
    if !lo.is_finite() {
        return 0.1..1.0;
    }
    let (a, b) = (lo.log10().floor(), hi.log10().ceil());
    10f64.powf(a)..10f64.powf(b.max(a + 1.0))
}

fn draw(
    buf: &mut [u8],
    size: (u32, u32),
    names: &[&str],
    vals: &[Vec<(u64, f64)>],
    losses: &[Vec<(u64, f64)>],
    loss_window: usize,
    labels: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let last_step = vals.iter().chain(losses).flatten().map(|p| p.0).max().unwrap_or(1).max(1);
    let panels = root.split_evenly((2, 1));
    let loss_desc = if loss_window > 1 {
        format!("training loss (mean of {loss_window} steps)")
    } else {
        "training loss".to_string()
    };
    for (panel, (series, desc)) in
        panels.iter().zip([(vals, "validation mean distance (m)".to_string()), (losses, loss_desc)])
    {
        let mut builder = ChartBuilder::on(panel);
        builder.margin(16).x_label_area_size(if labels { 40 } else { 8 }).y_label_area_size(if labels {
            72
        } else {
            8
        });
        let mut chart = builder.build_cartesian_2d(0u64..last_step, decades(series).log_scale())?;
        if labels {
            chart
                .configure_mesh()
                .x_desc("step")
                .y_desc(desc.as_str())
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .label_style(("sans-serif", 13))
                .draw()?;
        } else {
            chart.configure_mesh().x_labels(0).y_labels(0).draw()?;
        }
        for (k, s) in series.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            let drawn = chart.draw_series(LineSeries::new(s.iter().map(|&(x, y)| (x, y)), colour.stroke_width(2)))?;
            if labels {
                drawn.label(names[k]).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            }
            chart.draw_series(s.iter().map(|&p| Circle::new(p, 2, colour.filled())))?;
        }
        if labels {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(dir: &Path, lines: &[&str]) -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        let p = dir.join("train.jsonl");
        std::fs::write(&p, lines.join("\n")).unwrap();
        p
    }

    /// A run's records become its two curves; a non-finite loss is left out, not drawn.
    #[test]
    fn reads_losses_and_validations() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("ascc-seed0");
        log(
            &run,
            &[
                r#"{"loss":2.0,"lr":0.001,"seconds":0.1,"step":1,"warmup":0,"window":3}"#,
                r#"{"loss":null,"step":2}"#,
                r#"{"loss":1.0,"step":3,"valid_mean_distance":0.05}"#,
                "",
            ],
        );
        let c = read_curve(&run).unwrap();
        assert_eq!(c.name, "ascc-seed0");
        assert_eq!(c.loss, vec![(1, 2.0), (3, 1.0)]);
        assert_eq!(c.validation, vec![(3, 0.05)]);
        // The log itself names the same run.
        assert_eq!(read_curve(&run.join("train.jsonl")).unwrap(), c);
    }

    /// A missing log, an empty one and a line that is not a record are errors naming the file
    /// (and the line).
    #[test]
    fn bad_logs_are_errors_that_name_them() {
        let d = tempfile::tempdir().unwrap();
        let e = read_curve(&d.path().join("none")).unwrap_err();
        assert!(format!("{e:#}").contains("none"), "{e:#}");
        let empty = d.path().join("empty");
        log(&empty, &[""]);
        assert!(format!("{:#}", read_curve(&empty).unwrap_err()).contains("no training records"));
        let bad = d.path().join("bad");
        log(&bad, &[r#"{"loss":1.0,"step":1}"#, "not json"]);
        let e = format!("{:#}", read_curve(&bad).unwrap_err());
        assert!(e.contains("line 2") && e.contains("train.jsonl"), "{e}");
    }

    /// The moving mean averages whole windows and ends each at its last step.
    #[test]
    fn moving_mean_of_windows() {
        let p: Vec<(u64, f64)> = (1..=5).map(|s| (s, s as f64)).collect();
        assert_eq!(moving_mean(&p, 2), vec![(2, 1.5), (4, 3.5), (5, 5.0)]);
        assert_eq!(moving_mean(&p, 1), p);
        assert_eq!(moving_mean(&p, 0), p);
        assert!(moving_mean(&[], 3).is_empty());
    }

    /// The plot is a PNG of the asked size with something drawn on it; curves with nothing to
    /// draw are an error, and so is a size too small for the axes.
    #[test]
    fn plots_a_png_and_rejects_empty_curves() {
        let d = tempfile::tempdir().unwrap();
        let c = Curve {
            name: "a".into(),
            validation: vec![(1000, 0.05), (2000, 0.03)],
            loss: (1..=2000).map(|s| (s, 1.0 + 1.0 / s as f64)).collect(),
        };
        let out = d.path().join("curves.png");
        plot_curves(&out, std::slice::from_ref(&c), 100, (640, 480)).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (640, 480));
        assert!(img.pixels().any(|p| p.0 != [255, 255, 255]), "a blank plot");
        assert!(!out.with_extension("png.tmp").exists());
        let empty = Curve { name: "b".into(), validation: vec![], loss: vec![(1, 0.0), (2, -1.0)] };
        assert!(format!("{:#}", plot_curves(&out, &[empty], 1, (640, 480)).unwrap_err()).contains("nothing to plot"));
        assert!(plot_curves(&out, &[c], 1, (100, 480)).is_err());
    }
}
