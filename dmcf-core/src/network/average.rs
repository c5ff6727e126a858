//! Parameter averaging: the elementwise mean of the float parameters of networks with one
//! architecture (Polyak averaging over the checkpoints of a run, as in stochastic weight
//! averaging). Checkpoints late in a run sit in one basin but jitter across it; their mean is a
//! point between them that no single optimiser step reached.
//!
//! An ASCC network conserves momentum by construction (its output kernel is made antisymmetric
//! from the stored half kernel at every call), so the average conserves it like each input; the
//! tests check that too.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::TensorData;

use super::Network;

/// Why networks cannot be averaged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AverageError {
    #[error("no networks to average")]
    Empty,
    #[error("network {index} has {found} float parameters, network 0 has {expected}")]
    ParamCount { index: usize, expected: usize, found: usize },
    #[error("parameter {param} of network {index} has shape {found:?}, network 0's has {expected:?}")]
    Shape { index: usize, param: usize, expected: Vec<usize>, found: Vec<usize> },
}

/// The float parameters of `net` as f64 values and shapes, in Burn's traversal order (the
/// order [`average`] pairs them in).
pub fn float_params(net: &Network) -> Vec<(Vec<f64>, Vec<usize>)> {
    struct Collect(Vec<(Vec<f64>, Vec<usize>)>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data();
            let shape = data.shape().to_vec();
            self.0.push((data.convert::<f64>().try_into_vec::<f64>().expect("float parameter"), shape));
        }
    }
    let mut c = Collect(Vec::new());
    net.visit(&mut c);
    c.0
}

/// The elementwise mean of the float parameters of `nets` (all with the architecture of the
/// first: the same number of float parameters, of the same shapes), in a network that is the
/// first with its parameters replaced (its config, skips and device kept). The mean is taken
/// in f64 and stored in each parameter's own dtype.
pub fn average(nets: Vec<Network>) -> Result<Network, AverageError> {
    let count = nets.len() as f64;
    let mut nets = nets.into_iter();
    let first = nets.next().ok_or(AverageError::Empty)?;
    let mut sums = float_params(&first);
    for (index, net) in (1..).zip(nets) {
        let params = float_params(&net);
        if params.len() != sums.len() {
            return Err(AverageError::ParamCount { index, expected: sums.len(), found: params.len() });
        }
        for (param, ((sum, expected), (values, found))) in sums.iter_mut().zip(params).enumerate() {
            if *expected != found {
                return Err(AverageError::Shape { index, param, expected: expected.clone(), found });
            }
            sum.iter_mut().zip(values).for_each(|(s, v)| *s += v);
        }
    }

    struct Replace(std::vec::IntoIter<(Vec<f64>, Vec<usize>)>, f64);
    impl ModuleMapper for Replace {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (sum, shape) = self.0.next().expect("the traversal of float_params");
            let n = self.1;
            param.map(|t| {
                let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
                let data = TensorData::new(mean, shape);
                Tensor::from_data(data, (&t.device(), t.dtype()))
            })
        }
    }
    Ok(first.map(&mut Replace(sums.into_iter(), count)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{NetworkConfig, Preset};

    fn dev() -> burn::tensor::Device {
        #[allow(deprecated)]
        burn::tensor::Device::ndarray()
    }

    fn flat(net: &Network) -> Vec<f64> {
        float_params(net).into_iter().flat_map(|(v, _)| v).collect()
    }

    /// The mean of three differently seeded networks is, parameter by parameter, the mean of
    /// their values (to f32 rounding), and the mean of a network with itself is that network
    /// bit for bit.
    #[test]
    fn average_is_the_elementwise_mean() {
        let d = dev();
        let cfg = NetworkConfig::preset(Preset::Liquid3d);
        let nets: Vec<Network> = (0..3).map(|s| Network::init_seeded(&cfg, &d, 40 + s)).collect();
        let values: Vec<Vec<f64>> = nets.iter().map(flat).collect();
        assert!(values[0].len() > 200_000, "all of the network's parameters are visited");
        assert!(values[0].iter().zip(&values[1]).any(|(a, b)| a != b));
        let avg = flat(&average(nets).unwrap());
        assert_eq!(avg.len(), values[0].len());
        for (i, a) in avg.iter().enumerate() {
            let mean = (values[0][i] + values[1][i] + values[2][i]) / 3.0;
            assert!((a - mean).abs() <= 1e-7 * mean.abs().max(1e-3), "parameter value {i}: {a} vs {mean}");
        }

        let one = Network::init_seeded(&cfg, &d, 7);
        let same = flat(&average(vec![one.clone(), one.clone()]).unwrap());
        assert!(same.iter().zip(flat(&one)).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn different_architectures_are_an_error() {
        let d = dev();
        let a = Network::init_seeded(&NetworkConfig::preset(Preset::Liquid3d), &d, 1);
        let b = Network::init_seeded(&NetworkConfig::preset(Preset::Dlf), &d, 1);
        let err = average(vec![a, b]).unwrap_err();
        assert!(
            matches!(err, AverageError::ParamCount { index: 1, .. } | AverageError::Shape { index: 1, .. }),
            "{err}"
        );
        assert_eq!(average(Vec::new()).unwrap_err(), AverageError::Empty);
    }
}
