//! Our GNS against LagrangeBench's (the reference model of the field's benchmark): the fixture
//! `tests/fixtures/gns/lagrangebench_forward.*` holds LagrangeBench's own forward pass (JAX/Haiku,
//! float32) with random weights on a random 2D graph of 34 nodes and 124 edges
//! (`scripts/gns_lagrangebench_fixture.py`). Loaded into our `GnsNet` under a name map — the
//! only change is the order of the edge MLP's input, which is `[sender, receiver, edge]` there
//! and `[edge, sender, receiver]` here — our encode-process-decode gives its accelerations.

mod common;

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use common::Fixture;
use dmcf_core::network::gns::features::Edges;
use dmcf_core::network::gns::mlp::Mlp;
use dmcf_core::network::gns::GnsGraph;
use dmcf_core::network::{GnsConfig, NetworkConfig, Preset};
use dmcf_core::Network;

fn tensor<const D: usize>(fx: &Fixture, name: &str, dev: &Device) -> Tensor<D> {
    let (shape, v) = fx.f32(name);
    Tensor::from_data(TensorData::new(v, shape), dev)
}

/// Haiku's `prefix/~/linear_k` and `layer_norm_name` into `mlp`; `first_rows` reorders the first
/// layer's input rows (None: as stored).
fn load_mlp(fx: &Fixture, mlp: &mut Mlp, prefix: &str, norm: Option<&str>, first_rows: Option<&[usize]>, dev: &Device) {
    for (k, layer) in mlp.layers.iter_mut().enumerate() {
        let mut w: Tensor<2> = tensor(fx, &format!("param/{prefix}/~/linear_{k}/w"), dev);
        if let (0, Some(order)) = (k, first_rows) {
            let idx = Tensor::<1, Int>::from_data(
                TensorData::new(order.iter().map(|&i| i as i64).collect::<Vec<_>>(), [order.len()]),
                dev,
            );
            w = w.select(0, idx);
        }
        let b: Tensor<1> = tensor(fx, &format!("param/{prefix}/~/linear_{k}/b"), dev);
        assert_eq!(w.dims(), layer.weight.val().dims(), "{prefix} linear_{k}");
        *layer = Linear { weight: Param::from_tensor(w), bias: Some(Param::from_tensor(b)) };
    }
    if let (Some(name), Some(n)) = (norm, mlp.norm.as_mut()) {
        let gamma: Tensor<1> = tensor(fx, &format!("param/{name}/scale"), dev);
        let beta: Tensor<1> = tensor(fx, &format!("param/{name}/offset"), dev);
        n.gamma = Param::from_tensor(gamma);
        n.beta = Some(Param::from_tensor(beta));
    }
}

#[test]
fn gns_forward_equals_lagrangebench() {
    let fx = Fixture::open("gns/lagrangebench_forward.safetensors");
    #[allow(deprecated)]
    let dev = Device::ndarray();
    let mut cfg = NetworkConfig::preset(Preset::Gns2d);
    let (latent, steps) = (32, 3);
    cfg.gns = Some(GnsConfig { latent, hidden_layers: 2, message_passing: steps, velocities: 5, type_embedding: 16 });
    cfg.validate().unwrap();
    let mut net = Network::init_seeded(&cfg, &dev, 0);
    let gns = net.gns.as_mut().unwrap();
    gns.types.weight = Param::from_tensor(tensor(&fx, "param/gns/~/embed/embeddings", &dev));
    load_mlp(&fx, &mut gns.node_encoder, "gns/~_encoder/MLP", Some("gns/~_encoder/layer_norm"), None, &dev);
    load_mlp(&fx, &mut gns.edge_encoder, "gns/~_encoder/MLP_1", Some("gns/~_encoder/layer_norm_1"), None, &dev);
    // Ours reads [edge, sender, receiver]: rows 2L..3L of LagrangeBench's weight, then 0..2L.
    let edge_rows: Vec<usize> = (2 * latent..3 * latent).chain(0..2 * latent).collect();
    let suffix = |k: usize| if k == 0 { String::new() } else { format!("_{k}") };
    for (s, block) in gns.processor.iter_mut().enumerate() {
        let (e, n) = (2 * s, 2 * s + 1);
        let (me, ne) =
            (format!("gns/~_processor/MLP{}", suffix(e)), format!("gns/~_processor/layer_norm{}", suffix(e)));
        load_mlp(&fx, &mut block.edge, &me, Some(&ne), Some(&edge_rows), &dev);
        let (mn, nn) =
            (format!("gns/~_processor/MLP{}", suffix(n)), format!("gns/~_processor/layer_norm{}", suffix(n)));
        load_mlp(&fx, &mut block.node, &mn, Some(&nn), None, &dev);
    }
    load_mlp(&fx, &mut gns.decoder, "gns/~_decoder/MLP", None, None, &dev);

    // Every tensor of the fixture's model was placed (and nothing of ours left unset).
    let params = fx.names().iter().filter(|n| n.starts_with("param/")).count();
    // The embedding; w, b of 3 linear layers and scale, offset of a LayerNorm per encoder and per
    // block of each step; the decoder's 3 linear layers.
    assert_eq!(params, 1 + 2 * 8 + steps * 2 * 8 + 6, "fixture tensors");

    let (shape, nodes) = fx.f32("graph/nodes");
    let (eshape, edge_features) = fx.f32("graph/edges");
    assert_eq!(eshape[1], 3);
    let graph = GnsGraph {
        features: Tensor::from_data(TensorData::new(nodes, shape.clone()), &dev),
        types: fx.i64("graph/types").iter().map(|&t| t as u32).collect(),
        edges: Edges {
            senders: fx.i64("graph/senders").iter().map(|&t| t as u32).collect(),
            receivers: fx.i64("graph/receivers").iter().map(|&t| t as u32).collect(),
            features: edge_features,
        },
    };
    let ours = dmcf_core::device::host_f32(gns.process(&graph, &dev));
    let (ashape, want) = fx.f32("acc");
    assert_eq!(ashape, [shape[0], 2]);
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let err = ours.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    // float32 through 2 + 2·3 + 1 MLPs of 3 layers with LayerNorms, summed in another order.
    eprintln!("max |ours − LagrangeBench| = {err:.2e} (max |acc| {scale:.3})");
    // About 4× the measured difference (docs/models.md, *GNS*).
    assert!(err <= 2e-6 * scale, "max |ours − LagrangeBench| = {err} (max |acc| {scale})");
}
