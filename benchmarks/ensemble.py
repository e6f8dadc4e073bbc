"""Ensemble cost: B parameter sets in one vmapped scan (``jaxsph.ensemble``)
against B sequential runs of the same compiled single run.

Panov 1-D (0.1 mm, damage on, 10 µs, 2000 steps), members differing in
Σ (0.8–1.6 GPa) and the impact velocity (280–330 m/s).  Prints, for B = 1,
4, 16: the wall time of the vmapped run and of B sequential runs (compiled
beforehand, compile time excluded), and XLA's memory analysis of each
compiled function (arguments + outputs + temporaries: what the run needs
on the device)::

    .venv/bin/python benchmarks/ensemble.py [--spacing "0.1 mm"] [--t-end 10] [--B 1 4 16]
"""

from __future__ import annotations

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxsph import api  # noqa: E402
from jaxsph.ensemble import member_inputs  # noqa: E402
from jaxsph.sph.neighbours import ENSEMBLE_AXIS  # noqa: E402
from jaxsph.time.scan import advance  # noqa: E402


def _mb(ma):
    return (ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes) / 1e6, \
        ma.temp_size_in_bytes / 1e6


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--spacing", default="0.1 mm")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--B", type=int, nargs="+", default=[1, 4, 16])
    a = ap.parse_args(argv)
    cfg = api.config_for("panov", dim=1, sph__spacing=a.spacing)
    sim = api.build(cfg)
    out_dt = 0.05
    n_inner = int(round(out_dt / sim.dt))
    n_outer = int(round(a.t_end / out_dt))
    geom, static = sim.geom, sim.static
    p_static = eqx.partition(sim.params, eqx.is_array)[1]

    def one(c, pa):
        return advance(c, eqx.combine(pa, p_static), geom, static, n_outer, n_inner)

    f1 = jax.jit(one)
    fB = jax.jit(jax.vmap(one, axis_name=ENSEMBLE_AXIS))
    print(f"Panov 1-D, {a.spacing}, N = {static.n}, {n_outer * n_inner} steps, {jax.devices()[0].platform}")
    print("| B | vmapped s | sequential s | vmapped / sequential | vmapped MB (temp MB) | one run MB (temp MB) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for B in a.B:
        vals = {"damage.spall_strength": np.linspace(0.8, 1.6, B), "flyer.velocity": np.linspace(280.0, 330.0, B)}
        pb, cb, _ = member_inputs(sim, vals)
        pa = eqx.filter(pb, eqx.is_array)
        cB = fB.lower(cb, pa).compile()
        c1 = f1.lower(jax.tree_util.tree_map(lambda x: x[0], cb), jax.tree_util.tree_map(lambda x: x[0], pa)).compile()
        mB, tB = _mb(cB.memory_analysis())
        m1, t1 = _mb(c1.memory_analysis())
        t0 = time.perf_counter()
        outB = cB(cb, pa)
        jax.block_until_ready(outB)
        tv = time.perf_counter() - t0
        t0 = time.perf_counter()
        seq = []
        for j in range(B):
            o = c1(jax.tree_util.tree_map(lambda x: x[j], cb), jax.tree_util.tree_map(lambda x: x[j], pa))
            jax.block_until_ready(o)
            seq.append(o)
        ts = time.perf_counter() - t0
        err = max(float(jnp.max(jnp.abs(outB[1][1][j] - seq[j][1][1])) / jnp.max(jnp.abs(seq[j][1][1])))
                  for j in range(B))
        over = bool(np.any(np.asarray(outB[0].clist.overflow)))
        print(f"| {B} | {tv:.2f} | {ts:.2f} | {tv / ts:.2f} | {mB:.1f} ({tB:.1f}) | {m1:.1f} ({t1:.1f}) |"
              f"  <!-- max gauge diff {err:.1e} of peak, overflow {over} -->", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
