//! The networks: the hierarchical ASCC network of DMCF ([`hierarchy`], variants `ascc` and
//! `nosym`), DeepLagrangianFluids' CConv network ([`dlf`], variant `cconv`) and the graph network
//! simulator ([`gns`], variant `gns`), behind one [`Network`] module configured by
//! [`NetworkConfig`].

pub mod average;
pub mod config;
pub mod dlf;
pub mod frame;
pub mod gns;
pub mod hierarchy;
pub mod import;
pub mod input;
pub mod receptive;
pub mod rotation;
pub mod skips;
pub mod work;

use burn::prelude::*;
use burn::tensor::TensorData;

pub use config::{BoundaryFeatures, GnsConfig, NetworkConfig, NetworkConfigError, Preset, Variant};
pub use input::{NetworkError, StepInput, StepOutput};
pub use rotation::WeightlessFrame;
pub use skips::Skips;

use crate::graph::StepGraph;
use crate::neighbors::{FinderKind, Point};
use dlf::DlfNet;
use gns::GnsNet;
use hierarchy::HierNet;

/// One of the networks, with its config.
#[derive(Module, Debug)]
pub struct Network {
    pub dlf: Option<DlfNet>,
    pub hier: Option<HierNet>,
    pub gns: Option<GnsNet>,
    #[module(skip)]
    pub config: NetworkConfig,
    /// Work left out where the scene cannot use it (all on by default; exact).
    #[module(skip)]
    pub skips: Skips,
    /// Evaluate stencils over more than this many queries chunk by chunk (bounded edge memory
    /// for very large scenes, inference only; see [`StepGraph::chunk_rows`]). `None`: whole.
    #[module(skip)]
    pub chunk_rows: Option<usize>,
    /// Candidate finder of the neighbour searches (identical lists; benchmarks compare them).
    #[module(skip)]
    pub finder: FinderKind,
}

/// Burn's random generator is one per device and process: initialisations hold this lock so
/// that a seeded one is not interleaved with another thread's draws.
static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Network {
    /// A randomly initialised network (CConv kernels U(−0.05, 0.05), zero biases; Burn's
    /// default initialisation for the denses), from the device's random generator.
    pub fn init(config: &NetworkConfig, device: &Device) -> Self {
        let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        Self::init_unlocked(config, device)
    }

    /// [`Network::init`] with the device's generator seeded with `seed` first: the same seed
    /// gives the same weights, whatever other threads initialise meanwhile.
    pub fn init_seeded(config: &NetworkConfig, device: &Device, seed: u64) -> Self {
        let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        device.seed(seed);
        Self::init_unlocked(config, device)
    }

    fn init_unlocked(config: &NetworkConfig, device: &Device) -> Self {
        let (dlf, hier, gns) = match config.variant {
            Variant::Cconv => (Some(DlfNet::init(config, device)), None, None),
            Variant::Ascc | Variant::Nosym => (None, Some(HierNet::init(config, device)), None),
            Variant::Gns => (None, None, Some(GnsNet::init(config, device))),
        };
        let net = Network {
            dlf,
            hier,
            gns,
            config: config.clone(),
            skips: Skips::default(),
            chunk_rows: None,
            finder: FinderKind::Auto,
        };
        // Burn draws `Linear` parameters lazily, on first use, from whatever the device's
        // generator holds then (and on the device the module lives on by then). Drawn here,
        // under the lock, the seed alone fixes the weights, and a network initialised on the
        // CPU and forked to another backend carries the CPU's weights.
        let _ = net.clone().into_record();
        net
    }

    /// The device the parameters live on, without autodiff (a network is on one device;
    /// rollouts of it run there). NdArray for a network without parameters.
    #[allow(deprecated)]
    pub fn device(&self) -> Device {
        self.devices().into_iter().next().map(|d| d.inner()).unwrap_or_else(Device::ndarray)
    }

    /// Position corrections Δx `[N, 3]` for the fluid at `(x*, v*)`.
    pub fn correction(&self, input: &StepInput, graph: &mut StepGraph) -> Result<StepOutput, NetworkError> {
        graph.reduce_flat_axes = self.skips.flat_axes;
        graph.chunk_rows = self.chunk_rows;
        graph.finder = self.finder;
        match (&self.dlf, &self.hier, &self.gns) {
            (Some(n), _, _) => n.forward(&self.config, &self.skips, input, graph),
            (None, Some(n), _) => n.forward(&self.config, &self.skips, input, graph),
            (None, None, Some(n)) => n.forward(&self.config, &self.skips, input, graph),
            (None, None, None) => Err(NetworkError::Input("the network has no layers".into())),
        }
    }
}

