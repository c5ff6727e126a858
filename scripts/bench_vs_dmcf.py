#!/usr/bin/env python3
"""Our rollout of the published DMCF Liquid3d model against the original's, side by side in one run.

    python3 scripts/bench_vs_dmcf.py --venv VENV --src DMCF [--n 1500 10000] [--threads 1 2] [--steps 10] [--rounds 3]

For each scene (a block of N fluid particles at rest in DeepLagrangianFluids' box, 38,706 wall
points) and thread count it runs, alternately and pinned to the same cores (`taskset`), our
`dmcf rollout configs/dmcf-liquid3d-pretrained.toml` (RAYON_NUM_THREADS) and the original's
(scripts/dmcf_original_rollout.py: TF intra/inter-op threads), `--rounds` times each. It prints
the median seconds per step of each, the ratio (the original's time over ours: how many times
faster we are) and the largest position difference between the two rollouts after the last
step; the raw rows go to --out (default bench-dmcf.json) as JSON. No test depends on it.

The venv (Python 3.11; what the fixtures of ../shared/data/dmcf were made with):

    python3 -m venv VENV
    VENV/bin/pip install "tensorflow-cpu==2.20.*" "tf-keras==2.20.*" "open3d==0.20.*" \
        nvidia-cuda-runtime-cu12 msgpack msgpack-numpy zstandard safetensors pyyaml addict tqdm dm-tree scikit-learn
    apt install libusb-1.0-0        # open3d's wheel links it

The original's TF ops in open3d load libcudart.so.12 even on CPU: this script preloads the one of
the `nvidia-cuda-runtime-cu12` wheel (no GPU is used). DMCF is the authors' repository
(`git clone https://github.com/tum-pbs/DMCF`, commit 21c276a), with its published checkpoint in
`checkpoints/Liquid3d/`. Pause any background training first: both runs share the cores.
"""

import argparse
import glob
import json
import os
import re
import statistics
import subprocess
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--venv", required=True, help="venv with tensorflow-cpu 2.20, tf-keras 2.20, open3d 0.20")
    ap.add_argument("--src", required=True, help="checkout of tum-pbs/DMCF with checkpoints/Liquid3d")
    ap.add_argument("--n", type=int, nargs="+", default=[1500, 10000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--dmcf", help="our dmcf binary (default: build the release one)")
    ap.add_argument("--out", default="bench-dmcf.json")
    a = ap.parse_args()

    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    ours_bin = a.dmcf
    if ours_bin is None:
        subprocess.run(["cargo", "build", "--release", "--bin", "dmcf"], check=True, cwd=ROOT)
        ours_bin = os.path.join(target, "release", "dmcf")
    py = os.path.join(a.venv, "bin", "python")
    helper = os.path.join(ROOT, "scripts", "dmcf_original_rollout.py")
    env = dict(os.environ, TF_USE_LEGACY_KERAS="1")
    cudart = glob.glob(os.path.join(a.venv, "lib", "python3*", "site-packages", "nvidia", "cuda_runtime", "lib",
                                    "libcudart.so.12"))
    if not cudart:
        raise SystemExit(f"{a.venv}: no nvidia-cuda-runtime-cu12 wheel (libcudart.so.12), which open3d's TF ops load")
    env["LD_PRELOAD"] = cudart[0]

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.n:
            scene = os.path.join(tmp, f"block{n}.msgpack.zst")
            subprocess.run([py, helper, "make-scene", "--n", str(n), "--out", scene], check=True, env=env)
            for threads in a.threads:
                cores = ",".join(str(c) for c in range(threads))
                ours, theirs, diff = [], [], None
                for r in range(a.rounds):
                    out = os.path.join(tmp, f"ours{n}-{threads}-{r}")
                    run = subprocess.run(
                        ["taskset", "-c", cores, ours_bin, "rollout", "configs/dmcf-liquid3d-pretrained.toml",
                         "--scene", scene, "--steps", str(a.steps), "--out", out],
                        check=True, capture_output=True, text=True, cwd=ROOT,
                        env=dict(os.environ, RAYON_NUM_THREADS=str(threads)))
                    m = re.search(r"([0-9.]+) s per step", run.stdout)
                    if m is None:
                        raise SystemExit(f"no step time in our output:\n{run.stdout}{run.stderr}")
                    ours.append(float(m.group(1)))
                    pred = os.path.join(out, f"block{n}_pred.msgpack.zst")
                    o = subprocess.run(
                        ["taskset", "-c", cores, py, helper, "rollout", "--src", a.src, "--scene", scene,
                         "--steps", str(a.steps), "--threads", str(threads), "--ours", pred],
                        check=True, capture_output=True, text=True, env=env)
                    res = json.loads(o.stdout.strip().splitlines()[-1])
                    theirs.append(statistics.mean(res["seconds"]))
                    diff = res["max_pos_diff_vs_ours"]
                row = {"n": n, "threads": threads, "steps": a.steps, "ours_s": ours, "original_s": theirs,
                       "ours_median_s": statistics.median(ours), "original_median_s": statistics.median(theirs),
                       "max_pos_diff_per_step": diff}
                row["speedup"] = row["original_median_s"] / row["ours_median_s"]
                rows.append(row)
                print(f"N={n:>6} threads={threads}: ours {row['ours_median_s']:.3f} s/step, original "
                      f"{row['original_median_s']:.3f} s/step -> ours {row['speedup']:.2f}x faster; "
                      f"|dpos| after step {a.steps}: {diff[-1]:.1e} m", flush=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
