#!/usr/bin/env python3
"""Our fused CConv/ASCC layers against Open3D's ContinuousConv, side by side in one run.

    python3 scripts/bench_vs_open3d.py --venv /var/tmp/o3d-venv [--n 10000 100000] [--threads 1]

For each (layer, N) it runs `bench_layer` (release build of dmcf-core's example) and
`scripts/open3d_layer_bench.py` (in the Open3D venv), both pinned to the same cores, and prints
a table of fwd = search + forward and fwd+bwd = search + forward + backward (features and
kernel), with our time as a fraction of Open3D's (the target is <= 0.5). An Open3D ASCC is two
convolutions. Writes the raw rows as JSON to --out (default bench-open3d.json).
"""

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_json(cmd, env=None):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=ROOT).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--venv", required=True, help="venv with torch 2.13 + open3d 0.20")
    ap.add_argument("--n", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--layers", nargs="+", default=["cconv", "ascc"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", default="bench-open3d.json")
    a = ap.parse_args()

    cores = ",".join(str(c) for c in range(a.threads))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    subprocess.run(["cargo", "build", "--release", "-p", "dmcf-core", "--example", "bench_layer"], check=True, cwd=ROOT)
    ours_bin = os.path.join(target, "release", "examples", "bench_layer")
    py = os.path.join(a.venv, "bin", "python")
    env = dict(os.environ)
    cuda_rt = os.path.join(a.venv, "lib", "python3.11", "site-packages", "nvidia", "cuda_runtime", "lib")
    env["LD_LIBRARY_PATH"] = cuda_rt + ":" + env.get("LD_LIBRARY_PATH", "")

    rows = []
    for layer in a.layers:
        for n in a.n:
            ours = run_json(["taskset", "-c", cores, ours_bin, "--n", str(n), "--layer", layer,
                             "--threads", str(a.threads), "--reps", str(a.reps), "--json"])
            o3d = run_json(["taskset", "-c", cores, py, os.path.join("scripts", "open3d_layer_bench.py"),
                            "--n", str(n), "--layer", layer, "--threads", str(a.threads), "--reps", str(a.reps)],
                           env=env)
            ours_fwd = ours["search_ms"] + ours["stencil_ms"] + ours["fwd_ms"]
            ours_fb = ours["search_ms"] + ours["stencil_ms"] + ours["fwd_bwd_ms"]
            rows.append({"layer": layer, "n": n, "ours": ours, "open3d": o3d,
                         "fwd_ratio": ours_fwd / o3d["fwd_ms"], "fwd_bwd_ratio": ours_fb / o3d["fwd_bwd_ms"]})
            print(f"{layer:5} N={n:>7}: fwd ours {ours_fwd:8.1f} ms (search {ours['search_ms']:.1f}) vs Open3D "
                  f"{o3d['fwd_ms']:8.1f} ms (search {o3d['search_ms']:.1f}) -> {ours_fwd / o3d['fwd_ms']:.2f}x; "
                  f"fwd+bwd ours {ours_fb:8.1f} vs {o3d['fwd_bwd_ms']:8.1f} -> {ours_fb / o3d['fwd_bwd_ms']:.2f}x",
                  flush=True)
    with open(os.path.join(ROOT, a.out), "w") as f:
        json.dump(rows, f, indent=1)
    bad = [r for r in rows if r["fwd_ratio"] > 0.5 or r["fwd_bwd_ratio"] > 0.5]
    if bad:
        print(f"{len(bad)} of {len(rows)} rows above 0.5x Open3D", file=sys.stderr)


if __name__ == "__main__":
    main()