/// A hidden CConv of `cfg` (kernel, mapping, interpolation, window, query-point rule).
pub(crate) fn hidden_conv_config(
    cfg: &NetworkConfig,
    cin: usize,
    cout: usize,
    radius: f32,
) -> crate::cconv::CConvConfig {
    let mut c = crate::cconv::CConvConfig::new(cin, cout, radius);
    c.kernel_size = cfg.kernel_size;
    c.coordinate_mapping = cfg.coordinate_mapping;
    c.interpolation = cfg.interpolation;
    c.window = cfg.window;
    c.ignore_query_point = cfg.fluid_ignore_query_point;
    c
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

    use crate::graph::StepGraph;
    use crate::simulator::{host_points, tensor_points};
    use crate::testing::{rng, uniform};
    use burn::module::Param;
    use rand::Rng;

    /// A random liquid blob: `n` fluid particles in a 0.4 m cube, random velocities.
    fn blob(n: usize, seed: u64) -> (Vec<Point>, Vec<Point>) {
        let mut r = rng(seed);
        let pos = uniform(&mut r, n, 3, 0.4);
        let vel = (0..n).map(|_| [r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0)]).collect();
        (pos, vel)
    }

    /// `n` wall particles scattered on the plane y = −0.05 under the blob, normals up.
    fn floor(r: &mut impl Rng, n: usize) -> (Vec<Point>, Vec<Point>) {
        let wall: Vec<Point> = (0..n).map(|_| [r.gen_range(-0.1..0.5), -0.05, r.gen_range(-0.1..0.5)]).collect();
        (wall, vec![[0.0, 1.0, 0.0]; n])
    }

    fn correction(
        net: &Network,
        pos: &[Point],
        vel: &[Point],
        wall: &[Point],
        normals: &[Point],
    ) -> (Vec<Point>, usize) {
        let d = dev();
        let mut g = StepGraph::new(&d);
        let input = StepInput {
            pos_star: pos,
            vel_star: tensor_points(vel, &d),
            boundary: wall,
            normals,
            gravity: net.config.gravity,
            history: None,
            frame: None,
        };
        let out = net.correction(&input, &mut g).unwrap();
        (host_points(out.correction), g.num_lists())
    }

    fn momentum_ratio(dx: &[Point]) -> f64 {
        (0..3)
            .map(|c| {
                let s: f64 = dx.iter().map(|r| r[c] as f64).sum();
                let a: f64 = dx.iter().map(|r| (r[c] as f64).abs()).sum();
                s.abs() / a.max(1e-30)
            })
            .fold(0.0, f64::max)
    }

    /// Every skip is exact: the 2D obstacle network (rotation normalisation on, gravity −y, no
    /// walls, flat z) and DLF without walls give the same Δx with each skip on or off (1e-6 of
    /// max |Δx|, in fact bit-equal).
    #[test]
    fn skips_give_the_same_result_as_the_full_work() {
        let d = dev();
        let mut r = rng(11);
        let pos2: Vec<Point> = uniform(&mut r, 200, 2, 0.1);
        let vel2: Vec<Point> = (0..200).map(|_| [r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0), 0.0]).collect();
        let (pos3, vel3) = blob(150, 12);
        for (preset, pos, vel) in [(Preset::Obstacles2d, &pos2, &vel2), (Preset::Dlf, &pos3, &vel3)] {
            let mut net = Network::init_seeded(&NetworkConfig::preset(preset), &d, 5);
            let (full, _) = {
                net.skips = Skips::none();
                correction(&net, pos, vel, &[], &[])
            };
            let scale = full.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            let mut variants = vec![("all", Skips::default())];
            variants.extend(Skips::each_off());
            for (name, skips) in variants {
                net.skips = skips;
                let (dx, _) = correction(&net, pos, vel, &[], &[]);
                let err =
                    dx.iter().flatten().zip(full.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(err <= 1e-6 * scale, "{preset:?} with {name}: Δx differs by {err} (scale {scale})");
            }
        }
    }

    /// The unused-rows skip with walls, where it drops rows: the 3D ASCC and No-Sym networks
    /// over a wide floor (most of it beyond r0 of the fluid, all of it kept by the boundary
    /// filter) give the same Δx and the same gradients (last hidden layer, input layer, output
    /// layer) with the skip on and off, at the default output radius r0 and at 1.5 r0 (the
    /// rows the output reads are then those within 1.5 r0), and the skip leaves out more than
    /// a third of the convolutions' edges (every layer's far rows; the last layer's alone
    /// left out 8 %).
    #[test]
    fn unused_rows_skip_is_exact_with_walls() {
        let ad = dev().autodiff();
        let (pos, vel) = blob(90, 31);
        let mut r = rng(32);
        let wall: Vec<Point> = (0..600).map(|_| [r.gen_range(-0.6..1.0), -0.05, r.gen_range(-0.6..1.0)]).collect();
        let normals = vec![[0.0, 1.0, 0.0]; wall.len()];
        let r0 = NetworkConfig::preset(Preset::Liquid3d).radii[0];
        let near = wall
            .iter()
            .filter(|w| pos.iter().any(|p| (0..3).map(|k| (p[k] - w[k]).powi(2)).sum::<f32>() <= r0 * r0))
            .count();
        // The skip engages where it drops a quarter of level 0 or more.
        assert!(near > 0 && 4 * (pos.len() + near) <= 3 * (pos.len() + wall.len()), "{near} walls near the fluid");
        for (variant, output_radius) in [
            (Variant::Ascc, None),
            (Variant::Nosym, None),
            (Variant::Ascc, Some(1.5 * r0)),
            (Variant::Nosym, Some(1.5 * r0)),
        ] {
            let mut cfg = NetworkConfig::preset(Preset::Liquid3d);
            cfg.variant = variant;
            cfg.output_radius = output_radius;
            let mut net = Network::init_seeded(&cfg, &ad, 8);
            let run = |net: &Network| {
                let input = StepInput {
                    pos_star: &pos,
                    vel_star: tensor_points(&vel, &ad),
                    boundary: &wall,
                    normals: &normals,
                    gravity: net.config.gravity,
                    history: None,
                    frame: None,
                };
                let mut graph = StepGraph::new(&ad);
                let out = net.correction(&input, &mut graph).unwrap();
                let (dx, edges) = (out.correction, out.work.edges);
                let grads = (dx.clone() * dx.clone()).sum().backward();
                let h = net.hier.as_ref().unwrap();
                let g = |p: &Param<Tensor<5>>| crate::testing::values(p.grad(&grads).unwrap());
                let out =
                    h.ascc.as_ref().map_or_else(|| g(&h.out_conv.as_ref().unwrap().kernel), |a| g(&a.half_kernel));
                let last = g(&h.convs.last().unwrap().kernel);
                let parts =
                    [crate::testing::values(dx.inner()), out, last, g(&h.fluid_conv.kernel), g(&h.obs_conv.kernel)];
                (parts, edges)
            };
            net.skips = Skips { unused_rows: false, ..Skips::default() };
            let (full, full_edges) = run(&net);
            net.skips = Skips::default();
            let (skipped, skipped_edges) = run(&net);
            // Every layer leaves the far walls out, not only the last.
            assert!(
                3 * skipped_edges < 2 * full_edges,
                "{variant:?}: {skipped_edges} edges with the skip, {full_edges} without"
            );
            for (k, (a, b)) in full.iter().zip(&skipped).enumerate() {
                let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(scale > 0.0, "{variant:?} part {k}: all zero");
                let err = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                assert!(
                    err <= 1e-6 * scale,
                    "{variant:?} ({output_radius:?}) part {k}: differs by {err} (scale {scale})"
                );
            }
        }
    }

    /// The step's work tally is the convolutions' own arithmetic: for DLF on a wall-free blob,
    /// every conv's edges (its own search) and rows · K · Cin · Cout, summed.
    #[test]
    fn work_counts_every_convolution() {
        let d = dev();
        let (pos, vel) = blob(120, 41);
        let net = Network::init_seeded(&NetworkConfig::preset(Preset::Dlf), &d, 2);
        let input = StepInput {
            pos_star: &pos,
            vel_star: tensor_points(&vel, &d),
            boundary: &[],
            normals: &[],
            gravity: [0.0; 3],
            history: None,
            frame: None,
        };
        let work = net.correction(&input, &mut StepGraph::new(&d)).unwrap().work;
        let dlf = net.dlf.as_ref().unwrap();
        let (mut edges, mut gemm, mut edge_macs) = (0u64, 0u64, 0u64);
        for c in std::iter::once(&dlf.conv0_fluid).chain(&dlf.convs) {
            let c = &c.config;
            let e =
                crate::neighbors::fixed_radius_search(&pos, &pos, c.radius, c.ignore_query_point).unwrap().num_edges();
            let cells: usize = c.kernel_size.iter().product();
            edges += e as u64;
            gemm += (pos.len() * cells * c.in_channels * c.out_channels) as u64;
            edge_macs += (e * 8 * c.in_channels.min(c.out_channels)) as u64;
        }
        assert!(edges > 0);
        assert_eq!(work, work::Work { edges, gemm_macs: gemm, edge_macs });
        assert_eq!(work.macs(), gemm + edge_macs);
    }

    /// The seed alone fixes the weights: draws from the device's generator between
    /// initialisation and first use (another thread's, say) change nothing, for both network
    /// families (their denses are Burn `Linear`s, which draw lazily unless made to draw).
    #[test]
    fn the_seed_alone_fixes_the_weights() {
        let d = dev();
        let (pos, vel) = blob(120, 15);
        for preset in [Preset::Liquid3d, Preset::Dlf] {
            let cfg = NetworkConfig::preset(preset);
            let a = correction(&Network::init_seeded(&cfg, &d, 9), &pos, &vel, &[], &[]).0;
            let b = Network::init_seeded(&cfg, &d, 9);
            let _other_draws = Tensor::<1>::random([4096], burn::tensor::Distribution::Default, &d);
            let b = correction(&b, &pos, &vel, &[], &[]).0;
            assert!(a.iter().flatten().any(|v| *v != 0.0));
            assert!(
                a.iter().flatten().zip(b.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{preset:?}: the same seed gave different weights"
            );
        }
    }

    /// Chunked evaluation (edges searched 37 queries at a time) gives the whole-scene step, for
    /// the hierarchical ASCC network with walls and for DLF's CConv network.
    #[test]
    fn chunked_evaluation_gives_the_whole_result() {
        let d = dev();
        let (pos, vel) = blob(150, 13);
        let mut r = rng(14);
        let (wall, normals) = floor(&mut r, 120);
        for preset in [Preset::Liquid3d, Preset::Dlf] {
            let mut net = Network::init_seeded(&NetworkConfig::preset(preset), &d, 6);
            let (whole, _) = correction(&net, &pos, &vel, &wall, &normals);
            let scale = whole.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            // 37 rows per chunk, and 0 (taken as 1: one query per chunk).
            for rows in [37, 0] {
                net.chunk_rows = Some(rows);
                let (chunked, _) = correction(&net, &pos, &vel, &wall, &normals);
                let err = chunked
                    .iter()
                    .flatten()
                    .zip(whole.iter().flatten())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(err <= 1e-6 * scale, "{preset:?}, chunks of {rows}: Δx differs by {err} (scale {scale})");
            }
        }
    }

    #[test]
    fn levels_used_stops_at_the_first_small_coarse_level() {
        use hierarchy::levels_used;
        let counts = [100, 50, 10, 3];
        assert_eq!(levels_used(&counts, 0), 4);
        assert_eq!(levels_used(&counts, 3), 4);
        assert_eq!(levels_used(&counts, 10), 3);
        assert_eq!(levels_used(&counts, 11), 2);
        // Level 0 is never dropped, and nothing coarser than a dropped level is kept.
        assert_eq!(levels_used(&counts, 1000), 1);
        assert_eq!(levels_used(&[100, 5, 50], 10), 1);
        assert_eq!(levels_used(&[7], 1000), 1);
    }

    /// Dropping coarse levels is exactly the full network with the dropped levels' couplings
    /// into the kept ones removed (their kernels and biases zeroed): no other work changes.
    /// The ASCC keeps its guarantee (the output layer is untouched), the step does change
    /// (an approximation, not a skip), and a threshold no level falls below is bit-exact.
    #[test]
    fn dropping_coarse_levels_removes_exactly_their_couplings() {
        let d = dev();
        let (pos, vel) = blob(300, 21);
        let mut r = rng(22);
        let (wall, normals) = floor(&mut r, 150);
        let step_with = |net: &Network, wall: &[Point], normals: &[Point]| {
            let mut g = StepGraph::new(&d);
            let input = StepInput {
                pos_star: &pos,
                vel_star: tensor_points(&vel, &d),
                boundary: wall,
                normals,
                gravity: net.config.gravity,
                history: None,
                frame: None,
            };
            let out = net.correction(&input, &mut g).unwrap();
            (host_points(out.correction), out.level_counts, out.levels_used)
        };
        let step = |net: &Network| step_with(net, &wall, &normals);
        let mut net = Network::init_seeded(&NetworkConfig::preset(Preset::Liquid3d), &d, 23);
        // Non-zero biases everywhere, so that a dropped coupling's bias is seen to go too.
        let hier = net.hier.as_mut().expect("hierarchical");
        for conv in hier.convs.iter_mut() {
            if let Some(b) = &conv.bias {
                let n = b.val().dims()[0];
                let v: Vec<f32> = (0..n).map(|_| r.gen_range(-0.1..0.1)).collect();
                conv.bias = Some(Param::from_tensor(Tensor::from_floats(v.as_slice(), &d)));
            }
        }
        let (full, counts, used) = step(&net);
        assert_eq!(used, 3);
        assert!(counts[1] > counts[2] && counts[2] > 1, "level counts {counts:?}");
        let scale = full.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_diff = |a: &[Point], b: &[Point]| {
            a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
        };
        // A threshold every level meets changes nothing, bit for bit.
        net.config.min_level_points = counts[2];
        let (same, _, used) = step(&net);
        assert_eq!(used, 3);
        assert_eq!(max_diff(&same, &full), 0.0);
        for (threshold, want_used) in [(counts[2] + 1, 2), (counts[1] + 1, 1)] {
            net.config.min_level_points = threshold;
            let (dropped, _, used) = step(&net);
            assert_eq!(used, want_used, "threshold {threshold}, counts {counts:?}");
            // Without walls Σ Δx = 0 still (the fluid rows are then every row).
            let free = step_with(&net, &[], &[]).0;
            assert!(momentum_ratio(&free) < 1e-6, "ASCC with levels dropped: ratio {}", momentum_ratio(&free));
            assert!(max_diff(&dropped, &full) > 1e-3 * scale, "dropping level {want_used} changed nothing");
            let mut cut = net.clone();
            cut.config.min_level_points = 0;
            let slots = hierarchy::conv_slots(&cut.config);
            let hier = cut.hier.as_mut().expect("hierarchical");
            for (slot, conv) in slots.iter().zip(hier.convs.iter_mut()) {
                if slot.in_level >= want_used && slot.out_level < want_used {
                    conv.kernel = Param::from_tensor(conv.kernel.val().zeros_like());
                    conv.bias = conv.bias.as_ref().map(|b| Param::from_tensor(b.val().zeros_like()));
                }
            }
            let (reference, _, used) = step(&cut);
            assert_eq!(used, 3);
            let err = max_diff(&dropped, &reference);
            assert!(
                err <= 1e-6 * scale,
                "{want_used} levels: Δx differs from the cut network by {err} (scale {scale})"
            );
        }
    }

    #[test]
    fn ascc_network_conserves_momentum_and_nosym_does_not() {
        let (pos, vel) = blob(300, 1);
        let d = dev();
        d.seed(3);
        let cfg = NetworkConfig::preset(Preset::Liquid3d);
        let (dx, _) = correction(&Network::init(&cfg, &d), &pos, &vel, &[], &[]);
        let r = momentum_ratio(&dx);
        assert!(r < 1e-6, "ASCC network: |Σ Δx| / Σ |Δx| = {r}");
        let mut nosym = cfg.clone();
        nosym.variant = Variant::Nosym;
        let (dx, _) = correction(&Network::init(&nosym, &d), &pos, &vel, &[], &[]);
        assert!(momentum_ratio(&dx) > 1e-3, "No-Sym has no guarantee (ratio {})", momentum_ratio(&dx));
    }

    /// A wider output radius keeps the guarantee (pairs are pairs at any radius), changes the
    /// step, and set to r0 it is the default network bit for bit. The 1D column, as in training.
    #[test]
    fn wider_output_radius_conserves_momentum() {
        let d = dev();
        let mut r = rng(9);
        let pos: Vec<Point> = (0..40).map(|i| [0.0, 0.005 * i as f32 + r.gen_range(-1e-3..1e-3), 0.0]).collect();
        let vel: Vec<Point> = (0..40).map(|_| [0.0, r.gen_range(-1.0..1.0), 0.0]).collect();
        let cfg = NetworkConfig::preset(Preset::Column1d);
        let dx = |output_radius: Option<f32>| {
            let cfg = NetworkConfig { output_radius, ..cfg.clone() };
            correction(&Network::init_seeded(&cfg, &d, 4), &pos, &vel, &[], &[]).0
        };
        let (base, same, wide) = (dx(None), dx(Some(0.01)), dx(Some(0.04)));
        assert_eq!(base, same, "output_radius = r0 is the default");
        assert!(base != wide, "the radius is used");
        for (name, dx) in [("r0", &base), ("4 r0", &wide)] {
            let ratio = momentum_ratio(dx);
            assert!(ratio < 1e-6, "ASCC at {name}: |Σ Δx| / Σ |Δx| = {ratio}");
        }
    }

    /// The parameter average of two ASCC networks ([`average::average`]) conserves momentum
    /// like each of them (same bound as above).
    #[test]
    fn averaged_ascc_network_conserves_momentum() {
        let (pos, vel) = blob(300, 4);
        let d = dev();
        let cfg = NetworkConfig::preset(Preset::Liquid3d);
        let nets = vec![Network::init_seeded(&cfg, &d, 1), Network::init_seeded(&cfg, &d, 2)];
        let (dx, _) = correction(&average::average(nets).unwrap(), &pos, &vel, &[], &[]);
        assert!(dx.iter().flatten().any(|v| *v != 0.0));
        let r = momentum_ratio(&dx);
        assert!(r < 1e-6, "averaged ASCC network: |Σ Δx| / Σ |Δx| = {r}");
    }

    #[test]
    fn network_is_translation_invariant_and_permutation_equivariant() {
        let (pos, vel) = blob(250, 2);
        let wall: Vec<Point> = (0..100).map(|i| [i as f32 * 0.01 - 0.3, -0.05, 0.2]).collect();
        let normals = vec![[0.0, 1.0, 0.0]; wall.len()];
        let d = dev();
        d.seed(4);
        let net = Network::init(&NetworkConfig::preset(Preset::Liquid3d), &d);
        let (a, lists) = correction(&net, &pos, &vel, &wall, &normals);
        // One list per (data set, query set, radius): input stage 2, hierarchy 3×3 level pairs,
        // ASCC 1; the loss's neighbour count reuses the input stage's list. (The unused-rows
        // skip, which would add 3 cut lists, leaves this scene alone: most of its walls lie
        // within r0 of the fluid.)
        assert_eq!(lists, 12);
        let shift = [0.5f32, -0.25, 1.0];
        let mv =
            |p: &[Point]| p.iter().map(|q| [q[0] + shift[0], q[1] + shift[1], q[2] + shift[2]]).collect::<Vec<_>>();
        let (b, _) = correction(&net, &mv(&pos), &vel, &mv(&wall), &normals);
        let scale = a.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        let err = a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(err <= 1e-3 * scale, "translation changed Δx by {err} (scale {scale})");
        let perm: Vec<usize> = (0..pos.len()).rev().collect();
        let pp: Vec<Point> = perm.iter().map(|&i| pos[i]).collect();
        let vp: Vec<Point> = perm.iter().map(|&i| vel[i]).collect();
        let (c, _) = correction(&net, &pp, &vp, &wall, &normals);
        for (k, &i) in perm.iter().enumerate() {
            for ax in 0..3 {
                assert!((c[k][ax] - a[i][ax]).abs() <= 1e-5 * scale, "permutation changed particle {i}");
            }
        }
    }

    /// A weightless step in the `velocity` frame is the `world`-frame step of the scene turned so
    /// that its mean velocity points to −y, turned back (to 1e-5 of max |Δx|); without walls it
    /// still conserves momentum; and it differs from the world frame's step (the frame matters).
    #[test]
    fn weightless_velocity_frame_is_the_world_step_of_the_turned_scene() {
        use crate::network::rotation::{mean_row, rotate_points, rotation_to_minus_y};
        let (pos, mut vel) = blob(200, 5);
        for v in &mut vel {
            *v = [v[0] + 0.8, v[1] + 0.5, v[2] - 0.3];
        }
        let (wall, normals) = floor(&mut rng(6), 150);
        let d = dev();
        d.seed(7);
        let mut cfg = NetworkConfig::preset(Preset::Liquid3d);
        cfg.rotation_normalisation = true;
        cfg.gravity = [0.0; 3];
        let world = Network::init(&cfg, &d);
        let mut moving = world.clone();
        moving.config.weightless_frame = WeightlessFrame::Velocity;

        let a = correction(&moving, &pos, &vel, &wall, &normals).0;
        let r = rotation_to_minus_y(mean_row(&tensor_points(&vel, &d)));
        let turned = |p: &[Point]| rotate_points(&r, p);
        let b = correction(&world, &turned(&pos), &turned(&vel), &turned(&wall), &turned(&normals)).0;
        let b = rotate_points(&r.transpose(), &b);
        let scale = a.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        let err = a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(err <= 1e-5 * scale, "velocity frame vs turned world frame: {err} (scale {scale})");
        // Walls push the fluid; without them the turned ASCC step still sums to zero.
        let free = correction(&moving, &pos, &vel, &[], &[]).0;
        assert!(momentum_ratio(&free) < 1e-6, "momentum ratio {}", momentum_ratio(&free));
        let c = correction(&world, &pos, &vel, &wall, &normals).0;
        let diff = a.iter().flatten().zip(c.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(diff > 1e-2 * scale, "the frame changed Δx by only {diff} (scale {scale})");
    }

    #[test]
    fn parameter_counts_match_the_references() {
        let count = |p: Preset| Network::init(&NetworkConfig::preset(p), &dev()).num_params();
        assert_eq!(count(Preset::Liquid3d), 275_084, "DMCF Liquid3d");
        assert_eq!(count(Preset::Obstacles2d), 537_376, "DMCF WBC-SPH");
        assert_eq!(count(Preset::Dlf), 692_902, "DeepLagrangianFluids");
    }
}
