//! The fused kernel's two layouts on one convolution shape, alternately in one process: which is
//! faster for `cin → cout` channels from M data points onto N queries (the rule
//! `conv::layout::fused_layout` encodes, measured).
//!
//! ```text
//! cargo run --release -p dmcf-core --example layout_ab -- --sources 30000 --queries 30000 --radius 0.2 --cin 24 --cout 8 [--kernel 4] [--dims 2] [--ascc] [--reps 5] [--threads 1]
//! ```
//! Data: the first M points of a cubic (`--dims 2`: square) lattice of spacing 0.05 m; queries: the first N points of
//! the same lattice (N ≤ M), or of a lattice of spacing `--query-spacing`. Prints the median
//! times of each layout in ms (the forward, and both gradients together) with their ratios
//! (transposed / im2col), the edges, the transposed intermediate's size `M·K·Cout` in MiB, and
//! the largest difference between the layouts' outputs and gradients relative to their largest
//! value (rounding only).

use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use dmcf_core::conv::fused::kernel::{forward_in, grad_features_in, grad_kernel_in};
use dmcf_core::conv::{ConvKind, Stencil, TapLayout};
use dmcf_core::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
use dmcf_core::{fixed_radius_search, Point};

#[derive(Parser, Debug)]
struct Args {
    #[arg(long, default_value_t = 30_000)]
    sources: usize,
    #[arg(long, default_value_t = 30_000)]
    queries: usize,
    /// Lattice spacing of the queries, m (0.05: the data's lattice).
    #[arg(long, default_value_t = 0.05)]
    query_spacing: f32,
    #[arg(long, default_value_t = 0.2)]
    radius: f32,
    #[arg(long, default_value_t = 24)]
    cin: usize,
    #[arg(long, default_value_t = 8)]
    cout: usize,
    /// Kernel cells per axis.
    #[arg(long, default_value_t = 4)]
    kernel: usize,
    /// 2 or 3: a square lattice in the x-y plane with a `[1, K, K]` kernel, or a cubic one.
    #[arg(long, default_value_t = 3)]
    dims: usize,
    /// The ASCC pair term (queries = data) with a peak window, else a CConv with poly6.
    #[arg(long)]
    ascc: bool,
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// Rayon threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

fn lattice(n: usize, spacing: f32, dims: usize) -> Vec<Point> {
    let side = if dims == 2 { (n as f64).sqrt().ceil() } else { (n as f64).cbrt().ceil() } as usize;
    (0..n)
        .map(|i| {
            let (x, y, z) = (i % side, (i / side) % side, i / (side * side));
            let z = if dims == 2 { 0.0 } else { z as f32 * spacing };
            [x as f32 * spacing, y as f32 * spacing, z]
        })
        .collect()
}

/// A small deterministic generator (no dependency on the crate's test helpers).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn main() {
    // Products on the calling thread, split over rayon by the kernel (`dmcf_core::threads`).
    dmcf_core::threads::single_threaded_gemm();
    let a = Args::parse();
    if a.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(a.threads).build_global().unwrap();
    }
    let data = lattice(a.sources, 0.05, a.dims);
    let queries = if a.ascc { data.clone() } else { lattice(a.queries.min(a.sources), a.query_spacing, a.dims) };
    let k = if a.ascc { a.kernel.max(2) } else { a.kernel };
    let geom = FilterGeometry::of_ball(
        if a.dims == 2 { [1, k, k] } else { [k; 3] },
        a.radius,
        CoordinateMapping::BallToCubeVolumePreserving,
        Interpolation::Linear,
        true,
        [0.0; 3],
    );
    let nl = Arc::new(fixed_radius_search(&data, &queries, a.radius, a.ascc).unwrap());
    let edges = nl.num_edges();
    let (stencil, kind) = if a.ascc {
        (Stencil::new_mirrored(nl, &geom, Window::Peak), ConvKind::Ascc)
    } else {
        (Stencil::new(nl, &geom, Window::Poly6), ConvKind::Plain)
    };
    let kv = stencil.kernel_volume;
    let f = values(data.len() * a.cin, 1);
    let w = values(kv * a.cin * a.cout, 2);
    let g = values(queries.len() * a.cout, 3);
    // [layout][forward, both gradients] in ms per repetition.
    let mut times = [[vec![], vec![]], [vec![], vec![]]];
    let mut diff = 0.0f32;
    for rep in 0..=a.reps {
        let mut outs = vec![];
        for (l, layout) in [TapLayout::Im2col, TapLayout::Transposed].into_iter().enumerate() {
            let t = Instant::now();
            let x = forward_in(layout, &stencil, &f, &w, a.cin, a.cout, kind);
            let t_f = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let df = grad_features_in(layout, &stencil, &w, &g, a.cin, a.cout, kind);
            let dw = grad_kernel_in(layout, &stencil, &f, &g, a.cin, a.cout, kind);
            let t_b = t.elapsed().as_secs_f64() * 1e3;
            // The first repetition warms the scratch buffers and is not counted.
            if rep > 0 {
                times[l][0].push(t_f);
                times[l][1].push(t_b);
            }
            outs.push((x, df, dw));
        }
        let (p, q) = (&outs[0], &outs[1]);
        for (u, v) in [(&p.0, &q.0), (&p.1, &q.1), (&p.2, &q.2)] {
            let scale = v.iter().fold(1e-30f32, |m, x| m.max(x.abs()));
            diff = u.iter().zip(v).fold(diff, |m, (x, y)| m.max((x - y).abs() / scale));
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [[fi, bi], [ft, bt]] = times.map(|t| t.map(|v| median(&v)));
    let h_mib = (data.len() * kv * a.cout * 4) as f64 / (1u64 << 20) as f64;
    println!(
        "M {} N {} R {} K {kv} {}->{} {}: {edges} edges, H {h_mib:.1} MiB; forward im2col {fi:.1} ms, transposed {ft:.1} ms ({:.2}); gradients im2col {bi:.1} ms, transposed {bt:.1} ms ({:.2}); max relative diff {diff:.1e}",
        data.len(),
        queries.len(),
        a.radius,
        a.cin,
        a.cout,
        if a.ascc { "ASCC" } else { "CConv" },
        ft / fi,
        bt / bi
    );
}
