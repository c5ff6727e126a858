#!/usr/bin/env python3
"""How often the fluid of a dataset's scenes runs into each kind of wall, seen from gravity.

    python3 -m venv /var/tmp/v && /var/tmp/v/bin/pip install zstandard msgpack numpy scipy
    /var/tmp/v/bin/python experiments/liquid3d-two-level/wall_impacts.py 'data/liquid3d-small-widegrav/train/*.zst'

The 3D network normalises rotation (`[model] rotation_normalisation`): every scene is turned so
that its gravity points to -y, and the identity is used without gravity. In that frame a wall is a
*ceiling* when its normal (pointing into the fluid) is within 60 degrees of gravity, a *floor* when
within 60 degrees of the opposite, and a *side* otherwise; without gravity, down is -y, as for the
network. An impact is a particle-frame whose nearest boundary particle is closer than `--near`
metres and which moves into that wall (against its normal) faster than each speed of `--speeds`
m/s; `few` counts those with at most 3 other fluid particles within 0.1 m (the network's first
radius), the droplets a wall has to stop on its own. Written because the 3D stress failures lose
particles through the ceiling (README, *3D liquid, `-small`*).
"""
import argparse
import glob

import numpy as np
from scipy.spatial import cKDTree

from dataset_file import array, frames


def wall_kind(normal_along_gravity):
    """[N] cosines between wall normal and gravity → 'ceiling' / 'side' / 'floor' per row."""
    kind = np.full(normal_along_gravity.shape, "side", dtype=object)
    kind[normal_along_gravity > 0.5] = "ceiling"
    kind[normal_along_gravity < -0.5] = "floor"
    return kind


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("globs", nargs="+")
    ap.add_argument("--near", type=float, default=0.075)
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 1.5])
    args = ap.parse_args()
    kinds = ["ceiling", "side", "floor"]
    for pattern in args.globs:
        paths = sorted(glob.glob(pattern))
        if not paths:
            raise SystemExit(f"{pattern}: no files")
        counts = {(k, s, few): 0 for k in kinds for s in args.speeds for few in (False, True)}
        particle_frames = 0
        for path in paths:
            fr = frames(path)
            box, normals = array(fr[0]["box"]), array(fr[0]["box_normals"])
            g = array(fr[0]["grav"]).astype(np.float64)
            down = g / np.linalg.norm(g) if np.linalg.norm(g) > 1e-9 else np.array([0.0, -1.0, 0.0])
            walls = cKDTree(box)
            for f in fr:
                x, v = array(f["pos"]), array(f["vel"])
                particle_frames += len(x)
                dist, nearest = walls.query(x)
                n = normals[nearest]
                into = -(v * n).sum(axis=1)
                kind = wall_kind((n * down).sum(axis=1))
                fluid = np.array([len(l) - 1 for l in cKDTree(x).query_ball_point(x, 0.1)])
                for k in kinds:
                    for s in args.speeds:
                        hit = (kind == k) & (dist < args.near) & (into > s)
                        counts[(k, s, False)] += int(hit.sum())
                        counts[(k, s, True)] += int((hit & (fluid <= 3)).sum())
        cells = ", ".join(
            f"{k} >{s:g} m/s {counts[(k, s, False)]} (few {counts[(k, s, True)]})"
            for k in kinds for s in args.speeds)
        print(f"{pattern}: {len(paths)} scenes, {particle_frames} particle-frames; impacts: {cells}")


if __name__ == "__main__":
    main()
