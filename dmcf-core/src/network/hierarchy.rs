//! The hierarchical network of DMCF (docs/method.md §5; `models/hrnet.py`, `models/sym_net.py`):
//! the `ascc` variant (antisymmetric output layer) and `nosym` (plain CConv output layer).
//!
//! Level 0 is every point (fluid, then kept boundary particles); coarse levels are voxel
//! resamplings of level 0 with strides 2, 4, 8. Input stage on level 0:
//! `CConv(fluid → all) ‖ CConv(boundary → all) ‖ Dense` (3·C0 channels). Each further layer,
//! for output level s: `f_s' = Σ_l CConv(relu(f_l); P_l → P_s, r[max(l, s)])`, plus
//! `Dense(relu(f_s)) (+ f_s where widths match)` for l = s. The last layer has level 0 only;
//! the output layer maps `relu(f_0)` to one channel per active axis on level 0, and only the
//! fluid rows are used.

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

use crate::ascc::{Ascc, AsccConfig};
use crate::cconv::{CConv, CConvConfig};
use crate::conv::device_stencil::int_tensor;
use crate::graph::StepGraph;
use crate::network::config::{NetworkConfig, Variant};
use crate::network::dlf::bias_rows;
use crate::network::input::{check_input, with_ones, NetworkError, StepInput, StepOutput};
use crate::network::receptive::{layer_rows, positions_in, whole_levels, Reach};
use crate::network::rotation::{mean_row, normalising_rotation, rotate_points, rotate_tensor};
use crate::network::skips::Skips;
use crate::network::work::Work;
use crate::network::{boundary_feature_tensor, hidden_conv_config, scale_output};
use crate::voxel::{voxel_sample, voxel_sample_about, VoxelGrid};

/// One hidden CConv: hierarchical layer (1-based), output level, input level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvSlot {
    pub layer: usize,
    pub out_level: usize,
    pub in_level: usize,
}

/// The hidden CConvs in DMCF's order (layer, output level, input level).
pub fn conv_slots(cfg: &NetworkConfig) -> Vec<ConvSlot> {
    let mut v = Vec::new();
    for layer in 1..cfg.channels.len() {
        for out_level in 0..cfg.channels[layer].len() {
            for in_level in 0..cfg.channels[layer - 1].len() {
                v.push(ConvSlot { layer, out_level, in_level });
            }
        }
    }
    v
}

/// The denses: (layer, level) for every output level that also exists in the previous layer.
pub fn dense_slots(cfg: &NetworkConfig) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    for layer in 1..cfg.channels.len() {
        for level in 0..cfg.channels[layer].len().min(cfg.channels[layer - 1].len()) {
            v.push((layer, level));
        }
    }
    v
}

/// The channel width of (layer, level); layer 0 is the input stage (3·C0).
fn width(cfg: &NetworkConfig, layer: usize, level: usize) -> usize {
    if layer == 0 {
        3 * cfg.channels[0][0]
    } else {
        cfg.channels[layer][level]
    }
}

/// The output layer's ASCC settings.
pub fn ascc_config(cfg: &NetworkConfig, cin: usize) -> AsccConfig {
    let mut a = AsccConfig::new(cin, cfg.active_axes().len(), cfg.output_radius());
    a.kernel_size = cfg.output_kernel_size;
    a.coordinate_mapping = cfg.coordinate_mapping;
    a.interpolation = cfg.interpolation;
    a.window = cfg.output_window;
    a
}

/// The No-Sym output layer: a CConv with the ASCC's kernel, window and radius, self excluded.
fn nosym_config(cfg: &NetworkConfig, cin: usize) -> CConvConfig {
    let mut c = hidden_conv_config(cfg, cin, cfg.active_axes().len(), cfg.output_radius());
    c.kernel_size = cfg.output_kernel_size;
    c.window = cfg.output_window;
    c.ignore_query_point = true;
    c
}

/// The layers of the hierarchical network.
#[derive(Module, Debug)]
pub struct HierNet {
    pub fluid_conv: CConv,
    pub obs_conv: CConv,
    pub fluid_dense: Linear,
    pub obs_dense: Linear,
    /// In the order of [`conv_slots`].
    pub convs: Vec<CConv>,
    /// In the order of [`dense_slots`].
    pub denses: Vec<Linear>,
    /// `ascc` variant.
    pub ascc: Option<Ascc>,
    /// `nosym` variant.
    pub out_conv: Option<CConv>,
}

