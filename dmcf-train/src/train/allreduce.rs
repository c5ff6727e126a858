//! The sum of one optimiser step's gradients over the processes of a job (data-parallel training
//! on several ranks): every parameter's gradient, in the module's parameter order, one flag per
//! parameter saying whether any process has a gradient for it, and the step's loss and warm-up
//! count, flattened into one buffer and summed in one collective call.
//!
//! A parameter no process has a gradient for stays without one (as in one process: Adam then
//! leaves its moments alone); one that only some processes have gets the others' zeros.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;
use dmcf_core::device::host_f32;
use dmcf_core::Network;

use crate::cluster::Collective;

/// `(loss, gradients, warm-up steps, stop)` of this process's share of a step, summed over every
/// process of `group` (stop: whether any process was asked to stop).
pub fn sum_step(
    model: &Network,
    (loss, grads, warm, stop): (f64, GradientsParams, usize, bool),
    group: &dyn Collective,
) -> (f64, GradientsParams, usize, bool) {
    struct Flatten<'a> {
        grads: &'a GradientsParams,
        values: Vec<f64>,
        present: Vec<f64>,
    }
    impl ModuleVisitor for Flatten<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            match self.grads.get::<D>(param.id) {
                Some(g) => {
                    self.values.extend(host_f32(g).into_iter().map(f64::from));
                    self.present.push(1.0);
                }
                None => {
                    let n: usize = param.val().dims().iter().product();
                    self.values.extend(std::iter::repeat_n(0.0, n));
                    self.present.push(0.0);
                }
            }
        }
    }
    let mut flat = Flatten { grads: &grads, values: Vec::new(), present: Vec::new() };
    model.visit(&mut flat);
    let (values, params) = (flat.values.len(), flat.present.len());
    let mut buf = flat.values;
    buf.extend(flat.present);
    buf.extend([loss, warm as f64, if stop { 1.0 } else { 0.0 }]);
    group.sum(&mut buf);

    struct Unflatten<'a> {
        buf: &'a [f64],
        at: usize,
        k: usize,
        present: &'a [f64],
        device: Device,
        out: GradientsParams,
    }
    impl ModuleVisitor for Unflatten<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let shape = param.val().dims();
            let n: usize = shape.iter().product();
            if self.present[self.k] > 0.0 {
                let v: Vec<f32> = self.buf[self.at..self.at + n].iter().map(|&x| x as f32).collect();
                self.out.register::<D>(param.id, Tensor::from_data(TensorData::new(v, shape), &self.device));
            }
            self.at += n;
            self.k += 1;
        }
    }
    let mut un = Unflatten {
        buf: &buf[..values],
        at: 0,
        k: 0,
        present: &buf[values..values + params],
        device: model.device(),
        out: GradientsParams::new(),
    };
    model.visit(&mut un);
    let loss = buf[values + params];
    let warm = buf[values + params + 1].round() as usize;
    (loss, un.out, warm, buf[values + params + 2] > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmcf_core::network::{NetworkConfig, Preset};

    /// Two "processes" whose collective doubles every value: the sum of two equal shares.
    struct Twice;
    impl Collective for Twice {
        fn rank(&self) -> usize {
            0
        }
        fn size(&self) -> usize {
            2
        }
        fn sum(&self, buf: &mut [f64]) {
            buf.iter_mut().for_each(|x| *x *= 2.0);
        }
        fn barrier(&self) {}
        fn abort(&self, code: i32) -> ! {
            panic!("abort {code}")
        }
    }

    /// The buffer round-trips every gradient (doubled by the collective), keeps parameters
    /// without one without one, and sums the loss and warm-up.
    #[test]
    fn gradients_round_trip_through_one_buffer() {
        #[allow(deprecated)]
        let dev = Device::ndarray().autodiff();
        let cfg = NetworkConfig::preset(Preset::Column1d);
        let net = Network::init_seeded(&cfg, &dev, 1);
        // A loss that reaches some parameters only: the output layer's half kernel.
        let h = net.hier.as_ref().unwrap();
        let k = h.ascc.as_ref().unwrap().half_kernel.val();
        let grads = GradientsParams::from_grads((k.clone() * k).sum().backward(), &net);
        assert!(grads.len() >= 1);
        let before: Vec<(burn::module::ParamId, Vec<f32>)> = {
            struct Ids(Vec<burn::module::ParamId>);
            impl ModuleVisitor for Ids {
                fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                    self.0.push(p.id);
                }
            }
            let mut ids = Ids(Vec::new());
            net.visit(&mut ids);
            let mut out = Vec::new();
            for id in ids.0 {
                if let Some(g) = grads.get::<5>(id) {
                    out.push((id, host_f32(g)));
                }
            }
            out
        };
        let n = grads.len();
        let (loss, summed, warm, stop) = sum_step(&net, (1.5, grads, 3, false), &Twice);
        assert_eq!((loss, warm, summed.len(), stop), (3.0, 6, n, false));
        for (id, g) in before {
            let s = host_f32(summed.get::<5>(id).unwrap());
            assert!(s.iter().zip(&g).all(|(a, b)| *a == 2.0 * b));
        }
    }
}
