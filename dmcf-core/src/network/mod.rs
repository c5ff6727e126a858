//! The networks: the hierarchical ASCC network of DMCF ([`hierarchy`], variants `ascc` and
//! `nosym`) and DeepLagrangianFluids' CConv network ([`dlf`], variant `cconv`), behind one
//! [`Network`] module configured by [`NetworkConfig`].

pub mod config;
pub mod dlf;
pub mod hierarchy;
pub mod import;
pub mod input;
pub mod rotation;

use burn::prelude::*;
use burn::tensor::TensorData;

pub use config::{BoundaryFeatures, NetworkConfig, NetworkConfigError, Preset, Variant};
pub use input::{NetworkError, StepInput, StepOutput};

use crate::graph::StepGraph;
use crate::neighbors::Point;
use dlf::DlfNet;
use hierarchy::HierNet;

/// One of the networks, with its config.
#[derive(Module, Debug)]
pub struct Network {
    pub dlf: Option<DlfNet>,
    pub hier: Option<HierNet>,
    #[module(skip)]
    pub config: NetworkConfig,
}

impl Network {
    /// A randomly initialised network (CConv kernels U(−0.05, 0.05), zero biases; Burn's
    /// default initialisation for the denses).
    pub fn init(config: &NetworkConfig, device: &Device) -> Self {
        let (dlf, hier) = match config.variant {
            Variant::Cconv => (Some(DlfNet::init(config, device)), None),
            Variant::Ascc | Variant::Nosym => (None, Some(HierNet::init(config, device))),
        };
        Network { dlf, hier, config: config.clone() }
    }

    /// Position corrections Δx `[N, 3]` for the fluid at `(x*, v*)`.
    pub fn correction(&self, input: &StepInput, graph: &mut StepGraph) -> Result<StepOutput, NetworkError> {
        match (&self.dlf, &self.hier) {
            (Some(n), _) => n.forward(&self.config, input, graph),
            (None, Some(n)) => n.forward(&self.config, input, graph),
            (None, None) => Err(NetworkError::Input("the network has no layers".into())),
        }
    }
}

/// `[M, C]` boundary features from the normals `[M, 3]`.
pub(crate) fn boundary_feature_tensor(cfg: &NetworkConfig, normals: &[Point], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = normals.iter().flatten().copied().collect();
    let n = Tensor::<2>::from_data(TensorData::new(flat, [normals.len(), 3]), device);
    match cfg.boundary_features {
        BoundaryFeatures::OnesNormals => input::with_ones(n),
        BoundaryFeatures::Normals => n,
    }
}

/// `[N, C]` output channels on `axes` → `[N, 3]` Δx, times `out_scale` per axis.
pub(crate) fn scale_output(cfg: &NetworkConfig, out: Tensor<2>, axes: &[usize]) -> Tensor<2> {
    let [_, c] = out.dims();
    assert_eq!(c, axes.len(), "one output channel per active axis");
    let mut s = vec![0.0f32; c * 3];
    for (k, &a) in axes.iter().enumerate() {
        s[k * 3 + a] = cfg.out_scale[a];
    }
    if c == 3 && axes == [0, 1, 2] {
        // Elementwise, as the references compute it.
        let scale = Tensor::<1>::from_floats(cfg.out_scale, &out.device()).unsqueeze::<2>();
        return out * scale;
    }
    let m = Tensor::from_data(TensorData::new(s, [c, 3]), &out.device());
    out.matmul(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[allow(deprecated)]
    fn dev() -> Device {
        Device::ndarray()
    }

    #[test]
    fn parameter_counts_match_the_references() {
        let count = |p: Preset| Network::init(&NetworkConfig::preset(p), &dev()).num_params();
        assert_eq!(count(Preset::Liquid3d), 275_084, "DMCF Liquid3d");
        assert_eq!(count(Preset::Obstacles2d), 537_376, "DMCF WBC-SPH");
        assert_eq!(count(Preset::Dlf), 692_902, "DeepLagrangianFluids");
    }
}