impl HierNet {
    /// A randomly initialised network.
    pub fn init(cfg: &NetworkConfig, device: &Device) -> Self {
        let c0 = cfg.channels[0][0];
        let r0 = cfg.radii[0];
        let convs = conv_slots(cfg)
            .iter()
            .map(|s| {
                let r = cfg.radii[s.in_level.max(s.out_level)];
                hidden_conv_config(cfg, width(cfg, s.layer - 1, s.in_level), width(cfg, s.layer, s.out_level), r)
                    .init(device)
            })
            .collect();
        let denses = dense_slots(cfg)
            .iter()
            .map(|&(layer, level)| {
                LinearConfig::new(width(cfg, layer - 1, level), width(cfg, layer, level)).init(device)
            })
            .collect();
        let last = *cfg.channels.last().and_then(|l| l.first()).expect("validated");
        HierNet {
            fluid_conv: hidden_conv_config(cfg, cfg.fluid_in_channels(), c0, r0).init(device),
            obs_conv: hidden_conv_config(cfg, cfg.boundary_in_channels(), c0, r0).init(device),
            fluid_dense: LinearConfig::new(cfg.fluid_in_channels(), c0).init(device),
            obs_dense: LinearConfig::new(cfg.boundary_in_channels(), c0).init(device),
            convs,
            denses,
            ascc: (cfg.variant == Variant::Ascc).then(|| ascc_config(cfg, last).init(device)),
            out_conv: (cfg.variant == Variant::Nosym).then(|| nosym_config(cfg, last).init(device)),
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

        // Rotation normalisation: gravity to −y (weightless: the configured frame).
        // A part of a decomposed scene takes what depends on all of it from `input.frame`.
        let frame = input.frame.as_ref();
        if frame.is_some() && cfg.min_level_points > 0 {
            return Err(NetworkError::Input(
                "min_level_points needs every level's point count over the whole scene, which a part of a decomposed scene does not have: set it to 0".into(),
            ));
        }
        let mean_velocity = || frame.map_or_else(|| mean_row(&input.vel_star), |f| f.mean_velocity);
        let rot = cfg
            .rotation_normalisation
            .then(|| normalising_rotation(input.gravity, cfg.weightless_frame, mean_velocity))
            .filter(|r| !(skips.identity_rotation && r.is_identity()));
        let (pos, bnd, normals, vel) = match &rot {
            Some(r) => (
                rotate_points(r, input.pos_star),
                rotate_points(r, input.boundary),
                rotate_points(r, input.normals),
                rotate_tensor(r, input.vel_star.clone()),
            ),
            None => (input.pos_star.to_vec(), input.boundary.to_vec(), input.normals.to_vec(), input.vel_star.clone()),
        };
        let gravity = match &rot {
            Some(r) => rotate_points(r, &[input.gravity])[0],
            None => input.gravity,
        };

        // Boundary particles near the fluid only.
        let kept: Vec<usize> = match (cfg.boundary_filter, frame) {
            (false, _) => (0..bnd.len()).collect(),
            (true, None) => keep_near(&pos, &bnd, cfg.margin()),
            (true, Some(f)) => (0..bnd.len())
                .filter(|&i| crate::network::frame::in_box(&bnd[i], &f.fluid_lo, &f.fluid_hi, cfg.margin()))
                .collect(),
        };
        let bnd: Vec<_> = kept.iter().map(|&i| bnd[i]).collect();
        let normals: Vec<_> = kept.iter().map(|&i| normals[i]).collect();
        let all: Vec<_> = pos.iter().chain(&bnd).copied().collect();
        let n_all = all.len();

        let fluid_set = graph.add_set(pos);
        let bnd_set = graph.add_set(bnd);
        let mut levels = vec![graph.add_set(all)];
        for &stride in &cfg.strides[1..] {
            let grid = VoxelGrid {
                voxel: cfg.voxel_size.map(|v| v * stride as f32),
                hysteresis: cfg.hysteresis,
                centralize: cfg.centralize,
                pad: 0,
            };
            let pts = match frame {
                Some(f) => voxel_sample_about(graph.set(levels[0]), &grid, f.centroid),
                None => voxel_sample(graph.set(levels[0]), &grid),
            };
            levels.push(graph.add_set(pts));
        }
        let level_counts: Vec<usize> = levels.iter().map(|&l| graph.set(l).len()).collect();
        let used = levels_used(&level_counts, cfg.min_level_points);
        levels.truncate(used);

        // Neighbour counts of the fluid (level-0 points within r0 of a fluid particle): the
        // loss weights, and the level-0 rows the output layer reads.
        let counts = graph.counts(fluid_set, levels[0], cfg.radii[0], false)?;
        // The output layer reads level 0 only within its radius (r0 unless set) of the fluid:
        // the last hierarchical layer and the output layer run on those rows (fluid first, then
        // the walls near it, in level-0 order, so every sum keeps its order; see
        // Skips::unused_rows).
        let last = cfg.channels.len() - 1;
        let near: Option<usize> = if skips.unused_rows && last >= 1 {
            let out_r = cfg.output_radius();
            let reach =
                if out_r == cfg.radii[0] { None } else { Some(graph.counts(fluid_set, levels[0], out_r, false)?) };
            let reached = reach.as_deref().unwrap_or(&counts[..]);
            let rows: Vec<u32> = (0..n_all).filter(|&i| i < n || reached[i] > 0).map(|i| i as u32).collect();
            // Only where it drops a quarter of level 0 or more: the cut lists are copies of
            // the kept rows' edges (memory and a copy pass), worth it when the far rows'
            // convolutions they replace are a real share (a large block in its box keeps nearly
            // all of level 0).
            (4 * rows.len() <= 3 * n_all).then(|| graph.add_subset(levels[0], rows))
        } else {
            None
        };

        // The rows each layer computes: those some later layer reads (the whole levels without
        // the skip).
        let slots = conv_slots(cfg);
        let widths: Vec<usize> = cfg.channels.iter().map(|c| c.len().min(used)).collect();
        let rows = match near {
            Some(out_rows) if graph.chunk_rows.is_none() => {
                let reaches: Vec<Vec<Reach>> = (1..cfg.channels.len())
                    .map(|layer| {
                        slots
                            .iter()
                            .zip(&self.convs)
                            .filter(|(s, _)| {
                                s.layer == layer && s.out_level < widths[layer] && s.in_level < widths[layer - 1]
                            })
                            .map(|(s, c)| Reach {
                                out_level: s.out_level,
                                in_level: s.in_level,
                                radius: c.config.radius,
                                ignore_query_point: c.config.ignore_query_point,
                            })
                            .collect()
                    })
                    .collect();
                layer_rows(graph, &levels, &widths, &reaches, out_rows)?
            }
            // Chunked stencils keep no whole lists to walk back through: the last layer's
            // rows only.
            _ => whole_levels(&levels, &widths, near),
        };

        // Input stage.
        let mut ff = with_ones(vel);
        if cfg.use_acc {
            let g = Tensor::<1>::from_floats(gravity, &device).unsqueeze::<2>().expand([n as i64, -1]);
            ff = Tensor::cat(vec![ff, g], 1);
        }
        let mut work = Work::default();
        // The input stage on the rows layer 1 reads.
        let rows0 = rows[0][0];
        let n_rows0 = graph.set(rows0).len();
        let st = graph.cconv(&self.fluid_conv.config, fluid_set, rows0)?;
        let c_fluid = self.fluid_conv.forward(ff.clone(), &st);
        work.cconv(&self.fluid_conv.config, &st, n_rows0);
        let d_fluid = self.fluid_dense.forward(ff);
        let (c_obs, dense) = if kept.is_empty() && skips.empty_boundary {
            (bias_rows(&self.obs_conv, n_rows0, &device), d_fluid)
        } else {
            let bf = boundary_feature_tensor(cfg, &normals, &device);
            let st = graph.cconv(&self.obs_conv.config, bnd_set, rows0)?;
            let c_obs = self.obs_conv.forward(bf.clone(), &st);
            work.cconv(&self.obs_conv.config, &st, n_rows0);
            // A dense over no rows adds no rows (and Burn's matmul rejects empty operands).
            let dense =
                if kept.is_empty() { d_fluid } else { Tensor::cat(vec![d_fluid, self.obs_dense.forward(bf)], 0) };
            (c_obs, dense)
        };
        let dense = match positions_in(graph, rows0, levels[0], levels[0]) {
            Some(p) => dense.select(0, int_tensor(&p, &device)),
            None => dense,
        };
        let mut prev = vec![Tensor::cat(vec![c_fluid, c_obs, dense], 1)];

        // Hierarchical layers, each on its rows, reading the previous layer's rows.
        let dslots = dense_slots(cfg);
        for layer in 1..cfg.channels.len() {
            let activated: Vec<Tensor<2>> = prev.iter().map(|f| relu(f.clone())).collect();
            let mut next = Vec::new();
            for out_level in 0..widths[layer] {
                let queries = rows[layer][out_level];
                // Where the dense and the residual find the queries' own rows.
                let own = (out_level < activated.len())
                    .then(|| positions_in(graph, queries, rows[layer - 1][out_level], levels[out_level]))
                    .flatten()
                    .map(|p| int_tensor(&p, &device));
                let on_rows =
                    |t: &Tensor<2>| own.as_ref().map_or_else(|| t.clone(), |i| t.clone().select(0, i.clone()));
                let mut acc: Option<Tensor<2>> = None;
                for (in_level, x) in activated.iter().enumerate() {
                    let k =
                        slots.iter().position(|s| *s == ConvSlot { layer, out_level, in_level }).expect("slot exists");
                    let conv = &self.convs[k];
                    let st = graph.cconv(&conv.config, rows[layer - 1][in_level], queries)?;
                    let mut y = conv.forward(x.clone(), &st);
                    work.cconv(&conv.config, &st, graph.set(queries).len());
                    if in_level == out_level {
                        let d = dslots.iter().position(|&s| s == (layer, out_level)).expect("dense exists");
                        y = y + self.denses[d].forward(on_rows(x));
                        if y.dims()[1] == prev[out_level].dims()[1] {
                            y = y + on_rows(&prev[out_level]);
                        }
                    }
                    acc = Some(match acc {
                        Some(a) => a + y,
                        None => y,
                    });
                }
                next.push(acc.expect("at least one input level"));
            }
            prev = next;
        }

        // Output layer on level 0.
        let x = relu(prev.swap_remove(0));
        let out_set = rows[last][0];
        let out = match (&self.ascc, &self.out_conv) {
            (Some(a), _) => {
                let st = graph.ascc(&a.config, out_set)?;
                work.ascc(&a.config, &st, graph.set(out_set).len());
                a.forward(x, &st)
            }
            (None, Some(c)) => {
                let st = graph.cconv(&c.config, out_set, out_set)?;
                work.cconv(&c.config, &st, graph.set(out_set).len());
                c.forward(x, &st)
            }
            (None, None) => unreachable!("a hierarchical network has an output layer"),
        };
        let [_, cout] = out.dims();
        let fluid_out = out.slice([0..n, 0..cout]);
        let mut correction = scale_output(cfg, fluid_out, cfg.active_axes());
        if let Some(r) = &rot {
            correction = rotate_tensor(&r.transpose(), correction);
        }
        Ok(StepOutput {
            correction,
            fluid_neighbors: counts[..n].iter().map(|&c| c as u32).collect(),
            level_counts,
            levels_used: used,
            boundary_kept: kept.len(),
            timings: graph.timings,
            work,
            next_history: None,
        })
    }
}

/// How many hierarchy levels a step uses (an approximation when fewer than all, see
/// [`NetworkConfig::min_level_points`]): level 0 always, then each coarse level up to, not
/// including, the first with fewer than `min_points` points (`counts`: points per level).
pub fn levels_used(counts: &[usize], min_points: usize) -> usize {
    1 + counts.iter().skip(1).take_while(|&&c| c >= min_points).count()
}

/// Indices of `boundary` points inside the bbox of `fluid` ± `margin` on every axis (DMCF's
/// filter: `min(x*) − margin ≤ b ≤ max(x*) + margin`).
pub fn keep_near(fluid: &[[f32; 3]], boundary: &[[f32; 3]], margin: f32) -> Vec<usize> {
    let (lo, hi) = crate::neighbors::bbox(fluid);
    let lo = lo.map(|v| v - margin);
    let hi = hi.map(|v| v + margin);
    (0..boundary.len()).filter(|&i| (0..3).all(|a| boundary[i][a] >= lo[a] && boundary[i][a] <= hi[a])).collect()
}
