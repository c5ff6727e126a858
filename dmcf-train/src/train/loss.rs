//! The loss of docs/method.md §6: per frame
//! `L = fac · mean_i exp(−s·c_i) · (|x_i − y_i|² + 1e-9)^γ`, with `c_i` the fluid neighbours of
//! i within r0 at x* (self included): particles in the bulk weigh less than those at the
//! surface, where errors are visible.

use burn::prelude::*;
use burn::tensor::TensorData;

/// `pred`, `target` `[N, 3]` (metres); `neighbors` `[N]` → scalar `[1]`.
pub fn frame_loss(pred: Tensor<2>, target: Tensor<2>, neighbors: &[u32], fac: f64, s: f64, gamma: f64) -> Tensor<1> {
    let [n, _] = pred.dims();
    let w: Vec<f32> = neighbors.iter().map(|&c| (-(s * c as f64)).exp() as f32).collect();
    let w = Tensor::<1>::from_data(TensorData::new(w, [n]), &pred.device());
    let d2 = (pred - target).powi_scalar(2).sum_dim(1).squeeze_dim::<1>(1);
    let d = (d2 + 1e-9).powf_scalar(gamma as f32);
    (d * w).mean().mul_scalar(fac)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmcf_core::device::host_f32;

    #[test]
    fn loss_is_the_weighted_mean_distance() {
        #[allow(deprecated)]
        let d = Device::ndarray();
        let p = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0], [2, 3]), &d);
        let y = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 0.3, 0.4, 1.0, 0.0, 0.0], [2, 3]), &d);
        let l = host_f32(frame_loss(p, y, &[0, 4], 2.0, 0.25, 0.5))[0] as f64;
        let want = 2.0 * (0.5 + (1e-9f64).sqrt() * (-1.0f64).exp()) / 2.0;
        assert!((l - want).abs() < 1e-6, "{l} vs {want}");
    }
}
