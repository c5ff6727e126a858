//! The training schedules of docs/method.md §6 as pure functions of the optimiser step: learning
//! rate, rollout length T with the blending of a newly added frame, and maximum warm-up (the
//! frames each unrolled step is compared with: `unroll`).

pub use crate::train::config::BlendRule;
use crate::train::config::TrainSection;

/// Number of `bounds` at or below `step`.
fn stage(bounds: &[usize], step: usize) -> usize {
    bounds.iter().filter(|&&b| step >= b).count()
}

/// Learning rate at `step`: `lr` halved at each of `lr_halve_at` reached.
pub fn learning_rate(t: &TrainSection, step: usize) -> f64 {
    t.lr * 0.5f64.powi(stage(&t.lr_halve_at, step) as i32)
}

/// The rollout length T at `step` and the loss weight of each of its frames: frames added at
/// the last window change are blended in over `window_blend` steps by `window_blend_rule`.
pub fn window(t: &TrainSection, step: usize) -> (usize, Vec<f64>) {
    let i = stage(&t.window_bounds, step);
    let len = t.windows[i];
    let mut w = vec![1.0; len];
    if i > 0 && t.window_blend > 0 {
        let since = step - t.window_bounds[i - 1];
        if since < t.window_blend {
            let ramp = (since + 1) as f64 / t.window_blend as f64;
            let added = len.saturating_sub(t.windows[i - 1]);
            for (k, x) in w.iter_mut().skip(t.windows[i - 1]).enumerate() {
                *x = match t.window_blend_rule {
                    BlendRule::Uniform => ramp,
                    BlendRule::Dmcf => (ramp - k as f64 / added as f64).clamp(0.0, 1.0),
                };
            }
        }
    }
    (len, w)
}

/// Maximum warm-up W at `step`.
pub fn warmup_max(t: &TrainSection, step: usize) -> usize {
    t.warmup_max[stage(&t.warmup_bounds, step)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section() -> TrainSection {
        toml::from_str("").unwrap()
    }

    #[test]
    fn learning_rate_halves_every_5k_from_20k() {
        let t = section();
        assert_eq!(learning_rate(&t, 0), 1e-3);
        assert_eq!(learning_rate(&t, 19_999), 1e-3);
        assert_eq!(learning_rate(&t, 20_000), 5e-4);
        assert_eq!(learning_rate(&t, 46_000), 1e-3 / 64.0);
    }

    #[test]
    fn window_grows_with_a_blend() {
        let t = section();
        assert_eq!(window(&t, 0), (3, vec![1.0; 3]));
        let (len, w) = window(&t, 15_000);
        assert_eq!(len, 5);
        assert_eq!(&w[..3], &[1.0; 3]);
        assert!((w[3] - 1.0 / 200.0).abs() < 1e-12 && w[3] == w[4]);
        assert_eq!(window(&t, 15_199).1[4], 1.0);
        assert_eq!(window(&t, 16_000).1, vec![1.0; 5]);
    }

    /// The original's blend: the k-th of the 2 added frames lags by half the blend.
    #[test]
    fn the_original_blend_staggers_the_added_frames() {
        let t: TrainSection = toml::from_str("window_blend_rule = 'dmcf'").unwrap();
        let (len, w) = window(&t, 15_000);
        assert_eq!(len, 5);
        assert_eq!(&w[..3], &[1.0; 3]);
        assert!((w[3] - 1.0 / 200.0).abs() < 1e-12 && w[4] == 0.0, "{w:?}");
        let w = window(&t, 15_149).1;
        assert!((w[3] - 0.75).abs() < 1e-12 && (w[4] - 0.25).abs() < 1e-12, "{w:?}");
        assert_eq!(window(&t, 15_200).1, vec![1.0; 5]);
    }

    #[test]
    fn warmup_stages() {
        let t = section();
        assert_eq!(warmup_max(&t, 0), 0);
        assert_eq!(warmup_max(&t, 10_000), 5);
        assert_eq!(warmup_max(&t, 29_999), 10);
        assert_eq!(warmup_max(&t, 30_000), 20);
    }
}
