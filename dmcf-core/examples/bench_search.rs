//! Neighbour-search benchmark: the k-d tree against the cell grid on the searches of the 3D
//! network (a fluid block at spacing 0.05 and its coarse level at 0.1; radii 0.1 / 0.2 / 0.4),
//! both in one process, every list checked identical.
//!
//! ```text
//! cargo run --release -p dmcf-core --example bench_search -- [--particles 100000] [--reps 3]
//! RAYON_NUM_THREADS=1 cargo run --release -p dmcf-core --example bench_search
//! ```
use std::time::Instant;

use dmcf_core::neighbors::{flat_axes, FinderKind, NeighborSearch, Point};

/// A jittered cubic lattice of about `n` points at `spacing` (deterministic jitter ±0.1 spacing).
fn block(n: usize, spacing: f32) -> Vec<Point> {
    let side = (n as f64).cbrt().round() as usize;
    let mut state = 0x2545f4914f6cdd1du64;
    let mut jitter = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2 * spacing
    };
    let mut pts = Vec::with_capacity(side * side * side);
    for k in 0..side {
        for j in 0..side {
            for i in 0..side {
                pts.push([i as f32 * spacing + jitter(), j as f32 * spacing + jitter(), k as f32 * spacing + jitter()]);
            }
        }
    }
    pts
}

fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map_or(default, |v| v.parse().expect(name))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n = arg(&args, "--particles", 100_000);
    let reps = arg(&args, "--reps", 3).max(1);
    let fine = block(n, 0.05);
    // The coarse level of the same block: one point per 0.1 m voxel.
    let coarse = block(fine.len() / 8, 0.1);
    let cases: [(&str, &[Point], &[Point], f32, bool); 4] = [
        ("level 0 -> 0, R 0.1", &fine, &fine, 0.1, true),
        ("level 1 -> 1, R 0.2", &fine, &fine, 0.2, true),
        ("level 2 -> 0, R 0.4", &coarse, &fine, 0.4, false),
        ("level 0 -> 2, R 0.4", &fine, &coarse, 0.4, false),
    ];
    println!(
        "{} fine + {} coarse points, {} threads, best of {reps}",
        fine.len(),
        coarse.len(),
        rayon::current_num_threads()
    );
    println!(
        "{:<22} {:>10} {:>9} {:>12} {:>12} {:>8}",
        "search", "edges", "per query", "k-d tree ms", "grid ms", "ratio"
    );
    let (mut tree_total, mut grid_total) = (0.0, 0.0);
    for (name, data, queries, r, ignore) in cases {
        let flat = flat_axes(data, queries);
        let time = |kind: FinderKind| {
            let mut best = f64::INFINITY;
            let mut list = None;
            for _ in 0..reps {
                // Structure construction counts: a network step builds both once per point set.
                let t = Instant::now();
                let s = NeighborSearch::with_finder(data, flat, kind).unwrap();
                let nl = s.search(data, queries, r, ignore);
                best = best.min(t.elapsed().as_secs_f64() * 1e3);
                list = Some(nl);
            }
            (best, list.unwrap())
        };
        let (tree_ms, a) = time(FinderKind::KdTree);
        let (grid_ms, b) = time(FinderKind::Grid);
        assert!(a == b, "{name}: the finders disagree");
        tree_total += tree_ms;
        grid_total += grid_ms;
        println!(
            "{name:<22} {:>10} {:>9.1} {tree_ms:>12.1} {grid_ms:>12.1} {:>7.2}x",
            a.num_edges(),
            a.num_edges() as f64 / queries.len() as f64,
            grid_ms / tree_ms
        );
    }
    println!(
        "{:<22} {:>10} {:>9} {tree_total:>12.1} {grid_total:>12.1} {:>7.2}x",
        "total",
        "",
        "",
        grid_total / tree_total
    );
}
