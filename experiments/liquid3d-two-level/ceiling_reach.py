#!/usr/bin/env python3
"""How close the fluid of a dataset's scenes comes to the box's ceiling.

    python3 -m venv /var/tmp/v && /var/tmp/v/bin/pip install zstandard msgpack numpy
    /var/tmp/v/bin/python experiments/liquid3d-two-level/ceiling_reach.py 'data/liquid3d-small-widegrav/train/*.zst'

Per glob: the ceiling's first layer (the lowest boundary particles whose normals point down),
the per-scene maximum fluid height (min / median / max over scenes), how many scenes come
within 0.05 m of that layer, and how often the fluid runs into it: the particle-frames within
0.06 m of it moving up faster than 0.5 m/s. Written to check whether the 3D stress failures through the
ceiling come from training data that never reach it (README, *3D liquid, `-small`*).
"""
import glob
import sys

import numpy as np

from dataset_file import array, frames


for pattern in sys.argv[1:]:
    tops = []
    rising, particle_frames = 0, 0
    for path in sorted(glob.glob(pattern)):
        fr = frames(path)
        box, normals = array(fr[0]["box"]), array(fr[0]["box_normals"])
        ceiling = box[normals[:, 1] < -0.5][:, 1].min()
        tops.append(max(array(f["pos"])[:, 1].max() for f in fr))
        for f in fr:
            y, vy = array(f["pos"])[:, 1], array(f["vel"])[:, 1]
            rising += int(np.sum((y > ceiling - 0.06) & (vy > 0.5)))
            particle_frames += len(y)
    near = sum(t > ceiling - 0.05 for t in tops)
    print(f"{pattern}: ceiling's first layer y = {ceiling:.3f} m; max fluid y per scene "
          f"min / median / max {np.min(tops):.3f} / {np.median(tops):.3f} / {np.max(tops):.3f} m; "
          f"{near} of {len(tops)} scenes within 0.05 m of it; {rising} of {particle_frames} "
          f"particle-frames ({100 * rising / particle_frames:.2f} %) within 0.06 m of it rising "
          f"faster than 0.5 m/s")
