"""GPU estimate from the compiled CPU step (issue #14 item 6, no GPU lent).

Compiles the scanned step (:func:`jaxsph.time.scan.advance`, ``--steps``
steps) of the throughput block (``benchmarks/throughput.py``: OFHC copper
cube, deforming velocity field) for this machine's CPU backend and reads
XLA's own numbers for it:

- ``cost_analysis()``: flops and bytes accessed per step (the sum over the
  HLO ops of what each reads and writes: an upper bound of the memory
  traffic, since a GPU fuses at least as much as the CPU backend does);
- ``memory_analysis()``: output and temporary bytes; with the simulation's
  own arrays, the device memory a run needs (besides the set-up).

From these, per particle, it prints the bandwidth-bound step time and the
largest N that fits for one GPU model (default: H100 SXM, 3.35 TB/s HBM3,
80 GB; NVIDIA's data sheet).  These are estimates, not measurements: a
gather-bound SPH step typically reaches a fraction of the peak bandwidth;
the table gives the time at 100 %, 50 % and 25 % of it.

Usage::

    .venv/bin/python benchmarks/gpu_estimate.py --n 27000 --dtype float32 --contact off
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def _nbytes(tree) -> int:
    import jax

    return sum(x.nbytes for x in jax.tree_util.tree_leaves(tree) if hasattr(x, "nbytes"))


def analyse(n: int, dtype: str, contact: bool, steps: int) -> dict:
    import equinox as eqx
    import jax

    from profile_step import build
    from jaxsph.time import scan

    sim = build(n, dtype)
    c, p, g, s = sim.carry, sim.params, sim.geom, sim.static
    s = dataclasses.replace(s, contact=contact)
    dyn, stat = eqx.partition((c, p, g), eqx.is_array)
    fn = jax.jit(lambda dyn: scan._advance.__wrapped__(*eqx.combine(dyn, stat), s, 1, steps, gauges_only=False,
                                                        checkpoint=False))
    comp = fn.lower(dyn).compile()
    cost = comp.cost_analysis()
    cost = (cost[0] if isinstance(cost, (list, tuple)) else cost) or {}
    mem = comp.memory_analysis()
    N = int(sim.meta["n_particles"])
    return {
        "N": N, "bonds": int(sim.meta["n_bonds"]), "dtype": dtype, "contact": contact,
        # the scan body is counted once by the cost analysis (a while loop), i.e. per step
        "flops_per_particle_step": cost.get("flops", float("nan")) / N,
        "bytes_per_particle_step": cost.get("bytes accessed", float("nan")) / N,
        # what stays on the device: the whole simulation (arrays the step does not read included),
        # the scan's output carry and XLA's temporaries
        "device_bytes_per_particle": (_nbytes((c, p, g)) + mem.output_size_in_bytes + mem.temp_size_in_bytes) / N,
        "temp_bytes_per_particle": mem.temp_size_in_bytes / N,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=27000)
    ap.add_argument("--dtype", default="float32,float64")
    ap.add_argument("--contact", default="off",
                    help="off (default) or off,on; with contact on the blocked rebuild is a lax.map whose body "
                         "the cost analysis counts once, so those bytes are a lower bound")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--bandwidth", type=float, default=3.35e12, help="B/s (H100 SXM HBM3: 3.35e12)")
    ap.add_argument("--memory", type=float, default=80e9, help="device memory, B (H100: 80 GB)")
    a = ap.parse_args(argv)
    if "float64" in a.dtype:
        from jaxsph.precision import require_float64
        require_float64("gpu_estimate")
    print(f"# GPU estimate from the CPU-compiled step: bandwidth {a.bandwidth:.3g} B/s, memory {a.memory:.3g} B")
    print("| dtype | contact | N compiled | bytes/particle-step | flops/particle-step | device B/particle "
          "| N that fits | s/step at 1e6 (100 % / 50 % / 25 % of bandwidth) | particle-steps/s at 50 % |")
    print("|---|---|---:|---:|---:|---:|---:|---|---:|")
    for dt in a.dtype.split(","):
        for ct in a.contact.split(","):
            r = analyse(a.n, dt, ct == "on", a.steps)
            b = r["bytes_per_particle_step"]
            t = [1e6 * b / (a.bandwidth * f) for f in (1.0, 0.5, 0.25)]
            fits = a.memory / r["device_bytes_per_particle"]
            ct_label = ct if ct == "off" else "on (rebuild: one block counted)"
            print(f"| {dt} | {ct_label} | {r['N']} | {b:.3g} | {r['flops_per_particle_step']:.3g} | "
                  f"{r['device_bytes_per_particle']:.3g} | {fits:.2g} | {t[0]:.3g} / {t[1]:.3g} / {t[2]:.3g} | "
                  f"{1e6 / t[1]:.3g} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
