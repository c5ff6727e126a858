//! Frame-by-frame comparison of a predicted rollout with ground truth (`dmcf compare`).

use rayon::prelude::*;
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
    /// Time step between frames, seconds: only the momentum change needs it (`None`: that
    /// metric is left out; every other one is taken on positions and velocities alone).
    pub dt: Option<f64>,
    /// Gravity, m/s² (for the momentum change).
    pub gravity: [f32; 3],
    /// Skip the exact EMD above this many particles (it is O(N²) memory-free but ~O(N^2.5) time).
    pub emd_max_particles: usize,
    /// The metrics to compute; the others are NaN (null in JSON), `None` for the optional ones.
    pub metrics: MetricSet,
}

/// Which metrics a comparison computes ("metrics only when asked").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricSet {
    /// `distance`: mean distance and RMSE.
    pub distance: bool,
    /// `emd`: exact EMD (also limited by `emd_max_particles`).
    pub emd: bool,
    /// `velocity`: JSD of |v| and the 3-component KL.
    pub velocity: bool,
    /// `density`: max-density deviation.
    pub density: bool,
    /// `com`: centre-of-mass error.
    pub centre_of_mass: bool,
    /// `momentum`: momentum change per step.
    pub momentum: bool,
}

impl Default for MetricSet {
    fn default() -> Self {
        MetricSet::all()
    }
}

/// Why two rollouts cannot be compared, or a metric name is not one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    #[error("unknown metric `{name}` (metrics: {})", MetricSet::NAMES.join(", "))]
    UnknownMetric { name: String },
    #[error("nothing to compare: the prediction has {pred} frames, the truth {truth}")]
    NoFrames { pred: usize, truth: usize },
    #[error("frame {frame}: prediction has {pred} particles, truth {truth}")]
    ParticleCounts { frame: usize, pred: usize, truth: usize },
}

