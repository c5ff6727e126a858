"""The original DMCF (TensorFlow + Open3D, tum-pbs/DMCF) rolling out a scene with its published
Liquid3d checkpoint; run by scripts/bench_vs_dmcf.py inside the venv its docstring describes.

    python dmcf_original_rollout.py make-scene --n 1500 --out scene.msgpack.zst
    python dmcf_original_rollout.py rollout --src DMCF --scene S --steps K --threads T [--ours PRED]

`make-scene` writes a lattice block of N fluid particles (0.05 m, at rest) in DeepLagrangianFluids'
default box (the 38,706 wall points of tests/fixtures/dlf/scene_small.safetensors) in the
original format. `rollout` steps it K times as the original's `run_sample.py` does (a
`tf.function` per step, the first call, which traces, not timed) and prints one JSON line: the
seconds of each timed step, and with `--ours`, the largest position difference to our rollout's
frames (`dmcf rollout` output) after each step.
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault("TF_USE_LEGACY_KERAS", "1")  # Keras 3 restores the checkpoint wrong
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import msgpack
import msgpack_numpy
import numpy as np
import zstandard

msgpack_numpy.patch()
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read_frames(path):
    with open(path, "rb") as f:
        return msgpack.unpackb(zstandard.ZstdDecompressor().decompress(f.read()), raw=False)


def make_scene(a):
    from safetensors.numpy import load_file

    st = load_file(os.path.join(ROOT, "tests", "fixtures", "dlf", "scene_small.safetensors"))
    box, normals = st["box"].astype(np.float32), st["box_normals"].astype(np.float32)
    lo, hi = box.min(0), box.max(0)
    side = int(np.ceil(a.n ** (1.0 / 3.0)))
    h = 0.05
    idx = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[: a.n]
    centre = (lo + hi) / 2
    start = np.array([centre[0] - side * h / 2, lo[1] + 0.3, centre[2] - side * h / 2])
    pos = (start + idx * h).astype(np.float32)
    if (pos < lo).any() or (pos > hi).any():
        sys.exit(f"a block of {a.n} particles does not fit the box {lo}..{hi}")
    n = len(pos)
    frame = {
        "box": box, "box_normals": normals, "frame_id": 0, "scene_id": f"block{n}",
        "pos": pos, "vel": np.zeros_like(pos), "m": np.full(n, 0.125, np.float32),
        "viscosity": np.full(n, 0.01, np.float32),
    }
    with open(a.out, "wb") as f:
        f.write(zstandard.ZstdCompressor().compress(msgpack.packb([frame], use_bin_type=True)))
    print(f"{a.out}: {n} fluid particles, {len(box)} wall particles")


def rollout(a):
    sys.path.insert(0, a.src)
    import tensorflow as tf

    tf.config.threading.set_intra_op_parallelism_threads(a.threads)
    tf.config.threading.set_inter_op_parallelism_threads(a.threads)
    tf.config.set_visible_devices([], "GPU")
    import models
    from o3d.utils import Config

    cfg = Config.load_from_file(os.path.join(a.src, "configs", "Liquid3d.yml"))
    ckpt = os.path.join(a.src, "checkpoints", "Liquid3d", "ckpt")
    args = argparse.Namespace(device="cpu", ckpt_path=ckpt)
    _, _, cfg_model = Config.merge_cfg_file(cfg, args, {})
    model = getattr(models, cfg.model.name)(**cfg_model)
    tf.train.Checkpoint(step=tf.Variable(1), model=model).restore(ckpt).expect_partial()

    @tf.function(reduce_retracing=True)
    def step(inputs):
        pos, vel = model(inputs, training=False)
        return pos, vel

    f0 = read_frames(a.scene)[0]
    pos = tf.convert_to_tensor(f0["pos"])
    vel = tf.convert_to_tensor(f0["vel"])
    acc = tf.zeros_like(pos) + tf.constant([[0.0, model.grav, 0.0]])
    box, normals = tf.convert_to_tensor(f0["box"]), tf.convert_to_tensor(f0["box_normals"])
    ours = read_frames(a.ours) if a.ours else None
    seconds, diffs = [], []
    for k in range(a.steps + 1):
        t0 = time.perf_counter()
        new_pos, new_vel = step([pos, vel, acc, None, box, normals])
        new_pos = new_pos.numpy()
        dt = time.perf_counter() - t0
        if k == 0:
            # The first call traces the graph (and restores the checkpoint's variables): it is
            # not a step of the rollout. Step from the start again.
            continue
        seconds.append(dt)
        pos, vel = tf.convert_to_tensor(new_pos), new_vel
        if ours is not None and k < len(ours):
            diffs.append(float(np.abs(new_pos - np.asarray(ours[k]["pos"])).max()))
    print(json.dumps({"seconds": seconds, "max_pos_diff_vs_ours": diffs}))


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make-scene")
    m.add_argument("--n", type=int, required=True)
    m.add_argument("--out", required=True)
    r = sub.add_parser("rollout")
    r.add_argument("--src", required=True, help="a checkout of tum-pbs/DMCF (21c276a)")
    r.add_argument("--scene", required=True)
    r.add_argument("--steps", type=int, default=10)
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--ours", help="our rollout of the same scene, to compare positions")
    a = ap.parse_args()
    make_scene(a) if a.cmd == "make-scene" else rollout(a)


if __name__ == "__main__":
    main()
