//! The graph network simulator (GNS; Sanchez-Gonzalez et al., ICML 2020), the `gns` variant: the
//! paper's main competitor, on the same trainer, data and integrator as the CConv networks.
//!
//! Encode: every fluid particle and every wall particle within reach is a node with the last C
//! normalised velocities (walls: zero), the gravity vector (`use_acc`, in units of 9.81 m/s²) and
//! a learned embedding of its type (fluid, wall); every pair within the connectivity radius
//! R = `radii[0]` is a pair of directed edges with `(x_j − x_i)/R` and `|x_j − x_i|/R`. Both go
//! through MLPs to latent width L. Process: M residual message-passing steps,
//! `e_ij ← e_ij + φ_e(e_ij, h_j, h_i)`, `h_i ← h_i + φ_v(h_i, Σ_j φ_e(…)_ij)` (a node sums the
//! new messages, the residuals are added after the block). Decode: an MLP to a
//! normalised acceleration per active axis, de-normalised with the training data's statistics.
//! The update is semi-implicit Euler with `a = g + a_net`: around the shared predictor
//! `x* = x + dt·(v + dt·g)`, the correction is `Δx = dt²·a_net`.
//!
//! The graph is built at the step's start `x_t`, as GNS does (the other variants look at x*).
//! There is no momentum guarantee: `Σ Δx` is whatever the decoder outputs.

pub mod features;
pub mod mlp;
pub mod normalisation;

use burn::nn::{Embedding, EmbeddingConfig};
use burn::prelude::*;
use burn::tensor::{IndexingUpdateOp, TensorData};

use crate::conv::device_stencil::int_tensor;
use crate::device::host_f32;
use crate::graph::StepGraph;
use crate::neighbors::Point;
use crate::network::config::{GnsConfig, NetworkConfig};
use crate::network::input::{check_input, NetworkError, StepInput, StepOutput};
use crate::network::skips::Skips;
use crate::network::work::Work;
use features::{edges, walls_within};
use mlp::{Mlp, MlpConfig};
pub use normalisation::{Normalisation, Statistics, StatisticsSums};

/// Node types, as rows of the type embedding.
const FLUID: u32 = 0;
const WALL: u32 = 1;
/// Gravity enters the node features in units of this, m/s².
const GRAVITY_UNIT: f32 = 9.81;

/// One message-passing step: the edge and the node MLP.
#[derive(Module, Debug)]
pub struct MessagePassing {
    pub edge: Mlp,
    pub node: Mlp,
}

/// The GNS layers and its normalisation statistics.
#[derive(Module, Debug)]
pub struct GnsNet {
    pub types: Embedding,
    pub node_encoder: Mlp,
    pub edge_encoder: Mlp,
    pub processor: Vec<MessagePassing>,
    pub decoder: Mlp,
    pub normalisation: Normalisation,
}

/// The shapes of every MLP of a GNS of `cfg`: node encoder, edge encoder, per step (edge, node),
/// decoder.
pub struct GnsShapes {
    pub node_encoder: MlpConfig,
    pub edge_encoder: MlpConfig,
    pub edge: MlpConfig,
    pub node: MlpConfig,
    pub decoder: MlpConfig,
}

impl GnsShapes {
    pub fn new(cfg: &NetworkConfig) -> Self {
        let g = cfg.gns();
        let dims = cfg.active_axes().len();
        let node_in = g.velocities * dims + if cfg.use_acc { dims } else { 0 } + g.type_embedding;
        let mlp = |input: usize, output: usize, layer_norm: bool| MlpConfig {
            input,
            width: g.latent,
            hidden: g.hidden_layers,
            output,
            layer_norm,
        };
        let l = g.latent;
        GnsShapes {
            node_encoder: mlp(node_in, l, true),
            edge_encoder: mlp(dims + 1, l, true),
            edge: mlp(3 * l, l, true),
            node: mlp(2 * l, l, true),
            decoder: mlp(l, dims, false),
        }
    }

