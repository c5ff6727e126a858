"""A GNS forward pass of LagrangeBench's own model (lagrangebench 0.0.1, JAX/Haiku on CPU,
float32) with seeded random weights on a random 2D graph, written as the fixture
`tests/fixtures/gns/lagrangebench_forward.safetensors` (+ `.json`): the weights under Haiku's
names, the graph (node features, types, edge features, senders, receivers) and LagrangeBench's
output. The test `tests/gns_lagrangebench.rs` loads the weights into our GNS and compares.

Set-up: see scripts/gns_param_count.py (the same venv), plus `venv/bin/pip install safetensors`.
Run:    JAX_PLATFORMS=cpu venv/bin/python scripts/gns_lagrangebench_fixture.py OUT_DIR

The model: 2D, latent 32, 3 linear layers per MLP (`num_mlp_layers` 3: our hidden_layers 2),
3 message-passing steps, type embedding 16 over 2 types, node features 5 velocities + a force
(our gravity feature). The biases and LayerNorm parameters are drawn too (Haiku starts them at
0 and 1), so that every parameter's place is checked.
"""
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
from safetensors.numpy import save_file

sys.argv, out_dir = sys.argv[:1], pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
exec(open(pathlib.Path(__file__).with_name("gns_param_count.py")).read().split("def main")[0])

DIMS, LATENT, LAYERS, STEPS, EMBED, TYPES, VELS = 2, 32, 3, 3, 16, 2, 5


def graph(rng):
    n_fluid, n_wall = 24, 10
    pos = np.concatenate([rng.uniform(0, 0.05, (n_fluid, 2)), np.stack([np.linspace(-0.01, 0.06, n_wall), np.full(n_wall, -0.004)], 1)])
    radius = 0.0125
    senders, receivers, disp = [], [], []
    for i in range(len(pos)):
        for j in range(len(pos)):
            d = pos[j] - pos[i]
            if i != j and d @ d <= radius * radius:
                senders.append(j)
                receivers.append(i)
                disp.append(d / radius)
    disp = np.array(disp, np.float32)
    v = len(pos)
    feats = {
        "vel_hist": rng.normal(0, 1, (v, VELS * DIMS)).astype(np.float32),
        "force": np.tile(np.array([[0.3, -0.9]], np.float32), (v, 1)),
        "rel_disp": disp,
        "rel_dist": np.linalg.norm(disp, axis=1, keepdims=True).astype(np.float32),
        "senders": np.array(senders, np.int32),
        "receivers": np.array(receivers, np.int32),
    }
    types = np.array([0] * n_fluid + [1] * n_wall, np.int32)
    return feats, types


def main():
    GNS = lagrangebench_gns()
    rng = np.random.default_rng(47)
    feats, types = graph(rng)

    def f(x):
        return GNS(DIMS, LATENT, LAYERS, STEPS, EMBED, TYPES)(x)

    model = hk.without_apply_rng(hk.transform(f))
    jfeats = {k: jnp.asarray(v) for k, v in feats.items()}
    params = model.init(jax.random.PRNGKey(0), (jfeats, jnp.asarray(types)))
    # Every parameter random, biases and LayerNorm offsets/scales too.
    params = jax.tree_util.tree_map(lambda p: jnp.asarray(rng.normal(0, 0.3, p.shape), jnp.float32), params)
    params = {m: {k: (v + 1.0 if k == "scale" else v) for k, v in d.items()} for m, d in params.items()}
    acc = np.asarray(model.apply(params, (jfeats, jnp.asarray(types)))["acc"], np.float32)

    tensors = {f"param/{m}/{k}": np.asarray(v, np.float32) for m, d in params.items() for k, v in d.items()}
    tensors["graph/nodes"] = np.concatenate([feats["vel_hist"], feats["force"]], 1)
    tensors["graph/types"] = types.astype(np.int64)
    tensors["graph/edges"] = np.concatenate([feats["rel_disp"], feats["rel_dist"]], 1)
    tensors["graph/senders"] = feats["senders"].astype(np.int64)
    tensors["graph/receivers"] = feats["receivers"].astype(np.int64)
    tensors["acc"] = acc
    out_dir.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(out_dir / "lagrangebench_forward.safetensors"))
    import haiku, lagrangebench  # noqa: F401  (versions)
    from importlib.metadata import version

    meta = {
        "made_by": "scripts/gns_lagrangebench_fixture.py",
        "model": {"dims": DIMS, "latent": LATENT, "num_mlp_layers": LAYERS, "message_passing": STEPS,
                  "type_embedding": EMBED, "types": TYPES, "velocities": VELS},
        "nodes": int(len(types)), "edges": int(len(feats["senders"])),
        "versions": {p: version(p) for p in ["lagrangebench", "dm-haiku", "jax", "jaxlib", "numpy"]},
        "acc_max_abs": float(np.abs(acc).max()),
    }
    (out_dir / "lagrangebench_forward.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps(meta))


if __name__ == "__main__":
    main()
