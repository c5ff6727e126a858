"""Parameter count of LagrangeBench's GNS (lagrangebench 0.0.1, JAX/Haiku on CPU) for given
settings, to compare with ours (`dmcf inspect` prints our count; the test
`gns_parameter_count_matches_lagrangebench` in dmcf-core holds the numbers this printed).

Set-up: python3 -m venv venv && venv/bin/pip install lagrangebench "jax==0.4.20" "jaxlib==0.4.20"
        "dm-haiku==0.0.10"   (lagrangebench 0.0.1 needs Haiku 0.0.10, which needs jax < 0.4.24)
Run:    venv/bin/python scripts/gns_param_count.py --dims 2 --velocities 5 --force \
            --latent 128 --mlp-layers 3 --steps 10 --embedding 16 --types 2

LagrangeBench's `num_mlp_layers` counts the linear layers of an MLP (its default 2 is one hidden
layer); ours counts hidden layers (`[model.gns] hidden_layers`), so mlp-layers = hidden + 1.
Its node features are the velocity history, then the external force (our gravity feature,
`use_acc`), then the type embedding; `bound` (distances to a box's walls) is left out, as our
walls are particles.
"""
import argparse
import importlib.util
import pathlib
import sys
import types

import haiku as hk
import jax
import jax.numpy as jnp
import numpy as np


def lagrangebench_gns():
    """LagrangeBench's own `GNS` class, imported without the package's `__init__` (which pulls in
    jax-md, whose releases do not load beside the Haiku version lagrangebench 0.0.1 pins on
    Python 3.11): the package and its `models` subpackage are bare namespaces, and only
    `utils.py`, `models/base.py`, `models/utils.py` and `models/gns.py` run. Two imports the
    GNS does not use are bare modules too: `utils.py`'s pyvista (VTK output) and
    `models/utils.py`'s e3nn_jax (the equivariant models' irreps; it pulls in a flax that
    needs a newer jax)."""
    sys.modules.setdefault("pyvista", types.ModuleType("pyvista"))
    e3nn = types.ModuleType("e3nn_jax")
    e3nn.IrrepsArray = e3nn.Irreps = object
    sys.modules.setdefault("e3nn_jax", e3nn)
    root = pathlib.Path(importlib.util.find_spec("lagrangebench").submodule_search_locations[0])
    for name, path in [("lagrangebench", root), ("lagrangebench.models", root / "models")]:
        pkg = types.ModuleType(name)
        pkg.__path__ = [str(path)]
        sys.modules[name] = pkg
    from lagrangebench.models.gns import GNS

    return GNS


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dims", type=int, default=2)
    ap.add_argument("--velocities", type=int, default=5)
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--latent", type=int, default=128)
    ap.add_argument("--mlp-layers", type=int, default=3)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--embedding", type=int, default=16)
    ap.add_argument("--types", type=int, default=2)
    a = ap.parse_args()

    n, e = 5, 8
    feats = {
        "vel_hist": jnp.zeros((n, a.velocities * a.dims)),
        "rel_disp": jnp.zeros((e, a.dims)),
        "rel_dist": jnp.zeros((e, 1)),
        "senders": jnp.arange(e) % n,
        "receivers": (jnp.arange(e) + 1) % n,
    }
    if a.force:
        feats["force"] = jnp.zeros((n, a.dims))
    types = jnp.zeros((n,), dtype=jnp.int32)

    GNS = lagrangebench_gns()

    def f(x):
        return GNS(a.dims, a.latent, a.mlp_layers, a.steps, a.embedding, a.types)(x)

    params = hk.without_apply_rng(hk.transform(f)).init(jax.random.PRNGKey(0), (feats, types))
    count = sum(int(np.prod(p.shape)) for p in jax.tree_util.tree_leaves(params))
    print(count)


if __name__ == "__main__":
    main()
