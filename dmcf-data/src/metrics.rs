//! Evaluation metrics of a predicted rollout against ground truth (docs/method.md §7). Each takes
//! the frames of both as point sets `[N, 3]` (metres, m/s) with particle i of the prediction
//! corresponding to particle i of the truth, unless stated otherwise.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::format::Point;

fn sub(a: &Point, b: &Point) -> [f64; 3] {
    [a[0] as f64 - b[0] as f64, a[1] as f64 - b[1] as f64, a[2] as f64 - b[2] as f64]
}

fn norm2(d: [f64; 3]) -> f64 {
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

fn check_same_len(a: &[Point], b: &[Point]) {
    assert_eq!(a.len(), b.len(), "prediction and truth differ in particle count");
}

/// Mean per-particle distance `(1/N) Σ_i |x_i − y_i|`, metres (the paper's "RMSE" column).
pub fn mean_distance(x: &[Point], y: &[Point]) -> f64 {
    check_same_len(x, y);
    if x.is_empty() {
        return 0.0;
    }
    x.iter().zip(y).map(|(a, b)| norm2(sub(a, b)).sqrt()).sum::<f64>() / x.len() as f64
}

/// Root-mean-square distance `√((1/N) Σ_i |x_i − y_i|²)`, metres.
pub fn rmse(x: &[Point], y: &[Point]) -> f64 {
    check_same_len(x, y);
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().zip(y).map(|(a, b)| norm2(sub(a, b))).sum::<f64>() / x.len() as f64).sqrt()
}

/// Normalised histogram of `values` on `bins` equal bins over `[0, max]` (values above `max`
/// go to the last bin).
fn histogram(values: impl Iterator<Item = f64>, bins: usize, max: f64) -> Vec<f64> {
    let mut h = vec![0.0; bins];
    let mut n = 0.0;
    for v in values {
        let b = if max > 0.0 { ((v / max) * bins as f64) as usize } else { 0 };
        h[b.min(bins - 1)] += 1.0;
        n += 1.0;
    }
    if n > 0.0 {
        h.iter_mut().for_each(|x| *x /= n);
    }
    h
}

fn kl(p: &[f64], q: &[f64]) -> f64 {
    p.iter().zip(q).filter(|(&a, _)| a > 0.0).map(|(&a, &b)| a * (a / b).ln()).sum()
}

/// Jensen–Shannon divergence (natural log, in `[0, ln 2]`) of the speed `|v|` histograms of
/// prediction and truth on `bins` shared bins over `[0, max speed of both]`:
/// `½ KL(P‖M) + ½ KL(Q‖M)`, `M = ½(P + Q)`.
pub fn velocity_jsd(v_pred: &[Point], v_true: &[Point], bins: usize) -> f64 {
    let speed = |v: &Point| norm2([v[0] as f64, v[1] as f64, v[2] as f64]).sqrt();
    let max = v_pred.iter().chain(v_true).map(speed).fold(0.0, f64::max);
    let p = histogram(v_pred.iter().map(speed), bins, max);
    let q = histogram(v_true.iter().map(speed), bins, max);
    let m: Vec<f64> = p.iter().zip(&q).map(|(a, b)| 0.5 * (a + b)).collect();
    0.5 * kl(&p, &m) + 0.5 * kl(&q, &m)
}

/// DMCF-code variant: the mean over the three velocity components of `KL(P_true ‖ P_pred)` of
/// per-component histograms on shared bins over `[min, max]` of both, with `1e-10` added to every
/// bin of the prediction (then renormalised) so the divergence stays finite.
pub fn velocity_kl_components(v_pred: &[Point], v_true: &[Point], bins: usize) -> f64 {
    let mut total = 0.0;
    for c in 0..3 {
        let lo = v_pred.iter().chain(v_true).map(|v| v[c] as f64).fold(f64::INFINITY, f64::min);
        let hi = v_pred.iter().chain(v_true).map(|v| v[c] as f64).fold(f64::NEG_INFINITY, f64::max);
        if !(hi > lo) {
            continue;
        }
        let p = histogram(v_true.iter().map(|v| v[c] as f64 - lo), bins, hi - lo);
        let q: Vec<f64> =
            histogram(v_pred.iter().map(|v| v[c] as f64 - lo), bins, hi - lo).iter().map(|x| x + 1e-10).collect();
        let qs: f64 = q.iter().sum();
        let q: Vec<f64> = q.iter().map(|x| x / qs).collect();
        total += kl(&p, &q);
    }
    total / 3.0
}

/// SPH-style density `ρ_i = Σ_j (1 − |x_i − p_j|²/r²)³` over `p_j` in `points ∪ boundary` within
/// r (self included), per particle of `points`.
pub fn density(points: &[Point], boundary: &[Point], r: f32) -> Vec<f64> {
    let all: Vec<Point> = points.iter().chain(boundary).copied().collect();
    if all.is_empty() {
        return Vec::new();
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&all).expect("k-d tree over finite points");
    let r2 = (r as f64) * (r as f64);
    points
        .iter()
        .map(|x| {
            tree.query(x)
                .within::<SquaredEuclidean<f32>>(r * r * (1.0 + 1e-5))
                .unsorted()
                .execute()
                .into_iter()
                .map(|n| {
                    let q = norm2(sub(&all[n.item as usize], x)) / r2;
                    if q <= 1.0 {
                        (1.0 - q).powi(3)
                    } else {
                        0.0
                    }
                })
                .sum()
        })
        .collect()
}

