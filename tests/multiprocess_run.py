"""One process of ``tests/test_multiprocess.py``: a Panov 1-D run and a
gradient through the sharded scan, in a run of ``nproc`` processes
(``nproc = 1``: the unsharded reference).  Process 0 writes the results as
JSON to ``out``.

    python tests/multiprocess_run.py NPROC PROCESS_ID PORT OUT
"""

import dataclasses
import json
import sys

nproc, pid, port, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
from jaxsph import parallel  # noqa: E402

if nproc > 1:
    assert parallel.initialize(f"127.0.0.1:{port}", nproc, pid)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxsph import api, halo  # noqa: E402
from jaxsph.time import driver, scan  # noqa: E402

cfg = api.set_config(api.config_for("panov", dim=1, sph__spacing="0.2 mm"), "damage.model", "none")
sim = api.build(cfg)
lines = []
kw = dict(chunk_steps=150, log=lines.append)  # several chunks: the log gathers the state after each
r = driver.run(sim, 5.0, 0.05, **kw) if nproc == 1 else parallel.run(sim, 5.0, 0.05, **kw)
res = {"processes": jax.process_count(), "devices": len(jax.devices()), "local": len(jax.local_devices()),
       "gauges": {k: np.asarray(v).tolist() for k, v in r.gauges.items()}, "energy": np.asarray(r.energy).tolist(),
       "u": np.asarray(r.sim.carry.state.u).tolist(), "v": np.asarray(r.sim.carry.state.v).tolist(),
       "log_lines": len(lines), "last_line": lines[-1]}

# d/da of the pressures' and gauges' sums of squares after 150 steps (the impact at 0.67 µs) with the initial velocity scaled by a (every
# array an argument: a jitted function may not close over arrays that span other processes)
n_outer, n_inner = 10, 15
if nproc == 1:
    args = (sim.carry, sim.params, sim.geom)

    def run_blocks(c, p, g):
        return scan.advance(c, p, g, sim.static, n_outer, n_inner, gauges_only=True)
else:
    s = parallel.shard(sim)
    args = (s.carry, s.params, s.sharding.halo.geom)

    def run_blocks(c, p, g):
        plan = dataclasses.replace(s.sharding.halo, geom=g)
        return halo.advance(c, p, s.static, n_outer, n_inner, plan=plan, mesh=s.sharding.mesh, npad=s.static.n,
                            gauges_only=True)


def loss(a, c, p, g):
    c = eqx.tree_at(lambda t: t.state.v, c, c.state.v * a)
    c, gauges = run_blocks(c, p, g)
    return jnp.sum(c.state.p ** 2) + jnp.sum(gauges ** 2)


val, grad = eqx.filter_jit(jax.value_and_grad(loss))(jnp.asarray(1.0), *args)
res["loss"], res["grad"] = float(val), float(grad)
if nproc == 1:  # the reference gradient against a central difference
    f = eqx.filter_jit(loss)
    h = 1e-5
    res["fd"] = float((f(jnp.asarray(1.0 + h), *args) - f(jnp.asarray(1.0 - h), *args)) / (2 * h))
if pid == 0:
    with open(out, "w") as f:
        json.dump(res, f)
print("done", pid, flush=True)
