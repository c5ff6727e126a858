#!/usr/bin/env python3
"""How a column network's error grows with the load on its floor, over the columns of one split.

    python3 -m venv /var/tmp/v && /var/tmp/v/bin/pip install zstandard msgpack numpy
    cd configs && dmcf eval ../experiments/column1d-widened/column1d-20k-widegrav.toml --set eval.dataset=../data/column1d-widegrav \\
        --set eval.split=valid --set eval.frames=99 --json /tmp/valid.json
    /var/tmp/v/bin/python ../experiments/column1d-widened/column_load.py /tmp/valid.json ../data/column1d-widegrav/valid

Each column's load is N·|g| (particles times gravity, m/s²): an antisymmetric output layer must
pass N g dt² per step through the pairs next to the floor (README, *Stress results*). The report
groups the `dmcf eval` report's per-scene max-density deviation and mean distance by that load
(columns read from frame 0 of each scene file: `pos` rows, `grav`) and lists the heaviest.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'scripts'))
from dataset_file import array, frames  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("eval_json", help="a `dmcf eval --json` report")
    ap.add_argument("split_dir", help="the directory of the scene files it evaluated")
    ap.add_argument("--heavy", type=float, default=600.0, help="N·|g| from which a column is heavy")
    ap.add_argument("--light", type=float, default=300.0, help="N·|g| below which a column is light")
    ap.add_argument("--top", type=int, default=6, help="list this many of the heaviest columns")
    args = ap.parse_args()

    rows = []
    for scene in json.load(open(args.eval_json))["scenes"]:
        f0 = frames(os.path.join(args.split_dir, scene["scene"]))[0]
        n = array(f0["pos"]).reshape(-1, 3).shape[0]
        g = float(np.linalg.norm(array(f0["grav"])))
        m = scene["mean"]
        rows.append((n * g, n, g, m["max_density_deviation"], m["mean_distance"]))
    if not rows:
        sys.exit("the report has no scenes")

    for name, group in [
        (f"heavy (N·g ≥ {args.heavy:g})", [r for r in rows if r[0] >= args.heavy]),
        (f"light (N·g < {args.light:g})", [r for r in rows if r[0] < args.light]),
        ("all", rows),
    ]:
        if group:
            dens = np.mean([r[3] for r in group])
            dist = np.mean([r[4] for r in group])
            print(f"{name:22s} {len(group):3d} columns  max-density deviation {dens:.3f}  mean distance {dist:.4f} m")
    print("heaviest:")
    for load, n, g, dens, dist in sorted(rows, reverse=True)[: args.top]:
        print(f"  N {n:2d}  g {g:4.1f}  N·g {load:6.1f}  max-density deviation {dens:.3f}  mean distance {dist:.4f} m")


if __name__ == "__main__":
    main()