impl MetricSet {
    /// The names accepted by [`MetricSet::parse`].
    pub const NAMES: [&'static str; 6] = ["distance", "emd", "velocity", "density", "com", "momentum"];

    pub fn all() -> Self {
        MetricSet { distance: true, emd: true, velocity: true, density: true, centre_of_mass: true, momentum: true }
    }

    /// From names (see [`MetricSet::NAMES`]); an empty list means all.
    pub fn parse<S: AsRef<str>>(names: &[S]) -> Result<Self, CompareError> {
        if names.is_empty() {
            return Ok(MetricSet::all());
        }
        let mut m = MetricSet {
            distance: false,
            emd: false,
            velocity: false,
            density: false,
            centre_of_mass: false,
            momentum: false,
        };
        for n in names {
            match n.as_ref() {
                "distance" => m.distance = true,
                "emd" => m.emd = true,
                "velocity" => m.velocity = true,
                "density" => m.density = true,
                "com" => m.centre_of_mass = true,
                "momentum" => m.momentum = true,
                other => return Err(CompareError::UnknownMetric { name: other.to_string() }),
            }
        }
        Ok(m)
    }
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

/// The table headers of the metrics, with units, as `dmcf eval` and `dmcf compare` print them
/// (the JSON keys are the fields of [`FrameMetrics`]).
pub mod labels {
    pub const MEAN_DISTANCE: &str = "mean dist (m)";
    pub const RMSE: &str = "RMSE (m)";
    pub const EMD: &str = "EMD (m²)";
    pub const VELOCITY_JSD: &str = "vel JSD";
    pub const MAX_DENSITY: &str = "max-ρ dev";
    pub const CENTRE_OF_MASS: &str = "CoM err (m)";
    pub const MOMENTUM: &str = "Δmomentum (N)";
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
pub fn compare(pred: &[Frame], truth: &[Frame], opt: &CompareOptions) -> Result<Comparison, CompareError> {
    let boundary: Vec<[f32; 3]> =
        truth.iter().find_map(|f| f.boundary.as_ref()).map(|b| b.pos.clone()).unwrap_or_default();
    let n = pred.len().min(truth.len());
    if n == 0 {
        return Err(CompareError::NoFrames { pred: pred.len(), truth: truth.len() });
    }
    if let Some(t) = (0..n).find(|&t| pred[t].len() != truth[t].len()) {
        return Err(CompareError::ParticleCounts { frame: t, pred: pred[t].len(), truth: truth[t].len() });
    }
    // Frames in parallel: each frame's metrics are independent, and the exact EMD of a large
    // scene (seconds per frame) is sequential inside.
    let frames: Vec<FrameMetrics> = (0..n)
        .into_par_iter()
        .map(|t| {
            let (p, g) = (&pred[t], &truth[t]);
            let m = &opt.metrics;
            let emd = (m.emd && p.len() <= opt.emd_max_particles).then(|| emd_squared(&p.pos, &g.pos));
            let momentum_change = opt
                .dt
                .filter(|_| m.momentum && t > 0 && pred[t - 1].len() == p.len() && p.m.len() == p.len())
                .map(|dt| metrics::momentum_change(&pred[t - 1].vel, &p.vel, &p.m, dt, opt.gravity));
            let asked = |on: bool, f: &dyn Fn() -> f64| if on { f() } else { f64::NAN };
            FrameMetrics {
                frame: t,
                particles: p.len(),
                mean_distance: asked(m.distance, &|| metrics::mean_distance(&p.pos, &g.pos)),
                rmse: asked(m.distance, &|| metrics::rmse(&p.pos, &g.pos)),
                emd,
                velocity_jsd: asked(m.velocity, &|| metrics::velocity_jsd(&p.vel, &g.vel, opt.bins)),
                velocity_kl_components: asked(m.velocity, &|| {
                    metrics::velocity_kl_components(&p.vel, &g.vel, opt.bins)
                }),
                max_density_deviation: asked(m.density, &|| {
                    metrics::max_density_deviation(&p.pos, &g.pos, &boundary, opt.density_radius)
                }),
                centre_of_mass_error: asked(m.centre_of_mass, &|| metrics::centre_of_mass_error(&p.pos, &g.pos)),
                momentum_change,
            }
        })
        .collect();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(shift: f32) -> Vec<Frame> {
        (0..3)
            .map(|k| Frame {
                frame_id: k,
                pos: (0..20).map(|i| [i as f32 * 0.01 + shift * k as f32, 0.1, 0.0]).collect(),
                vel: (0..20).map(|i| [0.1 * i as f32, shift, 0.0]).collect(),
                m: vec![1.0; 20],
                ..Default::default()
            })
            .collect()
    }

    /// Metrics only when asked: the asked ones equal those of a full comparison, the others
    /// are NaN / None.
    #[test]
    fn only_the_asked_metrics_are_computed() {
        let (p, t) = (frames(0.01), frames(0.0));
        let mut opt = CompareOptions {
            density_radius: 0.05,
            bins: 8,
            dt: Some(0.01),
            gravity: [0.0, -9.81, 0.0],
            emd_max_particles: 100,
            metrics: MetricSet::all(),
        };
        let full = compare(&p, &t, &opt).unwrap();
        opt.metrics = MetricSet::parse(&["distance", "emd"]).unwrap();
        let some = compare(&p, &t, &opt).unwrap();
        for (a, b) in full.frames.iter().zip(&some.frames) {
            assert_eq!((a.mean_distance, a.rmse, a.emd), (b.mean_distance, b.rmse, b.emd));
            assert!(b.velocity_jsd.is_nan() && b.max_density_deviation.is_nan() && b.centre_of_mass_error.is_nan());
            assert!(b.momentum_change.is_none());
        }
        assert!(full.frames[2].momentum_change.is_some() && full.mean.mean_distance > 0.0);
        assert_eq!(MetricSet::parse::<&str>(&[]).unwrap(), MetricSet::all());
        assert!(MetricSet::parse(&["emd", "speed"]).unwrap_err().to_string().contains("unknown metric `speed`"));
    }
}
