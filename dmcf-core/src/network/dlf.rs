//! DeepLagrangianFluids' network (Ummenhofer et al., ICLR 2020; `models/default_torch.py`), the
//! `cconv` variant: one level, plain CConv output (no momentum guarantee).
//!
//! Layer 0: `conv0_obstacle(n; boundary → fluid) ‖ conv0_fluid([1, v*]; fluid → fluid) ‖
//! dense0([1, v*])`; then for each further layer `x = relu(prev)`, `out = conv(x) + dense(x)`
//! (`+ prev` where the widths match). All convs share one radius; query points are ignored.

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::cconv::{CConv, CConvConfig};
use crate::graph::StepGraph;
use crate::network::config::NetworkConfig;
use crate::network::input::{check_input, with_ones, NetworkError, StepInput, StepOutput};
use crate::network::skips::Skips;
use crate::network::work::Work;
use crate::network::{boundary_feature_tensor, hidden_conv_config, scale_output};

/// The DLF network's layers.
#[derive(Module, Debug)]
pub struct DlfNet {
    pub conv0_fluid: CConv,
    pub conv0_obstacle: CConv,
    pub dense0_fluid: Linear,
    pub convs: Vec<CConv>,
    pub denses: Vec<Linear>,
}

/// The CConv settings of every DLF layer (one radius, `radii[0]`).
pub fn dlf_conv_config(cfg: &NetworkConfig, cin: usize, cout: usize) -> CConvConfig {
    hidden_conv_config(cfg, cin, cout, cfg.radii[0])
}

impl DlfNet {
    /// A randomly initialised network.
    pub fn init(cfg: &NetworkConfig, device: &Device) -> Self {
        let c0 = cfg.channels[0][0];
        let fin = cfg.fluid_in_channels();
        let mut convs = Vec::new();
        let mut denses = Vec::new();
        let mut cin = 3 * c0;
        for layer in &cfg.channels[1..] {
            let cout = layer[0];
            convs.push(dlf_conv_config(cfg, cin, cout).init(device));
            denses.push(LinearConfig::new(cin, cout).init(device));
            cin = cout;
        }
        DlfNet {
            conv0_fluid: dlf_conv_config(cfg, fin, c0).init(device),
            conv0_obstacle: dlf_conv_config(cfg, cfg.boundary_in_channels(), c0).init(device),
            dense0_fluid: LinearConfig::new(fin, c0).init(device),
            convs,
            denses,
        }
    }

    /// Δx for the fluid of `input`.
    pub fn forward(
        &self,
        cfg: &NetworkConfig,
        skips: &Skips,
        input: &StepInput,
        graph: &mut StepGraph,
    ) -> Result<StepOutput, NetworkError> {
        check_input(input)?;
        let device = graph.device().clone();
        let n = input.pos_star.len();
        let fluid = graph.add_set(input.pos_star.to_vec());
        let boundary = graph.add_set(input.boundary.to_vec());
        let feats = with_ones(input.vel_star.clone());

        let mut work = Work::default();
        let st_fluid = graph.cconv(&self.conv0_fluid.config, fluid, fluid)?;
        work.cconv(&self.conv0_fluid.config, &st_fluid, n);
        let obstacle = if input.boundary.is_empty() && skips.empty_boundary {
            // A sum over no neighbours: the bias alone.
            bias_rows(&self.conv0_obstacle, n, &device)
        } else {
            let st_box = graph.cconv(&self.conv0_obstacle.config, boundary, fluid)?;
            work.cconv(&self.conv0_obstacle.config, &st_box, n);
            let bf = boundary_feature_tensor(cfg, input.normals, &device);
            self.conv0_obstacle.forward(bf, &st_box)
        };
        let mut prev = Tensor::cat(
            vec![obstacle, self.conv0_fluid.forward(feats.clone(), &st_fluid), self.dense0_fluid.forward(feats)],
            1,
        );
        for (conv, dense) in self.convs.iter().zip(&self.denses) {
            let x = burn::tensor::activation::relu(prev.clone());
            let st = graph.cconv(&conv.config, fluid, fluid)?;
            work.cconv(&conv.config, &st, n);
            let mut out = conv.forward(x.clone(), &st) + dense.forward(x);
            if out.dims()[1] == prev.dims()[1] {
                out = out + prev;
            }
            prev = out;
        }
        let correction = scale_output(cfg, prev, &[0, 1, 2]);
        let counts = graph.counts(fluid, fluid, cfg.radii[0], false)?;
        Ok(StepOutput {
            correction,
            fluid_neighbors: counts.into_iter().map(|c| c as u32).collect(),
            level_counts: vec![n],
            levels_used: 1,
            boundary_kept: input.boundary.len(),
            timings: graph.timings,
            work,
            next_history: None,
        })
    }
}

/// `[n, Cout]` rows of a conv's bias (zeros without bias).
pub(crate) fn bias_rows(conv: &CConv, n: usize, device: &Device) -> Tensor<2> {
    match &conv.bias {
        Some(b) => b.val().unsqueeze::<2>().expand([n as i64, -1]),
        None => Tensor::zeros([n, conv.config.out_channels], device),
    }
}
