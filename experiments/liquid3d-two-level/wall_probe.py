#!/usr/bin/env python3
"""Throw one particle at each wall of a 3D scene's box without gravity and see where it stops.

    python3 -m venv /var/tmp/v && /var/tmp/v/bin/pip install zstandard msgpack numpy
    cd configs && /var/tmp/v/bin/python ../experiments/liquid3d-two-level/wall_probe.py ../experiments/liquid3d-two-level/liquid3d-2levels-ft-ceiling.toml \\
        --checkpoint ../experiments/liquid3d-two-level/checkpoints/liquid3d-2levels-ft-fast-lowgrav/step800.ckpt \\
        --scene ../data/liquid3d-small-eval/test/sim_0001_00.msgpack.zst

The box (boundary particles and normals) comes from frame 0 of `--scene`. For each wall (the
ceiling, +x, the floor) and each speed of `--speeds` (m/s), one fluid particle starts 0.15 m in
front of that wall's first layer, in the middle of the box, moving straight at it; gravity is
zero, so the network's frame is the world's. `dmcf rollout` runs it for `--steps` steps, and
the report gives the furthest the particle got past the first layer (negative: it stopped in
front of it; a stopped particle rests about half a spacing in front) and its speed into the wall
per frame. With `--response GAP …`, instead: for a particle GAP m in front of each wall's first
layer, the network's one-step correction away from the wall (mm: the position after one step
less the explicit step x + dt v) at each speed of `--speeds` into it. Written because the 3D ASCC
loses particles through the ceiling in the stress suite while it holds the floor and the side
walls (README, *3D liquid, `-small`*).
"""
import argparse
import copy
import os
import subprocess
import tempfile

import numpy as np

from dataset_file import array, frames, put, save


def first_layer(box, normals, axis, sign):
    """The coordinate of the innermost boundary layer on the `sign` side of `axis`."""
    wall = box[normals[:, axis] * sign < -0.5][:, axis]
    if len(wall) == 0:
        raise SystemExit(f"the scene has no wall on the {'+' if sign > 0 else '-'}{'xyz'[axis]} side")
    return wall.min() if sign > 0 else wall.max()


def throw(args, f0, tmp, start, velocity, steps):
    """Roll out one particle from `start` at `velocity` (m/s) without gravity → [steps + 1, 3]."""
    f = copy.deepcopy(f0)
    put(f["pos"], start[None])
    put(f["vel"], velocity[None])
    for key in ("m", "viscosity"):
        put(f[key], array(f[key])[:1])
    put(f["grav"], np.zeros(3))
    scene = os.path.join(tmp, "probe.msgpack.zst")
    save(scene, [f])
    out = os.path.join(tmp, "out")
    checkpoint = ["--checkpoint", args.checkpoint] if args.checkpoint else []
    subprocess.run([args.dmcf, "rollout", args.config, *checkpoint, "--scene", scene, "--steps", str(steps),
                    "--out", out], check=True, stdout=subprocess.DEVNULL)
    path = [os.path.join(out, p) for p in os.listdir(out) if p.endswith(".msgpack.zst")][0]
    return np.stack([array(fr["pos"])[0] for fr in frames(path)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config")
    ap.add_argument("--checkpoint", help="default: the config's [weights], or its run's best.ckpt")
    ap.add_argument("--scene", required=True)
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--dt", type=float, default=0.02, help="frame time step, s (3D liquid: 0.02)")
    ap.add_argument("--response", type=float, nargs="+", metavar="GAP",
                    help="instead: the one-step correction away from each wall (mm) of a particle GAP m in "
                         "front of its first layer, at each speed of --speeds into it")
    ap.add_argument("--dmcf", default="dmcf")
    args = ap.parse_args()
    f0 = frames(args.scene)[0]
    box, normals = array(f0["box"]), array(f0["box_normals"])
    centre = (box.min(axis=0) + box.max(axis=0)) / 2
    walls = [("ceiling", 1, +1), ("side +x", 0, +1), ("floor", 1, -1)]
    with tempfile.TemporaryDirectory() as tmp:
        for name, axis, sign in walls:
            layer = first_layer(box, normals, axis, sign)
            direction = np.zeros(3)
            direction[axis] = sign
            for gap in args.response or []:
                start = centre.copy()
                start[axis] = layer - sign * gap
                # The correction is what the network adds to the explicit step x + dt v.
                away = [-(throw(args, f0, tmp, start, direction * v, 1)[1] - start - args.dt * v * direction)[axis]
                        * sign * 1000 for v in args.speeds]
                print(f"{name:8s} gap {gap:.3f} m: correction away from the wall at "
                      f"{', '.join(f'{v:g}' for v in args.speeds)} m/s: {' '.join(f'{c:.1f}' for c in away)} mm")
            if args.response:
                continue
            for v in args.speeds:
                start = centre.copy()
                start[axis] = layer - sign * 0.15
                x = throw(args, f0, tmp, start, direction * v, args.steps)[:, axis] * sign
                past = x.max() - layer * sign
                speed = np.diff(x) / args.dt
                print(f"{name:8s} {v:4.1f} m/s: furthest {past:+.3f} m past the first layer; speed into it "
                      f"per frame {' '.join(f'{s:.2f}' for s in speed)}")


if __name__ == "__main__":
    main()
