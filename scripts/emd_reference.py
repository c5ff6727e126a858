#!/usr/bin/env python3
"""Reference values for dmcf-data's exact EMD: POT's network-simplex `ot.emd2` on random point
sets (N = 100, 1000, 5000; 2D with z = 0 and 3D). Writes tests/fixtures/emd/emd_pot.safetensors
(the float32 point sets) and emd_pot.json (POT's values and timings).

    python3 -m venv /tmp/potenv && /tmp/potenv/bin/pip install pot numpy safetensors
    /tmp/potenv/bin/python scripts/emd_reference.py
"""
import json, os, platform, time

import numpy as np
import ot
from safetensors.numpy import save_file

out_dir = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "emd")
os.makedirs(out_dir, exist_ok=True)
tensors, cases = {}, []
for dims in (2, 3):
    for n in (100, 1000, 5000):
        rng = np.random.default_rng(1000 * dims + n)
        x = np.zeros((n, 3), np.float32)
        y = np.zeros((n, 3), np.float32)
        x[:, :dims] = rng.random((n, dims))
        # A perturbed and shuffled copy: like a prediction against its ground truth.
        y[:, :dims] = (x[:, :dims] + 0.02 * rng.standard_normal((n, dims))).astype(np.float32)
        y = y[rng.permutation(n)]
        name = f"d{dims}_n{n}"
        tensors[name + "_x"], tensors[name + "_y"] = x, y
        a = np.full(n, 1.0 / n)
        m = ot.dist(x.astype(np.float64), y.astype(np.float64))  # squared Euclidean
        t = time.perf_counter()
        value = ot.emd2(a, a, m, numItermax=10_000_000)
        secs = time.perf_counter() - t
        cases.append({"name": name, "dims": dims, "n": n, "emd2": float(value), "pot_seconds": secs})
        print(name, value, f"{secs:.3f} s")
save_file(tensors, os.path.join(out_dir, "emd_pot.safetensors"))
meta = {
    "what": "ot.emd2(a, b, M) with a = b = 1/N and M_ij = |x_i - y_j|^2 (float64 of the float32 points)",
    "versions": {"python": platform.python_version(), "pot": ot.__version__, "numpy": np.__version__},
    "cases": cases,
}
with open(os.path.join(out_dir, "emd_pot.json"), "w") as f:
    json.dump(meta, f, indent=1)