    /// Trainable parameters: the type embedding and every MLP (the normalisation statistics
    /// are not counted: they are not trained).
    pub fn num_trainable(&self, g: &GnsConfig) -> usize {
        2 * g.type_embedding
            + self.node_encoder.num_params()
            + self.edge_encoder.num_params()
            + g.message_passing * (self.edge.num_params() + self.node.num_params())
            + self.decoder.num_params()
    }
}

/// The graph of one GNS step: node features before the type embedding, node types, edges.
pub struct GnsGraph {
    /// `[V, C·dims (+ dims)]`: normalised velocities, current first (then gravity with
    /// `use_acc`); fluid nodes first.
    pub features: Tensor<2>,
    /// `[V]` type of each node (0 fluid, 1 wall).
    pub types: Vec<u32>,
    pub edges: features::Edges,
}

impl GnsGraph {
    /// Multiply-adds of the MLPs on this graph (`n` fluid nodes decoded); the edges it visits.
    fn work(&self, cfg: &NetworkConfig, n: usize) -> Work {
        let s = GnsShapes::new(cfg);
        let g = cfg.gns();
        let macs = |m: &MlpConfig| {
            (m.input * m.width + m.width * m.width * m.hidden.saturating_sub(1) + m.width * m.output) as u64
        };
        let (v, e, l2) = (self.types.len() as u64, self.edges.len() as u64, (g.latent * g.latent) as u64);
        // The sender and receiver parts of the edge MLP's first layer run per node.
        let per_edge = macs(&s.edge) - 2 * l2;
        let per_node = 2 * l2 + macs(&s.node);
        let steps = if e > 0 { g.message_passing as u64 * (e * per_edge + v * per_node) } else { 0 };
        Work {
            edges: e,
            gemm_macs: v * macs(&s.node_encoder) + e * macs(&s.edge_encoder) + steps + n as u64 * macs(&s.decoder),
            edge_macs: 0,
        }
    }
}

impl GnsNet {
    /// Encode, process, decode: `[V, dims]` normalised accelerations of every node of `graph`.
    pub fn process(&self, graph: &GnsGraph, device: &Device) -> Tensor<2> {
        let v = graph.types.len();
        let emb = self.types.weight.val().select(0, int_tensor(&graph.types, device));
        let mut h = self.node_encoder.forward(Tensor::cat(vec![graph.features.clone(), emb], 1));
        let e = &graph.edges;
        let ne = e.len();
        if ne == 0 {
            // No edges: every message is zero.
            for step in &self.processor {
                let [_, l] = h.dims();
                let zero = Tensor::<2>::zeros([v, l], device);
                h = h.clone() + step.node.forward_parts(vec![(h, None), (zero, None)]);
            }
            return self.decoder.forward(h);
        }
        let senders = int_tensor(&e.senders, device);
        let receivers = int_tensor(&e.receivers, device);
        let width = e.features.len() / ne;
        let feats = Tensor::<2>::from_data(TensorData::new(e.features.clone(), [ne, width]), device);
        let mut lat = self.edge_encoder.forward(feats);
        for step in &self.processor {
            let upd = step.edge.forward_parts(vec![
                (lat.clone(), None),
                (h.clone(), Some(senders.clone())),
                (h.clone(), Some(receivers.clone())),
            ]);
            // The nodes sum the edges' new messages (GNS, jraph's GraphNetwork); the residual
            // sums come after the block.
            let [_, l] = upd.dims();
            let sum = Tensor::<2>::zeros([v, l], device).select_assign(
                0,
                receivers.clone(),
                upd.clone(),
                IndexingUpdateOp::Add,
            );
            lat = lat + upd;
            h = h.clone() + step.node.forward_parts(vec![(h, None), (sum, None)]);
        }
        self.decoder.forward(h)
    }

