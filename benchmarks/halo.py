"""Explicit halos (``jaxsph.halo``, issue #14 item 5): halo size per shard
against N/k, the collectives in the compiled step of both sharded paths,
and (``--time``) the wall and CPU time of a short run on each path.

Usage (k host devices are made before JAX starts)::

    .venv/bin/python benchmarks/halo.py --devices 2 4 [--dim 1 2 3] [--time T] [--sizes-only]

Per case and device count it prints one line per path::

    panov 1-D N=136 k=2 R=68: halo rows/shard 2 (real need [1, 1]) = 0.029 N/k; ghosts/shard 0
    explicit: all-gather 4 [f64[136,1] x2 ...] all-reduce 9 collective-permute 6 ...

The HLO is that of one block of steps (``_advance`` with ``n_outer = 1``,
``n_inner = 1``) compiled for the sharded carry; the all-gathers are listed
with their result shapes (``[Npad, d]`` is the whole position or velocity
array).  ``--no-contact`` turns particle contact off (the bond path alone).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import resource
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

OPS = ("all-gather", "all-reduce", "collective-permute", "all-to-all", "reduce-scatter")


def collectives(text):
    """``{op: count}`` and the all-gathers' result shapes in an HLO text
    (the ``-start`` halves of async pairs, or the plain op)."""
    counts = collections.Counter()
    shapes = collections.Counter()
    for line in text.splitlines():
        m = re.search(r"=\s*(\(?[^=]*?\)?)\s+(" + "|".join(OPS) + r")(-start)?\(", line)
        if not m:
            continue
        counts[m.group(2)] += 1
        if m.group(2) == "all-gather":
            shapes[re.sub(r"\{[^}]*\}", "", m.group(1)).strip()] += 1
    return counts, shapes


def case(dim, spacing, contact, transverse=4):
    from jaxsph import api

    kw = dict(sph__spacing=spacing)
    if dim > 1:
        kw["extrusion__n_transverse"] = transverse
    cfg = api.config_for("panov", dim=dim, **kw)
    cfg = api.set_config(cfg, "damage.model", "none")
    if not contact:
        cfg = api.set_config(cfg, "contact.enabled", False)
    return api.build(cfg)


def hlo(s, halos):
    import jax

    from jaxsph import halo, parallel

    part, mesh = s.sharding.partition, s.sharding.mesh
    npad = part.n + part.n_pad
    if halos == "explicit":
        plan = s.sharding.halo
        low = halo._advance.lower(halo.placed(s.carry, mesh, npad), s.params, plan.geom, halo.local_static(s.static, plan), 1, 1, mesh, npad)
    else:
        low = parallel._advance.lower(s.carry, s.params, s.geom, s.static, 1, 1, mesh, npad, part.contact)
    del jax
    t0 = time.perf_counter()
    text = low.lowered.compile().as_text()  # eqx.filter_jit: the jax.stages.Lowered inside
    return collectives(text) + (time.perf_counter() - t0,)


def timed(sim, k, halos, t_end):
    from jaxsph import parallel
    from jaxsph.time import driver

    t0, c0 = time.perf_counter(), time.process_time()
    if halos == "unsharded":
        driver.run(sim, t_end, t_end / 10)
    else:
        parallel.run(sim, t_end, t_end / 10, devices=k, halos=halos)
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--devices", type=int, nargs="+", default=[2, 4])
    ap.add_argument("--dim", type=int, nargs="+", default=[1])
    ap.add_argument("--spacing", default=None, help="default: 0.2 mm (1-D), 0.5 mm (2-D), 1 mm (3-D)")
    ap.add_argument("--no-contact", action="store_true")
    ap.add_argument("--sizes-only", action="store_true", help="halo sizes only (no compilation)")
    ap.add_argument("--transverse", type=int, default=4, help="particles across (2-D, 3-D; extrusion.n_transverse)")
    ap.add_argument("--time", type=float, default=0.0, help="also time a run to this many µs on each path")
    a = ap.parse_args(argv)
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={max(a.devices)}"
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxsph import parallel

    for dim in a.dim:
        spacing = a.spacing or {1: "0.2 mm", 2: "0.5 mm", 3: "1 mm"}[dim]
        sim = case(dim, spacing, not a.no_contact, a.transverse)
        if a.time:
            w, c = timed(sim, 1, "unsharded", a.time)
            print(f"panov {dim}-D N={sim.static.n} unsharded: {w:.1f} s wall, {c:.1f} s CPU "
                  f"(load {os.getloadavg()[0]:.2f})")
        for k in a.devices:
            s = parallel.shard(sim, k, halos="explicit")
            plan, part = s.sharding.halo, s.sharding.partition
            npad = part.n + part.n_pad
            print(f"panov {dim}-D N={part.n} (padded {npad}) k={k} R={plan.rows}: halo rows/shard {plan.halo_rows} "
                  f"(real need {list(plan.need)}) = {plan.halo_rows / plan.rows:.3f} N/k; ghosts/shard "
                  f"{plan.n_ghost_local} of {part.n_ghost}; contact {'on' if sim.static.contact else 'off'}")
            for halos in () if a.sizes_only else ("explicit", "gspmd"):
                sk = s if halos == "explicit" else parallel.shard(sim, k, halos="gspmd")
                counts, shapes, t_c = hlo(sk, halos)
                txt = " ".join(f"{op} {counts[op]}" for op in OPS if counts[op])
                print(f"  {halos:8s}: {txt or 'no collectives'}; all-gather results: {dict(shapes)} "
                      f"(compiled in {t_c:.1f} s)")
                if a.time:
                    w, c = timed(sim, k, halos, a.time)
                    print(f"  {halos:8s}: {a.time} us run {w:.1f} s wall, {c:.1f} s CPU (load "
                          f"{os.getloadavg()[0]:.2f})")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB")


if __name__ == "__main__":
    main()
