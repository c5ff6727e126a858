//! The Pareto plot of `dmcf bench`: wall seconds per simulated second (log) against mean
//! distance to the reference (log), SPH rows as a blue line, networks as red points, the
//! Pareto front (no row both faster and more accurate) in black. Labels need a TrueType font:
//! DejaVu Sans from the system (Debian `fonts-dejavu-core`) or `DMCF_FONT`; without one the
//! plot is drawn unlabelled (the CSV next to it has the names).

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// One row of the plot: a bench row's name, kind (`"network"` or a solver row), wall seconds per
/// simulated second and mean distance to the reference (metres).
#[derive(Debug, Clone, Copy)]
pub struct ParetoPoint<'a> {
    pub name: &'a str,
    pub kind: &'a str,
    pub seconds_per_sim_second: f64,
    pub mean_distance: f64,
}

const FONTS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a sans-serif font once per process; whether one was found.
pub(crate) fn font() -> bool {
    static FOUND: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *FOUND.get_or_init(|| {
        let candidates = std::env::var("DMCF_FONT").into_iter().chain(FONTS.iter().map(|s| s.to_string()));
        for path in candidates {
            if let Ok(bytes) = std::fs::read(&path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// Indices of the rows on the Pareto front (sorted by time): no other row is at least as fast
/// and strictly more accurate.
pub fn pareto_front(rows: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..rows.len()).collect();
    idx.sort_by(|&a, &b| rows[a].0.total_cmp(&rows[b].0).then(rows[a].1.total_cmp(&rows[b].1)));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in idx {
        if rows[i].1 < best {
            best = rows[i].1;
            front.push(i);
        }
    }
    front
}

/// Writes the plot of `points` (rows with zero error, the reference itself, are left out).
pub fn pareto(path: &Path, points: &[ParetoPoint]) -> Result<()> {
    let rows: Vec<&ParetoPoint> = points
        .iter()
        .filter(|r| r.mean_distance > 0.0 && r.mean_distance.is_finite() && r.seconds_per_sim_second > 0.0)
        .collect();
    let (w, h) = (960u32, 640u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    if !rows.is_empty() {
        draw(&mut buf, (w, h), &rows, font()).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).context("plot buffer")?;
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn draw(
    buf: &mut [u8],
    size: (u32, u32),
    rows: &[&ParetoPoint],
    labels: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let xs: Vec<f64> = rows.iter().map(|r| r.seconds_per_sim_second).collect();
    let ys: Vec<f64> = rows.iter().map(|r| r.mean_distance).collect();
    // Whole decades, so that a log axis always has labelled ticks.
    let span = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(0.0, f64::max);
        let (a, b) = ((lo * 0.8).log10().floor(), (hi * 1.25).log10().ceil());
        10f64.powf(a)..10f64.powf(b.max(a + 1.0))
    };
    let mut builder = ChartBuilder::on(&root);
    builder.margin(24).x_label_area_size(if labels { 56 } else { 8 }).y_label_area_size(if labels { 80 } else { 8 });
    if labels {
        builder.caption("run time against error (lower left is better)", ("sans-serif", 22));
    }
    let mut chart = builder.build_cartesian_2d(span(&xs).log_scale(), span(&ys).log_scale())?;
    if labels {
        chart
            .configure_mesh()
            .x_desc("wall seconds per simulated second")
            .y_desc("mean distance to the reference (m)")
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 14))
            .draw()?;
    } else {
        chart.configure_mesh().x_labels(0).y_labels(0).draw()?;
    }
    let sph: Vec<(f64, f64)> = {
        let mut v: Vec<(f64, f64)> =
            rows.iter().filter(|r| r.kind != "network").map(|r| (r.seconds_per_sim_second, r.mean_distance)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    chart.draw_series(LineSeries::new(sph.clone(), BLUE.stroke_width(2)))?;
    chart.draw_series(sph.iter().map(|&p| Circle::new(p, 5, BLUE.filled())))?;
    let pts: Vec<(f64, f64)> = xs.iter().copied().zip(ys.iter().copied()).collect();
    let front: Vec<(f64, f64)> = pareto_front(&pts).into_iter().map(|i| pts[i]).collect();
    chart.draw_series(LineSeries::new(front, BLACK.stroke_width(1)))?;
    // Networks: filled; the same network with skips turned off (`… (no … skip[s])`): hollow,
    // unlabelled (the CSV names them).
    let variant = |r: &ParetoPoint| r.name.contains(" (no ");
    for r in rows.iter().filter(|r| r.kind == "network") {
        let p = (r.seconds_per_sim_second, r.mean_distance);
        let style = if variant(r) { RED.stroke_width(1) } else { RED.filled() };
        chart.draw_series(std::iter::once(TriangleMarker::new(p, 7, style)))?;
    }
    if labels {
        for r in rows.iter().filter(|r| !variant(r)) {
            let p = (r.seconds_per_sim_second, r.mean_distance);
            let colour = if r.kind == "network" { RED } else { BLUE };
            chart.draw_series(std::iter::once(Text::new(
                format!("  {}", r.name),
                p,
                ("sans-serif", 13).into_font().color(&colour),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_rows_no_other_row_beats() {
        // (time, error): 1 is beaten by 0 (faster and better); 3 ties 2's time but is worse.
        let rows = [(1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (3.0, 0.2), (10.0, 0.01)];
        assert_eq!(pareto_front(&rows), vec![0, 2, 4]);
    }
}
