//! A wall-free weightless 2D layer for decomposed rollouts, and its momentum bookkeeping.

use std::path::Path;

/// A weightless, wall-free 2D layer 0.6 m wide (120 × 6 particles at 5 mm), random velocities:
/// wider than twice the released 2D model's receptive field (0.091 m), so the cut matters.
pub fn weightless_layer(file: &Path) {
    use rand::{Rng, SeedableRng};
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let h = 0.005f32;
    let mut pos = Vec::new();
    for i in 0..120 {
        for j in 0..6 {
            pos.push([i as f32 * h + r.gen_range(-0.1..0.1) * h, j as f32 * h + r.gen_range(-0.1..0.1) * h, 0.0]);
        }
    }
    let n = pos.len();
    let vel = (0..n).map(|_| [r.gen_range(-0.3..0.3), r.gen_range(-0.3..0.3), 0.0]).collect();
    let f = dmcf_data::Frame {
        scene_id: "layer".into(),
        pos,
        vel,
        m: vec![0.01; n],
        viscosity: vec![0.0; n],
        grav: Some([0.0; 3]),
        ..Default::default()
    };
    dmcf_data::write_frames(file, &[f]).unwrap();
}

/// |ΔP| / Σ|Δv| of the worst step (P = Σ v, per axis).
pub fn momentum_drift(frames: &[dmcf_data::Frame]) -> f64 {
    frames
        .windows(2)
        .map(|w| {
            let moved: f64 =
                w[1].vel.iter().flatten().zip(w[0].vel.iter().flatten()).map(|(a, b)| (a - b).abs() as f64).sum();
            (0..3)
                .map(|a| {
                    let p = |f: &dmcf_data::Frame| f.vel.iter().map(|v| v[a] as f64).sum::<f64>();
                    (p(&w[1]) - p(&w[0])).abs() / moved
                })
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}
