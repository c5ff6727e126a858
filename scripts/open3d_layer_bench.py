#!/usr/bin/env python3
"""Open3D's ContinuousConv on the workload of `cargo run --release -p dmcf-core --example bench_layer`.

The same 3D block (first N points of a cubic lattice, spacing 0.05 m), R = 0.1125 m:
- cconv: kernel [4,4,4], 8 -> 32 channels, poly6 window, volume-preserving mapping, bias;
- ascc:  two convolutions (kernel [6,6,6], 32 -> 3, peak window, no bias), which is what an
         ASCC costs in Open3D (the pair term and the centre term; method.md section 4).

Prints one JSON object: medians over --reps of search, conv (with user neighbours, including
the window), fwd = search + conv, and fwd+bwd (search + conv + backward to features and kernel).

Setup (a ~6 GB venv; see the performance issue):
    python3 -m venv VENV && VENV/bin/pip install torch==2.13.0 nvidia-cuda-runtime-cu12 open3d==0.20.0
    apt-get install -y libusb-1.0-0
    LD_LIBRARY_PATH=VENV/lib/python3.11/site-packages/nvidia/cuda_runtime/lib \
        taskset -c 0 VENV/bin/python scripts/open3d_layer_bench.py --n 10000 --layer cconv --threads 1
`scripts/bench_vs_open3d.sh` runs this and the Rust benchmark side by side.
"""

import argparse
import json
import math
import time

import torch
import open3d.ml.torch as ml3d


def block(n):
    side = math.ceil(round(n ** (1.0 / 3.0), 9))
    while side ** 3 < n:
        side += 1
    i = torch.arange(n)
    x, y, z = i % side, (i // side) % side, i // (side * side)
    return torch.stack([x, y, z], dim=1).to(torch.float32) * 0.05


def poly6(q):
    return torch.clamp((1.0 - q) ** 3, 0.0, 1.0)


def peak(q):
    return 1.0 - 2.0 * torch.sqrt(q) + q


def median(v):
    v = sorted(v)
    return v[len(v) // 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--layer", choices=["cconv", "ascc"], default="cconv")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)

    radius = 0.1125
    pts = block(a.n)
    extent = torch.tensor(2.0 * radius)
    if a.layer == "cconv":
        cin, cout, ks, window, bias, convs, ignore = 8, 32, [4, 4, 4], poly6, True, 1, False
    else:
        cin, cout, ks, window, bias, convs, ignore = 32, 3, [6, 6, 6], peak, False, 2, True
    layers = [
        ml3d.layers.ContinuousConv(
            in_channels=cin,
            filters=cout,
            kernel_size=ks,
            coordinate_mapping="ball_to_cube_volume_preserving",
            interpolation="linear",
            align_corners=True,
            normalize=False,
            use_bias=bias,
            radius_search_ignore_query_points=ignore,
        )
        for _ in range(convs)
    ]
    search = ml3d.layers.FixedRadiusSearch(return_distances=True, ignore_query_point=ignore)
    feats = torch.randn(a.n, cin)

    def run(backward):
        t0 = time.perf_counter()
        nns = search(pts, pts, radius)
        t1 = time.perf_counter()
        f = feats.clone().requires_grad_(backward)
        imp = window(nns.neighbors_distance / radius**2)
        out = sum(
            l(f, pts, pts, extent, user_neighbors_index=nns.neighbors_index,
              user_neighbors_row_splits=nns.neighbors_row_splits, user_neighbors_importance=imp)
            for l in layers
        )
        if backward:
            out.sum().backward()
        t2 = time.perf_counter()
        return (t1 - t0) * 1e3, (t2 - t1) * 1e3, int(nns.neighbors_index.shape[0])

    run(True)  # warm-up
    s_ms, c_ms, fb_ms = [], [], []
    edges = 0
    for _ in range(a.reps):
        s, c, edges = run(False)
        s_ms.append(s)
        c_ms.append(c)
        s2, cb, _ = run(True)
        fb_ms.append(s2 + cb)
    s, c = median(s_ms), median(c_ms)
    print(json.dumps({
        "tool": "open3d", "n": a.n, "layer": a.layer, "edges": edges, "threads": a.threads,
        "search_ms": s, "conv_ms": c, "fwd_ms": s + c, "fwd_bwd_ms": median(fb_ms), "reps": a.reps,
    }))


if __name__ == "__main__":
    main()
