"""XLA's memory analysis of the 3-D Mock–Holt coupled chunk at several
spacings with the list capacities of a measured run (issue #13): the device
memory ``A + B N`` a run needs, for the GPU estimate.  Compiles only (no
steps).

Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/mock_holt_3d_memory.py --bench runs/mh3d/9mm5_dmg/bench.json 9.5 6
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", required=True, help="bench.json of a measured run (its final capacities)")
    ap.add_argument("spacings", nargs="+", type=float, help="mm")
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args(argv)
    import equinox as eqx
    import jax

    from jaxsph import api
    from jaxsph.solvers import coupling, ulsph
    from jaxsph.sph.ghosts import extended_positions

    b = json.load(open(a.bench))
    rows = []
    for sp in a.spacings:
        t0 = time.perf_counter()
        cfg = api.config_for("mock-holt")
        sets = {"run.dim": 3, "sph.spacing": sp}
        sets.update(dict(kv.split("=", 1) for kv in a.set))
        for k, v in sets.items():
            cfg = api.set_config(cfg, k, v)
        sim = api.build(cfg)
        ust = dataclasses.replace(sim.ul.static, capacity=b["ul_capacity"], cell_capacity=b["ul_cell_capacity"])
        xs = dataclasses.replace(sim.xs, capacity=b["cross_capacity"], cell_capacity=b["cross_cell_capacity"])
        st = sim.ul.carry.state
        nl, rb = ulsph.build_neighbours(st.x, st.h, sim.ul.params.kernel, sim.ul.geom, ust)
        ulc = ulsph.ULCarry(state=st, nl=nl, r_build=rb, errors=sim.ul.carry.errors, step=sim.ul.carry.step)
        x_tl = extended_positions(sim.tl.geom.X + sim.tl.carry.state.u, sim.ip)
        xl = coupling._initial_cross_list(st, x_tl, sim.ul.params, sim.ul.geom, ust, sim.tl.geom, sim.tl.static.n,
                                          sim.ip, xs, xs.capacity)
        carry = coupling.CoupledCarry(ul=ulc, tl=sim.carry.tl, xl=xl, step=sim.carry.step)
        args = (carry, sim.ul.params, sim.ul.geom, ust, sim.tl.params, sim.tl.geom, sim.tl.static, sim.ip, xs, 1, 1)
        dyn, stat = eqx.partition(args, eqx.is_array)
        fn = jax.jit(lambda d: coupling.advance_coupled.__wrapped__(*eqx.combine(d, stat)))
        mem = fn.lower(dyn).compile().memory_analysis()
        n = sim.meta["n_case"] + sim.meta["n_products"]
        tot = mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes
        row = dict(spacing_mm=sp, n=n, n_case=sim.meta["n_case"], n_products=sim.meta["n_products"],
                   temp=int(mem.temp_size_in_bytes), args=int(mem.argument_size_in_bytes),
                   out=int(mem.output_size_in_bytes), total=int(tot), per_particle=tot / n,
                   seconds=time.perf_counter() - t0)
        print(json.dumps(row), flush=True)
        rows.append(row)
    if len(rows) >= 2:
        import numpy as np

        N = np.array([r["n"] for r in rows], float)
        M = np.array([r["total"] for r in rows], float)
        B, A = np.polyfit(N, M, 1)
        print(json.dumps(dict(fixed_bytes=A, bytes_per_particle=B)))


if __name__ == "__main__":
    main()
