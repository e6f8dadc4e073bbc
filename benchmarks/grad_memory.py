"""Reverse-mode memory of the calibration model against the number of steps.

For the 1-D and 2-D Panov model (``calibration.model.SpallModel``) this
compiles ``jax.grad`` of a scalar functional of the gauge trace with and
without checkpointing (``jax.checkpoint`` on each block of ``n_inner``
steps) and prints XLA's memory analysis of the compiled gradient (temporary
buffers, the part that grows with the steps), plus one timed forward and
gradient for the cost ratio::

    .venv/bin/python benchmarks/grad_memory.py
"""

from __future__ import annotations

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

from calibration.model import SpallModel  # noqa: E402
from jaxsph import api  # noqa: E402


def measure(dim, t_end, checkpoint, spacing="0.1 mm", time_it=False):
    cfg = api.config_for("panov", dim=dim, sph__spacing=spacing, extrusion__n_transverse=2)
    m = SpallModel(cfg, t_split=3.5, t_end=t_end, checkpoint=checkpoint)

    def f(th):
        return jnp.sum(m.trace({"spall_strength": th[0], "d_crit": th[1]}) ** 2)

    th = jnp.array([1.2, 0.007])
    g = jax.jit(jax.grad(f))
    comp = g.lower(th).compile()
    ma = comp.memory_analysis()
    row = dict(dim=dim, steps=m.n_outer * m.n_inner, checkpoint=checkpoint, n_particles=m.sim.meta["n_particles"],
               temp_MB=ma.temp_size_in_bytes / 1e6, args_MB=ma.argument_size_in_bytes / 1e6)
    if time_it:
        fj = jax.jit(f)
        fj(th).block_until_ready()
        comp(th).block_until_ready()
        def best(fn, clock):  # the best of 3 (the machine may be shared)
            ts = []
            for _ in range(3):
                t0 = clock(); fn(th).block_until_ready(); ts.append(clock() - t0)
            return min(ts)
        tf, tg = best(fj, time.perf_counter), best(comp, time.perf_counter)
        cf, cg = best(fj, time.process_time), best(comp, time.process_time)
        row.update(forward_s=tf, grad_s=tg, ratio=tg / tf, cpu_ratio=cg / cf)
    return row


def main():
    only = sys.argv[1:]  # e.g. "1:7.5" to measure one case (timed, with checkpointing)
    if only:
        for case in only:
            dim, t_end = case.split(":")
            r = measure(int(dim), float(t_end), True, time_it=True)
            print(r, flush=True)
        return 0
    print("| dim | steps (after t_split) | checkpoint | particles | temp MB | forward s | grad s | grad/forward "
          "(wall) | grad/forward (CPU time) |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    for dim, ends in ((1, (4.5, 5.5, 7.5)), (2, (4.5, 5.5))):
        for t_end in ends:
            for ck in (True, False):
                r = measure(dim, t_end, ck, time_it=(t_end == ends[-1]))
                print(f"| {r['dim']} | {r['steps']} | {r['checkpoint']} | {r['n_particles']} | {r['temp_MB']:.1f} | "
                      f"{r.get('forward_s', float('nan')):.2f} | {r.get('grad_s', float('nan')):.2f} | "
                      f"{r.get('ratio', float('nan')):.1f} | {r.get('cpu_ratio', float('nan')):.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