    /// A randomly initialised network with statistics mean 0, std 1 (the trainer sets the
    /// training data's before the first step).
    pub fn init(cfg: &NetworkConfig, device: &Device) -> Self {
        let g = cfg.gns();
        let s = GnsShapes::new(cfg);
        GnsNet {
            types: EmbeddingConfig::new(2, g.type_embedding).init(device),
            node_encoder: s.node_encoder.init(device),
            edge_encoder: s.edge_encoder.init(device),
            processor: (0..g.message_passing)
                .map(|_| MessagePassing { edge: s.edge.init(device), node: s.node.init(device) })
                .collect(),
            decoder: s.decoder.init(device),
            normalisation: Normalisation::new(&Statistics::default(), device),
        }
    }

    /// Sets the normalisation statistics.
    pub fn set_statistics(&mut self, s: &Statistics) {
        let device = self.normalisation.velocity_mean.val().device();
        self.normalisation = Normalisation::new(s, &device);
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
        let g = cfg.gns();
        let device = graph.device().clone();
        let axes = cfg.active_axes();
        let dims = axes.len();
        let n = input.pos_star.len();
        let radius = cfg.radii[0];

        // The step's start x_t and velocity v_t, from the predicted state.
        let vel_star_host: Vec<f32> = host_f32(input.vel_star.clone().detach());
        let pos: Vec<Point> = input
            .pos_star
            .iter()
            .zip(vel_star_host.chunks_exact(3))
            .map(|(p, v)| cfg.integrator.position_before(p, &[v[0], v[1], v[2]], cfg.dt, input.gravity))
            .collect();
        let dt_g: Vec<f32> = input.gravity.iter().map(|a| cfg.dt * a).collect();
        let vel = input.vel_star.clone() - Tensor::<2>::from_data(TensorData::new(dt_g, [1, 3]), &device);

        // Nodes: the fluid, then the walls within M·R of it (all of them without the skip).
        let walls: Vec<u32> = if skips.unused_rows {
            walls_within(&pos, input.boundary, g.message_passing as f32 * radius, axes)
        } else {
            (0..input.boundary.len() as u32).collect()
        };
        let k = walls.len();
        let mut nodes = pos.clone();
        nodes.extend(walls.iter().map(|&w| input.boundary[w as usize]));
        let set = graph.add_set(nodes);
        let list = graph.neighbors(set, set, radius, false)?;
        let e = edges(&list, radius, axes);

        // Node features: C velocities (current first), gravity; then the type.
        let history = (g.velocities > 1).then(|| match &input.history {
            Some(h) => h.clone(),
            // A rollout without past frames: every past velocity is the current one.
            None => vel.clone().repeat_dim(1, g.velocities - 1),
        });
        let vel_all = match &history {
            Some(h) => Tensor::cat(vec![vel.clone(), h.clone()], 1),
            None => vel.clone(),
        };
        let active = int_tensor(&axes.iter().map(|&a| a as u32).collect::<Vec<_>>(), &device);
        let fluid_vel: Vec<Tensor<2>> = (0..g.velocities)
            .map(|c| {
                let v = vel_all.clone().slice([0..n, 3 * c..3 * c + 3]);
                self.normalisation.velocities(v).select(1, active.clone())
            })
            .collect();
        let mut features = Tensor::cat(fluid_vel, 1);
        let mut types = vec![FLUID; n];
        if k > 0 {
            let still = self.normalisation.velocities(Tensor::zeros([1, 3], &device)).select(1, active.clone());
            let wall = still.repeat_dim(0, k).repeat_dim(1, g.velocities);
            features = Tensor::cat(vec![features, wall], 0);
            types.extend(std::iter::repeat_n(WALL, k));
        }
        if cfg.use_acc {
            let grav: Vec<f32> = axes.iter().map(|&a| input.gravity[a] / GRAVITY_UNIT).collect();
            let grav = Tensor::<2>::from_data(TensorData::new(grav, [1, dims]), &device).repeat_dim(0, n + k);
            features = Tensor::cat(vec![features, grav], 1);
        }
        let graph_in = GnsGraph { features, types, edges: e };
        let work = graph_in.work(cfg, n);
        let out = self.process(&graph_in, &device).slice([0..n]);

        // [N, dims] normalised accelerations → [N, 3] m/s² → Δx = dt²·a.
        let mut spread = vec![0.0f32; dims * 3];
        for (c, &a) in axes.iter().enumerate() {
            spread[c * 3 + a] = 1.0;
        }
        let spread = Tensor::<2>::from_data(TensorData::new(spread, [dims, 3]), &device);
        let acc = self.normalisation.acceleration(out.matmul(spread));
        let mask: Vec<f32> = (0..3).map(|a| if axes.contains(&a) { 1.0 } else { 0.0 }).collect();
        let mask = Tensor::<2>::from_data(TensorData::new(mask, [1, 3]), &device);
        let correction = (acc * mask).mul_scalar(cfg.dt * cfg.dt);

        let next_history = history.map(|h| {
            if g.velocities == 2 {
                vel.clone()
            } else {
                Tensor::cat(vec![vel.clone(), h.slice([0..n, 0..3 * (g.velocities - 2)])], 1)
            }
        });
        // The loss weights' neighbour counts at x*, as for the other variants.
        let star = graph.add_set(input.pos_star.to_vec());
        let fluid_neighbors = graph.counts(star, star, cfg.radii[0], false)?.into_iter().map(|c| c as u32).collect();
        Ok(StepOutput {
            correction,
            fluid_neighbors,
            level_counts: vec![n + k],
            levels_used: 1,
            boundary_kept: k,
            timings: graph.timings,
            work,
            next_history,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{Network, Preset};
    use crate::simulator::{host_points, tensor_points};
    use crate::testing::{rng, uniform};
    use burn::module::{Module, Param};
    use rand::Rng;

    #[allow(deprecated)]
    fn dev() -> Device {
        Device::ndarray()
    }

    /// A small GNS (latent 16, 3 message-passing steps, 3 velocities) of the 2D preset.
    fn small(preset: Preset) -> NetworkConfig {
        let mut cfg = NetworkConfig::preset(preset);
        cfg.gns =
            Some(GnsConfig { latent: 16, hidden_layers: 2, message_passing: 3, velocities: 3, type_embedding: 4 });
        cfg
    }

    /// 2D: `n` fluid particles in a 0.05 m square (about 6 neighbours within R = 0.0125), random
    /// velocities and history, and a floor of wall particles under them.
    struct Scene2d {
        pos_star: Vec<Point>,
        vel_star: Vec<Point>,
        history: Vec<f32>,
        walls: Vec<Point>,
    }

    fn scene2d(n: usize, velocities: usize, seed: u64) -> Scene2d {
        let mut r = rng(seed);
        let pos_star = uniform(&mut r, n, 2, 0.05);
        let mut v = || [r.gen_range(-0.5..0.5), r.gen_range(-0.5..0.5), 0.0];
        let vel_star = (0..n).map(|_| v()).collect();
        let history = (0..n * 3 * (velocities - 1))
            .map(|k| if k % 3 == 2 { 0.0 } else { 0.3 * ((k * 7 % 11) as f32 / 11.0 - 0.5) })
            .collect();
        let walls = (0..30).map(|i| [i as f32 * 0.003 - 0.02, -0.004, 0.0]).collect();
        Scene2d { pos_star, vel_star, history, walls }
    }

    fn step(net: &Network, s: &Scene2d, with_history: bool) -> (Vec<Point>, Option<Vec<f32>>) {
        let d = net.device();
        let c = net.config.gns().velocities;
        let normals = vec![[0.0, 1.0, 0.0]; s.walls.len()];
        let input = StepInput {
            pos_star: &s.pos_star,
            vel_star: tensor_points(&s.vel_star, &d),
            boundary: &s.walls,
            normals: &normals,
            gravity: net.config.gravity,
            history: with_history
                .then(|| Tensor::from_data(TensorData::new(s.history.clone(), [s.pos_star.len(), 3 * (c - 1)]), &d)),
            frame: None,
        };
        let out = net.correction(&input, &mut StepGraph::new(&d)).unwrap();
        (host_points(out.correction), out.next_history.map(host_f32))
    }

    fn max_abs(a: &[Point]) -> f32 {
        a.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()))
    }

    fn max_diff(a: &[Point], b: &[Point]) -> f32 {
        a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    /// Our count equals LagrangeBench's GNS (lagrangebench 0.0.1, `scripts/gns_param_count.py`
    /// with `--mlp-layers 3 --types 2`, latent 128, 10 steps, embedding 16, 5 velocities): 2D
    /// with the gravity feature (`--force`) 1,591,458; 3D without it 1,592,099. The module holds
    /// 12 more numbers, the normalisation statistics, which are not trained.
    #[test]
    fn gns_parameter_count_matches_lagrangebench() {
        for (preset, lagrangebench) in [(Preset::Gns2d, 1_591_458), (Preset::Gns3d, 1_592_099)] {
            let cfg = NetworkConfig::preset(preset);
            assert_eq!(GnsShapes::new(&cfg).num_trainable(&cfg.gns()), lagrangebench, "{preset:?}");
            assert_eq!(Network::init(&cfg, &dev()).num_params(), lagrangebench + 12, "{preset:?}");
        }
    }

    /// Moving every particle and wall by one vector changes nothing (to 1e-4 of max |Δx|: the
    /// positions are f32 and the step start is recovered from x*), and reordering the fluid
    /// reorders the result (to 1e-5).
    #[test]
    fn gns_step_is_translation_invariant_and_permutation_equivariant() {
        let d = dev();
        let cfg = small(Preset::Gns2d);
        let net = Network::init_seeded(&cfg, &d, 3);
        let s = scene2d(60, 3, 1);
        let (a, _) = step(&net, &s, true);
        let scale = max_abs(&a);
        assert!(scale > 0.0);
        let shift = [0.7f32, -0.3, 0.0];
        let mv = |p: &[Point]| p.iter().map(|q| [q[0] + shift[0], q[1] + shift[1], q[2]]).collect::<Vec<_>>();
        let moved = Scene2d { pos_star: mv(&s.pos_star), walls: mv(&s.walls), ..scene2d(60, 3, 1) };
        let (b, _) = step(&net, &moved, true);
        assert!(max_diff(&a, &b) <= 1e-4 * scale, "translation changed Δx by {} (scale {scale})", max_diff(&a, &b));

        let n = s.pos_star.len();
        let perm: Vec<usize> = (0..n).map(|i| (i * 7 + 3) % n).collect();
        let width = 3 * 2;
        let permuted = Scene2d {
            pos_star: perm.iter().map(|&i| s.pos_star[i]).collect(),
            vel_star: perm.iter().map(|&i| s.vel_star[i]).collect(),
            history: perm.iter().flat_map(|&i| s.history[i * width..(i + 1) * width].to_vec()).collect(),
            walls: s.walls.clone(),
        };
        let (c, _) = step(&net, &permuted, true);
        for (k, &i) in perm.iter().enumerate() {
            for ax in 0..3 {
                assert!((c[k][ax] - a[i][ax]).abs() <= 1e-5 * scale, "permutation changed particle {i}");
            }
        }
    }

    /// The history shifts by one velocity per step (the step's v_t = v* − dt·g first), and a
    /// step without one is the step with every past velocity equal to v_t.
    #[test]
    fn gns_history_shifts_and_defaults_to_the_current_velocity() {
        let d = dev();
        let cfg = small(Preset::Gns2d);
        let net = Network::init_seeded(&cfg, &d, 4);
        let mut s = scene2d(40, 3, 2);
        let (_, next) = step(&net, &s, true);
        let next = next.expect("3 velocities keep 2");
        let g = cfg.gravity;
        for i in 0..s.pos_star.len() {
            for a in 0..3 {
                let v = s.vel_star[i][a] - cfg.dt * g[a];
                assert!((next[i * 6 + a] - v).abs() < 1e-6, "v_t first");
                assert_eq!(next[i * 6 + 3 + a], s.history[i * 6 + a], "then the previous first velocity");
            }
        }
        let (without, _) = step(&net, &s, false);
        s.history = (0..s.pos_star.len())
            .flat_map(|i| {
                let v: Vec<f32> = (0..3).map(|a| s.vel_star[i][a] - cfg.dt * g[a]).collect();
                [v.clone(), v].concat()
            })
            .collect();
        let (still, _) = step(&net, &s, true);
        assert!(max_diff(&without, &still) <= 1e-6 * max_abs(&still));
    }

    /// Leaving out the walls beyond M·R of the fluid (the unused-rows skip) is exact, and it
    /// drops walls on this scene.
    #[test]
    fn gns_far_walls_skip_is_exact() {
        let d = dev();
        let mut net = Network::init_seeded(&small(Preset::Gns2d), &d, 5);
        let mut s = scene2d(50, 3, 3);
        s.walls.extend((0..40).map(|i| [0.3 + 0.003 * i as f32, 0.02, 0.0]));
        let reach = 3.0 * 0.0125;
        assert!(walls_within(&s.pos_star, &s.walls, reach, &[0, 1]).len() < s.walls.len());
        let (kept, _) = step(&net, &s, true);
        net.skips = Skips::none();
        let (all, _) = step(&net, &s, true);
        assert!(max_diff(&kept, &all) <= 1e-6 * max_abs(&all), "{}", max_diff(&kept, &all));
    }

    /// Autodiff gradients of `Σ R ⊙ a` (a = Δx/dt², R random) with respect to the velocity
    /// history and to the edge encoder's first weight match central differences (f32 network,
    /// the loss summed in f64, step 1e-2: within 1 % of the largest gradient probed). The
    /// history is probed rather than v*, which also moves the step start x_t = x* − dt·v* and
    /// with it the graph, a path no variant differentiates (positions are host data).
    #[test]
    fn gns_gradients_match_finite_differences() {
        let ad = dev().autodiff();
        let cfg = small(Preset::Gns2d);
        let net = Network::init_seeded(&cfg, &ad, 6);
        let s = scene2d(30, 3, 4);
        let n = s.pos_star.len();
        let normals = vec![[0.0, 1.0, 0.0]; s.walls.len()];
        let mut r = rng(7);
        let weights: Vec<f32> = (0..n * 3).map(|_| r.gen_range(-1.0..1.0)).collect();
        let acc_of = |net: &Network, history: Tensor<2>| -> Tensor<2> {
            let d = history.device();
            let input = StepInput {
                pos_star: &s.pos_star,
                vel_star: tensor_points(&s.vel_star, &d),
                boundary: &s.walls,
                normals: &normals,
                gravity: net.config.gravity,
                history: Some(history),
                frame: None,
            };
            net.correction(&input, &mut StepGraph::new(&d)).unwrap().correction.div_scalar(cfg.dt * cfg.dt)
        };
        let history = |h: &[f32], d: &Device| Tensor::<2>::from_data(TensorData::new(h.to_vec(), [n, 6]), d);
        let tracked = history(&s.history, &ad).require_grad();
        let r_t = Tensor::<2>::from_data(TensorData::new(weights.clone(), [n, 3]), &ad);
        let grads = (acc_of(&net, tracked.clone()) * r_t).sum().backward();
        let g_hist = host_f32(tracked.grad(&grads).unwrap());
        let g_w = host_f32(net.gns.as_ref().unwrap().edge_encoder.layers[0].weight.grad(&grads).unwrap());

        let plain = net.valid();
        let value = |net: &Network, h: &[f32]| -> f64 {
            let a = host_f32(acc_of(net, history(h, &net.device())));
            a.iter().zip(&weights).map(|(x, w)| *x as f64 * *w as f64).sum()
        };
        let eps = 1e-2f32;
        let mut pairs = Vec::new();
        for k in [0, 7, 31, 44, 58, 100, 151] {
            let mut plus = s.history.clone();
            plus[k] += eps;
            let mut minus = s.history.clone();
            minus[k] -= eps;
            pairs.push((g_hist[k] as f64, (value(&plain, &plus) - value(&plain, &minus)) / (2.0 * eps as f64)));
        }
        let w = plain.gns.as_ref().unwrap().edge_encoder.layers[0].weight.val();
        let [rows, cols] = w.dims();
        let wv = host_f32(w.clone());
        for k in [1, 5, cols + 3, 2 * cols + 9] {
            let with = |delta: f32| {
                let mut v = wv.clone();
                v[k] += delta;
                let mut net = plain.clone();
                net.gns.as_mut().unwrap().edge_encoder.layers[0].weight =
                    Param::from_tensor(Tensor::from_data(TensorData::new(v, [rows, cols]), &w.device()));
                value(&net, &s.history)
            };
            pairs.push((g_w[k] as f64, (with(eps) - with(-eps)) / (2.0 * eps as f64)));
        }
        let scale = pairs.iter().fold(0.0f64, |m, (_, f)| m.max(f.abs()));
        assert!(scale > 0.0 && pairs.iter().filter(|(a, _)| *a != 0.0).count() >= 6, "{pairs:?}");
        let worst = pairs.iter().fold(0.0f64, |m, (a, f)| m.max((a - f).abs() / scale));
        assert!(worst < 0.01, "autodiff vs differences (worst {worst}): {pairs:?}");
    }

    /// GNS is not built to conserve momentum: on a weightless scene without walls its Δx does
    /// not sum to zero (|Σ Δx| / Σ |Δx| above 1e-3 per axis for random weights), where the ASCC's
    /// is below 1e-6 (network tests).
    #[test]
    fn gns_does_not_conserve_momentum() {
        let d = dev();
        let mut cfg = small(Preset::Gns2d);
        cfg.gravity = [0.0; 3];
        let net = Network::init_seeded(&cfg, &d, 8);
        let mut s = scene2d(80, 3, 5);
        s.walls.clear();
        let (dx, _) = step(&net, &s, true);
        for a in 0..2 {
            let sum: f64 = dx.iter().map(|p| p[a] as f64).sum();
            let abs: f64 = dx.iter().map(|p| (p[a] as f64).abs()).sum();
            assert!(sum.abs() / abs > 1e-3, "axis {a}: ratio {}", sum.abs() / abs);
        }
    }

    /// A lone particle (no edges) and a 3D scene step without error; the z of a 2D step is 0.
    #[test]
    fn gns_steps_without_edges_and_in_3d() {
        let d = dev();
        let net = Network::init_seeded(&small(Preset::Gns2d), &d, 9);
        let lone = Scene2d {
            pos_star: vec![[0.0, 0.5, 0.0]],
            vel_star: vec![[0.1, 0.0, 0.0]],
            history: vec![0.0; 6],
            walls: vec![],
        };
        let (dx, _) = step(&net, &lone, true);
        assert!(dx[0][0].is_finite() && dx[0][2] == 0.0);
        let net3 = Network::init_seeded(&small(Preset::Gns3d), &d, 10);
        let mut r = rng(11);
        let pos = uniform(&mut r, 50, 3, 0.3);
        let vel: Vec<Point> = (0..50).map(|_| [r.gen_range(-1.0..1.0), 0.0, r.gen_range(-1.0..1.0)]).collect();
        let input = StepInput {
            pos_star: &pos,
            vel_star: tensor_points(&vel, &d),
            boundary: &[],
            normals: &[],
            gravity: [0.0, -9.81, 0.0],
            history: None,
            frame: None,
        };
        let out = net3.correction(&input, &mut StepGraph::new(&d)).unwrap();
        let dx = host_points(out.correction);
        assert!(dx.iter().flatten().all(|v| v.is_finite()) && max_abs(&dx) > 0.0);
        assert!(out.work.edges > 0 && out.work.gemm_macs > 0);
        let _ = net3.num_params();
    }
}
