//! Frame-by-frame comparison of a predicted rollout with ground truth (`dmcf compare`).

use serde::Serialize;

use crate::emd::emd_squared;
use crate::format::Frame;
use crate::metrics;

/// Settings of a comparison.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Radius of the density metric, metres.
    pub density_radius: f32,
    /// Bins of the speed histograms.
    pub bins: usize,
    /// Time step between frames, seconds (for the momentum change).
    pub dt: f64,
    /// Gravity, m/s² (for the momentum change).
    pub gravity: [f32; 3],
    /// Skip the exact EMD above this many particles (it is O(N²) memory-free but ~O(N^2.5) time).
    pub emd_max_particles: usize,
}

/// Metrics of one frame pair.
#[derive(Debug, Clone, Serialize, Default)]
pub struct FrameMetrics {
    pub frame: usize,
    pub particles: usize,
    pub mean_distance: f64,
    pub rmse: f64,
    /// Exact EMD with squared distances (mean over particles), m²; None when skipped.
    pub emd: Option<f64>,
    pub velocity_jsd: f64,
    pub velocity_kl_components: f64,
    pub max_density_deviation: f64,
    pub centre_of_mass_error: f64,
    /// Momentum change of the prediction from the previous frame, N (None for the first).
    pub momentum_change: Option<f64>,
}

/// All frame metrics and their means.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub frames: Vec<FrameMetrics>,
    pub mean: FrameMetrics,
}

/// Compares `pred` with `truth` frame by frame (the first `min(len)` frames).
///
/// # Errors
/// A message naming the frame where the particle counts differ.
pub fn compare(pred: &[Frame], truth: &[Frame], opt: &CompareOptions) -> Result<Comparison, String> {
    let boundary: Vec<[f32; 3]> =
        truth.iter().find_map(|f| f.boundary.as_ref()).map(|b| b.pos.clone()).unwrap_or_default();
    let n = pred.len().min(truth.len());
    let mut frames = Vec::with_capacity(n);
    for t in 0..n {
        let (p, g) = (&pred[t], &truth[t]);
        if p.len() != g.len() {
            return Err(format!("frame {t}: prediction has {} particles, truth {}", p.len(), g.len()));
        }
        let emd = (p.len() <= opt.emd_max_particles).then(|| emd_squared(&p.pos, &g.pos));
        let momentum_change = (t > 0 && pred[t - 1].len() == p.len() && p.m.len() == p.len())
            .then(|| metrics::momentum_change(&pred[t - 1].vel, &p.vel, &p.m, opt.dt, opt.gravity));
        frames.push(FrameMetrics {
            frame: t,
            particles: p.len(),
            mean_distance: metrics::mean_distance(&p.pos, &g.pos),
            rmse: metrics::rmse(&p.pos, &g.pos),
            emd,
            velocity_jsd: metrics::velocity_jsd(&p.vel, &g.vel, opt.bins),
            velocity_kl_components: metrics::velocity_kl_components(&p.vel, &g.vel, opt.bins),
            max_density_deviation: metrics::max_density_deviation(&p.pos, &g.pos, &boundary, opt.density_radius),
            centre_of_mass_error: metrics::centre_of_mass_error(&p.pos, &g.pos),
            momentum_change,
        });
    }
    let mean_of = |f: &dyn Fn(&FrameMetrics) -> Option<f64>| {
        let v: Vec<f64> = frames.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mean = FrameMetrics {
        frame: n,
        particles: frames.first().map_or(0, |f| f.particles),
        mean_distance: mean_of(&|f| Some(f.mean_distance)).unwrap_or(0.0),
        rmse: mean_of(&|f| Some(f.rmse)).unwrap_or(0.0),
        emd: mean_of(&|f| f.emd),
        velocity_jsd: mean_of(&|f| Some(f.velocity_jsd)).unwrap_or(0.0),
        velocity_kl_components: mean_of(&|f| Some(f.velocity_kl_components)).unwrap_or(0.0),
        max_density_deviation: mean_of(&|f| Some(f.max_density_deviation)).unwrap_or(0.0),
        centre_of_mass_error: mean_of(&|f| Some(f.centre_of_mass_error)).unwrap_or(0.0),
        momentum_change: mean_of(&|f| f.momentum_change),
    };
    Ok(Comparison { frames, mean })
}
