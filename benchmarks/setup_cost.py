"""Set-up cost: time and peak memory of :func:`jaxsph.builder.assemble` for
the 3-D copper block of ``benchmarks/throughput.py`` (cubic lattice, spacing
0.05 cm, h = 1.3 ℓ, contact on), one fresh subprocess per configuration.

Prints one Markdown table: particles, bonds, bond slots ``K``, set-up
seconds (wall; CPU = user + system of the process, less sensitive to a
loaded machine; of the wall time, ``build_bonds``), peak RSS (``ru_maxrss`` of the
configuration's own process, which includes the ~0.3 GB of the imported
libraries), the bytes of the state (``carry``) and of the geometry, and the
ratio peak RSS / (carry + geometry).

Usage::

    .venv/bin/python benchmarks/setup_cost.py --sizes 1e5,1e6 --dtypes float32
    .venv/bin/python benchmarks/setup_cost.py --sizes 1e4 --planes 2   # 2 symmetry planes (ghosts)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

MARK = "@@SETUP@@ "
SPACING = 0.05  # cm


def run_one(n_target: int, dtype_name: str, planes: int = 0) -> dict:
    """Assemble the block once and measure it (in this process)."""
    import jax
    import jax.numpy as jnp

    import jaxsph  # noqa: F401  (enables float64)
    from jaxsph import builder, materials
    from jaxsph.sph import bonds, ghosts

    dtype = {"float32": jnp.float32, "float64": jnp.float64}[dtype_name]
    side = max(2, int(round(n_target ** (1.0 / 3.0))))
    L = side * SPACING
    X = builder.lattice_block([0.0, 0.0, 0.0], [L, L, L], SPACING, 3)
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], dtype)
    sym = tuple(ghosts.SymmetryPlane(a, 0.0) for a in range(planes))
    t_bonds = [0.0]
    original = bonds.build_bonds

    def timed(*a, **k):
        t = time.perf_counter()
        out = original(*a, **k)
        t_bonds[0] += time.perf_counter() - t
        return out

    bonds.build_bonds = timed
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])  # noqa: E731  user + system s
    c0, t0 = cpu(), time.perf_counter()
    sim = builder.assemble([builder.Body("cu", X, SPACING, 0, (0.0, 0.0, 0.0))], (cu,), dim=3, dtype=dtype,
                           gauges=[], symmetry_planes=sym)
    jax.block_until_ready((sim.carry, sim.geom))
    setup_s, cpu_s = time.perf_counter() - t0, cpu() - c0
    nbytes = lambda t: int(sum(getattr(x, "nbytes", 0) for x in jax.tree_util.tree_leaves(t)))  # noqa: E731
    return {"N": int(sim.meta["n_particles"]), "ghosts": int(sim.meta["n_ghosts"]), "dtype": dtype_name,
            "bonds": int(sim.meta["n_bonds"]), "K": int(sim.meta["bond_slots"]), "setup_s": setup_s, "cpu_s": cpu_s,
            "bonds_s": t_bonds[0], "rss_before_MB": rss0,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "carry_MB": nbytes(sim.carry) / 1e6, "geom_MB": nbytes(sim.geom) / 1e6}


def markdown(rows: list) -> str:
    head = ["N", "ghosts", "dtype", "bonds", "K", "set-up s", "CPU s", "build_bonds s", "peak RSS MB", "carry MB",
            "geom MB", "RSS / state"]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" if h == "dtype" else "---:" for h in head) + "|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['N']} | – | {r['dtype']} | " + " | ".join(["–"] * 8) + f" | failed: {r['error']} |")
            continue
        state = r["carry_MB"] + r["geom_MB"]
        out.append(f"| {r['N']} | {r['ghosts']} | {r['dtype']} | {r['bonds']} | {r['K']} | {r['setup_s']:.1f} | "
                   f"{r.get('cpu_s', float('nan')):.1f} | {r['bonds_s']:.1f} | {r['peak_rss_MB']:.0f} | "
                   f"{r['carry_MB']:.0f} | {r['geom_MB']:.0f} | {r['peak_rss_MB'] / state:.2f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="1e4,1e5", help="comma list of particle counts (rounded to cubes)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--planes", type=int, default=0, help="symmetry planes x=0, y=0, z=0 (0..3)")
    p.add_argument("--one", nargs=2, metavar=("N", "DTYPE"), help="one configuration in this process (JSON line)")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    p.add_argument("--timeout", type=float, default=1800.0)
    a = p.parse_args(argv)
    if a.one:
        print(MARK + json.dumps(run_one(int(float(a.one[0])), a.one[1], a.planes)), flush=True)
        return 0
    rows = []
    for dt in [d.strip() for d in a.dtypes.split(",") if d.strip()]:
        for n in [int(float(s)) for s in a.sizes.split(",") if s.strip()]:
            cmd = [sys.executable, os.path.abspath(__file__), "--one", str(n), dt, "--planes", str(a.planes)]
            try:
                pr = subprocess.run(cmd, capture_output=True, text=True, timeout=a.timeout)
                lines = [ln for ln in pr.stdout.splitlines() if ln.startswith(MARK)]
                rows.append(json.loads(lines[-1][len(MARK):]) if lines else
                            {"N": n, "dtype": dt, "error": f"rc={pr.returncode}: "
                             f"{(pr.stderr.strip().splitlines() or ['?'])[-1][:120]}"})
            except subprocess.TimeoutExpired:
                rows.append({"N": n, "dtype": dt, "error": f"timeout {a.timeout:.0f} s"})
            print("# " + json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(markdown(rows))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0 if all("error" not in r for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
