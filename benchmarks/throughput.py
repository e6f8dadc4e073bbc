"""Throughput benchmark: a deforming 3-D OFHC copper block of N particles.

For every (N, dtype) configuration, in a fresh subprocess (so the peak RSS is
per configuration), this script

1. builds a cubic lattice of ``side**3 ≈ N`` particles (spacing 0.05 cm) with
   :func:`jaxsph.builder.assemble` (one body, no gauges, contact enabled unless ``--contact off``),
2. gives it a small deforming velocity field (a converging ramp along x of
   ±30.4 m/s at the faces, a shear ramp along y, and 1 % random noise),
3. times a first :func:`jaxsph.time.step.advance` call (compile + run) and a
   second call of the same shape (steady state) with
   :func:`jax.block_until_ready`,

and prints one Markdown table.  ``jit_s`` is (first call) − (second call), so
it is noisy where one call's run time dwarfs the compilation (large N).  A
contact-list overflow in the first call grows the list and re-runs it, as the
driver does; the table notes it.

Usage::

    .venv/bin/python benchmarks/throughput.py                      # defaults
    .venv/bin/python benchmarks/throughput.py --sizes 1000,10000 --steps 50 --dtypes float32
    .venv/bin/python benchmarks/throughput.py --one 1000 float64 --steps 20   # one config, JSON line
    .venv/bin/python benchmarks/throughput.py --contact off --damage cochran-banner

``--steps`` is one integer for every size or a comma list, one per size
(default ``100,50,20`` for the default sizes ``1000,10000,100000``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

MARK = "@@THROUGHPUT@@ "
SPACING = 0.05  # cm
V0 = 0.0304  # cm/µs = 304 m/s


def _tree_bytes(tree) -> int:
    import jax

    return int(sum(getattr(x, "nbytes", 0) for x in jax.tree_util.tree_leaves(tree)))


def _rss_mb() -> float:
    # Linux: ru_maxrss in KiB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _damage_model(damage, dtype):
    """Σ = 1000 GPa: the damage code path runs every step (traction, growth,
    pair max, (1 - D)-weighted correction matrix, damage-weighted contact) but
    no bond breaks, so the step cost is comparable with the undamaged run
    (with breaking bonds the cost is that of the contact pairs they create)."""
    from jaxsph import registry

    return registry.damage_from(damage, dtype=dtype, spall_strength=10.0, d_crit=0.007)


def run_one(n_target: int, dtype_name: str, steps: int, seed: int = 0, damage: str = "none",
            contact: bool = True, lean: bool | None = None) -> dict:
    """One configuration; ``lean`` (default: N >= 500,000) frees the initial
    carry before the timed call (memory at 1e6 particles)."""
    import dataclasses

    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxsph  # noqa: F401,E402  (enables float64)
    from jaxsph import builder, materials
    from jaxsph.time.scan import advance
    from jaxsph.time.step import initial_contact_list

    dtype = {"float32": jnp.float32, "float64": jnp.float64}[dtype_name]
    if dtype_name == "float64":  # before the material is made (else its constants are rounded to float32)
        jax.config.update("jax_enable_x64", True)
    side = max(2, int(round(n_target ** (1.0 / 3.0))))
    lean = side**3 >= 500_000 if lean is None else lean
    L = side * SPACING
    X = builder.lattice_block([0.0, 0.0, 0.0], [L, L, L], SPACING, 3)
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], dtype)

    t0 = time.perf_counter()
    sim = builder.assemble([builder.Body("cu", X, SPACING, 0, (0.0, 0.0, 0.0))], (cu,),
                           dim=3, dtype=dtype, gauges=[], damage=_damage_model(damage, dtype),
                           particle_contact=contact)
    jax.block_until_ready(sim.carry)
    build_s = time.perf_counter() - t0
    rss_build = _rss_mb()

    # deforming velocity field: converging ramp in x, shear ramp in y, noise
    rng = np.random.default_rng(seed)
    xi = (X - 0.5 * L) / (0.5 * L)  # in [-1, 1]
    v = np.zeros_like(X)
    v[:, 0] = -V0 * xi[:, 0]
    v[:, 1] = 0.5 * V0 * xi[:, 2]
    v += 0.01 * V0 * rng.standard_normal(X.shape)
    carry = eqx.tree_at(lambda c: c.state.v, sim.carry, jnp.asarray(v, dtype))
    sim = dataclasses.replace(sim, carry=carry)

    # first call (compile + run), then a second (steady state).  On a
    # contact-list overflow in either, grow the list as jaxsph.time.driver.run does
    # and redo both from the start (so the timed calls never drop pairs; the
    # timed first call then includes the recompilation)
    reallocs = 0
    carry0 = sim.carry
    while True:
        args = (sim.params, sim.geom, sim.static)
        t0 = time.perf_counter()
        c1, r1 = advance(carry0, *args, 1, steps)
        jax.block_until_ready((c1, r1))
        first_s = time.perf_counter() - t0
        if lean and not bool(c1.clist.overflow):
            # large N: hold two carries (input and output of the timed call), not
            # three; a contact overflow in the timed call is then reported, not redone
            del carry0
            sim = dataclasses.replace(sim, carry=None)
        t0 = time.perf_counter()
        c2, r2 = advance(c1, *args, 1, steps)
        jax.block_until_ready((c2, r2))
        steady_s = time.perf_counter() - t0
        bad = c1 if bool(c1.clist.overflow) else c2
        if not bool(bad.clist.overflow) or reallocs >= 5 or sim.carry is None:
            break
        reallocs += 1
        need, cap = int(bad.clist.max_count), sim.static.contact_capacity
        cell_cap = sim.static.cell_capacity * 2 if need <= cap else sim.static.cell_capacity
        static = dataclasses.replace(sim.static, contact_capacity=max(need + max(4, need // 2), cap),
                                     cell_capacity=cell_cap)
        carry0 = eqx.tree_at(lambda c: c.clist, carry0, initial_contact_list(carry0.state, sim.geom, static))
        sim = dataclasses.replace(sim, static=static, carry=carry0)

    n = int(sim.meta["n_particles"])
    nb = int(sim.meta["n_bonds"])
    err = c2.errors
    return {
        "N": n, "side": side, "dtype": dtype_name, "damage": damage, "contact": contact, "bonds": nb, "K": int(sim.meta["bond_slots"]),
        "contact_capacity": int(sim.static.contact_capacity), "cell_capacity": int(sim.static.cell_capacity),
        "reallocs": reallocs, "steps": steps,
        "build_s": build_s, "first_s": first_s, "steady_s": steady_s,
        "jit_s": max(0.0, first_s - steady_s),
        "particle_steps_per_s": n * steps / steady_s,
        "bond_updates_per_s": nb * steps / steady_s,
        "carry_MB": _tree_bytes(c2) / 1e6, "geom_MB": _tree_bytes(sim.geom) / 1e6,
        "rss_build_MB": rss_build, "peak_rss_MB": _rss_mb(),
        "contact_overflow": bool(c2.clist.overflow),
        "rebuilds": int(c2.clist.n_builds) - int(c1.clist.n_builds),  # contact-list builds in the timed call
        "errors": bool(int(err.cfl_step) >= 0 or int(err.nan_step) >= 0),
        "max_v_cm_us": float(jnp.max(jnp.abs(c2.state.v))),
        "backend": jax.default_backend(),
    }


def _fmt_rate(x: float) -> str:
    return f"{x:.3g}"


def markdown(rows: list) -> str:
    head = ["N", "dtype", "bonds", "K", "steps", "build_s", "1st call s", "jit_s", "steady s/step",
            "particle-steps/s", "bond-updates/s", "carry MB", "geom MB", "peak RSS MB", "notes"]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---:" if h not in ("dtype", "notes") else "---"
                                                           for h in head) + "|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['N']} | {r['dtype']} | – | – | {r['steps']} | – | – | – | – | – | – | – | – | – | "
                       f"failed: {r['error']} |")
            continue
        notes = []
        if r.get("reallocs"):
            notes.append(f"contact list grown x{r['reallocs']} (cap {r['contact_capacity']}, cells {r['cell_capacity']})")
        if r["contact_overflow"]:
            notes.append("contact overflow")
        if r["errors"]:
            notes.append("CFL/NaN flagged")
        out.append("| " + " | ".join([
            f"{r['N']} ({r['side']}³)", r["dtype"] + ("" if r.get("damage", "none") == "none" else f" +{r['damage']}"), str(r["bonds"]), str(r["K"]), str(r["steps"]),
            f"{r['build_s']:.1f}", f"{r['first_s']:.1f}", f"{r['jit_s']:.1f}", f"{r['steady_s'] / r['steps'] * 1e3:.2f} ms",
            _fmt_rate(r["particle_steps_per_s"]), _fmt_rate(r["bond_updates_per_s"]),
            f"{r['carry_MB']:.1f}", f"{r['geom_MB']:.1f}", f"{r['peak_rss_MB']:.0f}",
            ", ".join(notes) or "ok",
        ]) + " |")
    return "\n".join(out)


def _ints(s: str) -> list:
    return [int(float(x)) for x in s.split(",") if x.strip()]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="1000,10000,100000", help="comma list of particle counts (rounded to cubes)")
    p.add_argument("--steps", default=None,
                   help="steps per timed call: one int, or a comma list per size (default 100,50,20)")
    p.add_argument("--dtypes", default="float32,float64", help="comma list of float32, float64")
    p.add_argument("--one", nargs=2, metavar=("N", "DTYPE"), help="run one configuration, print a JSON line")
    p.add_argument("--json", default=None, help="also write the rows as JSON to this file")
    p.add_argument("--damage", default="none", help="bond damage law (cost of the damage step; default none)")
    p.add_argument("--contact", choices=("on", "off"), default="on", help="particle contact search (default on)")
    p.add_argument("--timeout", type=float, default=1800.0, help="per-configuration timeout (s)")
    a = p.parse_args(argv)

    if a.one:
        steps = int(a.steps) if a.steps else 20
        row = run_one(int(a.one[0]), a.one[1], steps, damage=a.damage, contact=a.contact == "on")
        print(MARK + json.dumps(row), flush=True)
        return 0

    sizes = _ints(a.sizes)
    if a.steps is None:
        default = {1000: 100, 10000: 50, 100000: 20}
        steps = [default.get(n, 100 if n < 5000 else 50 if n < 50000 else 20) for n in sizes]
    else:
        steps = _ints(a.steps)
        if len(steps) == 1:
            steps = steps * len(sizes)
        if len(steps) != len(sizes):
            p.error("--steps: give one value or one per size")
    dtypes = [d.strip() for d in a.dtypes.split(",") if d.strip()]
    for d in dtypes:
        if d not in ("float32", "float64"):
            p.error(f"--dtypes: unknown dtype {d!r}")

    rows = []
    t_all = time.perf_counter()
    for dt in dtypes:
        for n, s in zip(sizes, steps):
            cmd = [sys.executable, os.path.abspath(__file__), "--one", str(n), dt, "--steps", str(s),
                   "--damage", a.damage, "--contact", a.contact]
            print(f"# running N≈{n} {dt} steps={s} ...", file=sys.stderr, flush=True)
            try:
                pr = subprocess.run(cmd, capture_output=True, text=True, timeout=a.timeout)
                lines = [ln for ln in pr.stdout.splitlines() if ln.startswith(MARK)]
                if pr.returncode != 0 or not lines:
                    tail = (pr.stderr.strip().splitlines() or ["?"])[-1]
                    rows.append({"N": n, "dtype": dt, "steps": s, "error": f"rc={pr.returncode}: {tail[:120]}"})
                else:
                    rows.append(json.loads(lines[-1][len(MARK):]))
            except subprocess.TimeoutExpired:
                rows.append({"N": n, "dtype": dt, "steps": s, "error": f"timeout {a.timeout:.0f} s"})
            r = rows[-1]
            if "error" not in r:
                print(f"#   N={r['N']} bonds={r['bonds']} jit={r['jit_s']:.1f}s "
                      f"steady={r['steady_s']:.2f}s rss={r['peak_rss_MB']:.0f}MB", file=sys.stderr, flush=True)
            else:
                print(f"#   {r['error']}", file=sys.stderr, flush=True)

    import jax

    backend = next((r["backend"] for r in rows if "backend" in r), "?")
    print(f"jaxsph throughput — 3-D OFHC Cu block, spacing {SPACING} cm, cubic kernel, h = 1.3 ℓ, contact {a.contact}; "
          f"jax {jax.__version__}, backend {backend}, {os.cpu_count()} CPU cores, {platform.processor() or platform.machine()}; "
          f"total {time.perf_counter() - t_all:.0f} s\n")
    print(markdown(rows))
    print("\njit_s = first advance call (compile + run) − second call; rates from the second call; "
          "peak RSS = ru_maxrss of the configuration's own process; carry/geom MB = summed leaf nbytes.")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0 if all("error" not in r for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
