#!/usr/bin/env python3
"""Does a column under load compress, or jitter? The spacing of a 1D column rollout, bottom and top.

    python3 -m venv /var/tmp/v && /var/tmp/v/bin/pip install zstandard msgpack numpy
    # the 40-particle test column at rest, with gravity 30 m/s² instead of its own 10:
    /var/tmp/v/bin/python experiments/column1d-widened/column_jitter.py scene data/column1d-eval/test/sim_0002_00.msgpack.zst \\
        /tmp/col40-g30.msgpack.zst --gravity 30
    cd configs && dmcf rollout ../experiments/column1d-widened/column1d-20k-widegrav-outr4.toml --scene /tmp/col40-g30.msgpack.zst \\
        --steps 200 --out /tmp/roll-g30
    /var/tmp/v/bin/python ../experiments/column1d-widened/column_jitter.py report /tmp/roll-g30/col40-g30_pred.msgpack.zst

`report` sorts the particles by their initial height and looks at the gaps between neighbours
from frame `--from` on: the column's height (a column that compresses gets shorter), the mean
gap, and how much the gaps of the bottom and top `--band` particles move about (standard
deviation over time), the bottom's rms velocity, the smallest gap, and how the bottom's gap
noise is spread over time: its lag-1 autocorrelation and the share of its power above 0.4
cycles per step (a pair mode flipping every step sits at 0.5). The max-density error of the
stress suite follows the smallest gap: ρ = Σ (1 − d²/r0²)³ with r0 = 2 spacings makes a 10 %
shorter gap about 9 % more density.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'scripts'))
from dataset_file import array, frames, put, save  # noqa: E402


def scene(args):
    f0 = frames(args.input)[0]
    g = f0.get("grav")
    if g is None:
        sys.exit(f"{args.input}: frame 0 has no `grav` field to replace")
    put(g, np.array([0.0, -args.gravity, 0.0]))
    save(args.output, [f0])
    print(f"{args.output}: frame 0 of {args.input} with gravity {-args.gravity} m/s² along y")


def report(args):
    for path in args.rollouts:
        fr = frames(path)
        y = np.array([array(f["pos"]).reshape(-1, 3)[:, 1] for f in fr], dtype=np.float64)
        v = np.array([array(f["vel"]).reshape(-1, 3)[:, 1] for f in fr], dtype=np.float64)
        if y.shape[1] < 2 * args.band + 1 or len(fr) <= args.start + 2:
            sys.exit(f"{path}: {y.shape[1]} particles, {len(fr)} frames: too few for --band {args.band} --from {args.start}")
        order = np.argsort(y[0])
        y, v = y[:, order], v[:, order]
        gaps = np.diff(y, axis=1)[args.start :] * 1e3  # mm
        b = args.band
        dev = gaps[:, :b] - gaps[:, :b].mean(axis=0)
        lag1 = (dev[1:] * dev[:-1]).sum() / np.sqrt((dev[1:] ** 2).sum() * (dev[:-1] ** 2).sum() + 1e-30)
        power = (np.abs(np.fft.rfft(dev, axis=0)) ** 2).sum(axis=1)
        freq = np.fft.rfftfreq(dev.shape[0])
        fast = power[freq > 0.4].sum() / max(power.sum(), 1e-30)
        h0, h = (y[0, -1] - y[0, 0]) * 1e3, (y[args.start :, -1] - y[args.start :, 0]).mean() * 1e3
        print(
            f"{os.path.basename(path)}: {y.shape[1]} particles, frames {args.start}-{len(fr) - 1}: "
            f"height {h:.1f} mm (frame 0: {h0:.1f}), mean gap {gaps.mean():.2f} mm; "
            f"gap std bottom {b} {gaps[:, :b].std(axis=0).mean():.2f} mm, top {b} {gaps[:, -b:].std(axis=0).mean():.2f} mm; "
            f"bottom rms velocity {np.sqrt((v[args.start :, :b] ** 2).mean()):.3f} m/s; smallest gap {gaps.min():.2f} mm; "
            f"bottom gap noise: lag-1 autocorrelation {lag1:.2f}, power above 0.4 cycles/step {fast:.2f}"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("scene", help="frame 0 of a column scene file with another gravity")
    s.add_argument("input")
    s.add_argument("output")
    s.add_argument("--gravity", type=float, required=True, help="|g|, m/s², pointing to -y")
    r = sub.add_parser("report", help="the spacing statistics of rollouts (`dmcf rollout` output files)")
    r.add_argument("rollouts", nargs="+")
    r.add_argument("--from", dest="start", type=int, default=100, help="first frame to look at")
    r.add_argument("--band", type=int, default=14, help="particles counted as the bottom / top")
    args = ap.parse_args()
    scene(args) if args.cmd == "scene" else report(args)


if __name__ == "__main__":
    main()