/// Max-density deviation `|1 − max_i ρ(x_i) / max_i ρ(y_i)|` (see [`density`]).
pub fn max_density_deviation(x: &[Point], y: &[Point], boundary: &[Point], r: f32) -> f64 {
    let max = |v: Vec<f64>| v.into_iter().fold(0.0, f64::max);
    let (mx, my) = (max(density(x, boundary, r)), max(density(y, boundary, r)));
    if my == 0.0 {
        return if mx == 0.0 { 0.0 } else { f64::INFINITY };
    }
    (1.0 - mx / my).abs()
}

/// Momentum change per step `|Σ_i m_i (v_i' − v_i)/dt − Σ_i m_i g|` (N, i.e. kg·m/s²): zero for
/// a step that conserves momentum up to the external force.
pub fn momentum_change(v0: &[Point], v1: &[Point], m: &[f32], dt: f64, g: Point) -> f64 {
    check_same_len(v0, v1);
    assert_eq!(m.len(), v0.len(), "one mass per particle");
    let mut f = [0.0f64; 3];
    for ((a, b), &mi) in v0.iter().zip(v1).zip(m) {
        let d = sub(b, a);
        for c in 0..3 {
            f[c] += mi as f64 * (d[c] / dt - g[c] as f64);
        }
    }
    norm2(f).sqrt()
}

/// Centre of mass (equal masses), metres.
pub fn centre_of_mass(x: &[Point]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for p in x {
        for k in 0..3 {
            c[k] += p[k] as f64;
        }
    }
    let n = x.len().max(1) as f64;
    [c[0] / n, c[1] / n, c[2] / n]
}

/// Distance between the centres of mass of prediction and truth, metres (average it over frames
/// for the trajectory error of the droplet scenes). Needs no particle correspondence.
pub fn centre_of_mass_error(x: &[Point], y: &[Point]) -> f64 {
    let (a, b) = (centre_of_mass(x), centre_of_mass(y));
    norm2([a[0] - b[0], a[1] - b[1], a[2] - b[2]]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        let x = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let y = vec![[3.0, 4.0, 0.0], [1.0, 0.0, 0.0]];
        assert_eq!(mean_distance(&x, &y), 2.5);
        assert!((rmse(&x, &y) - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(centre_of_mass_error(&x, &y), (1.5f64 * 1.5 + 2.0 * 2.0).sqrt());
    }

    #[test]
    fn jsd_is_zero_for_equal_and_ln2_for_disjoint() {
        let a: Vec<Point> = (0..100).map(|i| [i as f32 / 100.0, 0.0, 0.0]).collect();
        assert_eq!(velocity_jsd(&a, &a, 32), 0.0);
        let slow = vec![[0.0f32, 0.0, 0.0]; 50];
        let fast = vec![[1.0f32, 0.0, 0.0]; 50];
        assert!((velocity_jsd(&slow, &fast, 32) - std::f64::consts::LN_2).abs() < 1e-12);
        assert!(velocity_kl_components(&a, &a, 16).abs() < 1e-8);
        assert!(velocity_kl_components(&slow, &fast, 16) > 1.0);
    }

    #[test]
    fn density_and_deviation() {
        let x = vec![[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]];
        let d = density(&x, &[], 1.0);
        assert!((d[0] - (1.0 + 0.75f64.powi(3))).abs() < 1e-12);
        let boundary = vec![[-0.5, 0.0, 0.0]];
        assert!(density(&x, &boundary, 1.0)[0] > d[0]);
        assert_eq!(max_density_deviation(&x, &x, &[], 1.0), 0.0);
        let spread = vec![[0.0, 0.0, 0.0], [0.9, 0.0, 0.0]];
        assert!(max_density_deviation(&x, &spread, &[], 1.0) > 0.1);
    }

    #[test]
    fn momentum_change_is_zero_for_free_fall() {
        let v0 = vec![[0.0, 1.0, 0.0], [2.0, 0.0, 0.0]];
        let g = [0.0, -9.81, 0.0];
        let dt = 0.02;
        let v1: Vec<Point> = v0.iter().map(|v| [v[0], v[1] + (dt as f32) * g[1], v[2]]).collect();
        assert!(momentum_change(&v0, &v1, &[1.0, 1.0], dt, g) < 1e-5);
        // An internal pair force conserves momentum too.
        let v2 = vec![[0.1, 1.0 + (dt as f32) * g[1], 0.0], [1.9, (dt as f32) * g[1], 0.0]];
        assert!(momentum_change(&v0, &v2, &[1.0, 1.0], dt, g) < 1e-4);
        let v3 = vec![[0.1, 1.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(momentum_change(&v0, &v3, &[1.0, 1.0], dt, [0.0; 3]) > 4.9);
    }
}
