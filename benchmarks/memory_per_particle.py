"""Where the memory of a TL-SPH run goes: every array of the carry and the
geometry, per particle and per bond slot, and XLA's own account of one
compiled chunk (arguments, outputs, temporaries).

The block is ``throughput.py``'s: a cubic lattice of OFHC copper at 0.05 cm
spacing, contact on, no damage (``--damage`` for a damage model's fields).
For each dtype, in a fresh subprocess, the script builds it, lowers
:func:`jaxsph.time.scan.advance` for one block of ``--steps`` steps and
reads ``compiled.memory_analysis()``; it writes one JSON file (``--out``,
default ``benchmarks/memory_per_particle.json``, rendered in
docs/benchmarks.md) and prints the table.

    .venv/bin/python benchmarks/memory_per_particle.py                 # side 22 (10,648 particles)
    .venv/bin/python benchmarks/memory_per_particle.py --side 30 --damage cochran-banner

Bytes per particle of an array are its size over N (the real particles);
"per slot" divides by N·K (K bond slots per particle) for the bond arrays,
by N·C (C contact slots) for the contact list.  The peak RSS of a run is
larger than the sum: the interpreter and libraries, the compiled code, and
the set-up's host copies (``benchmarks/throughput.py`` measures it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

MARK = "@@MEMORY@@ "
HERE = os.path.dirname(os.path.abspath(__file__))


def one(side: int, dtype_name: str, damage: str, steps: int) -> dict:
    import jax

    if dtype_name == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    sys.path.insert(0, HERE)
    from throughput import SPACING, _damage_model  # the same block

    from jaxsph import builder, materials
    from jaxsph.time.scan import _advance

    dtype = {"float32": jnp.float32, "float64": jnp.float64}[dtype_name]
    L = side * SPACING
    X = builder.lattice_block([0.0, 0.0, 0.0], [L, L, L], SPACING, 3)
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], dtype)
    sim = builder.assemble([builder.Body("cu", X, SPACING, 0, (0.0, 0.0, 0.0))], (cu,), dim=3, dtype=dtype,
                           gauges=[], damage=_damage_model(damage, dtype))
    n, K, C = sim.static.n, int(sim.geom.nbr.shape[1]), int(sim.carry.clist.idx.shape[1])
    rows = []

    def account(part, tree):
        leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
        for path, a in leaves:
            if not hasattr(a, "nbytes"):
                continue
            name = part + "." + ".".join(str(getattr(p, "name", getattr(p, "key", p))) for p in path)
            shape = tuple(a.shape)
            per = K if len(shape) >= 2 and shape[0] >= n and shape[1] == K and part != "clist" else \
                C if part == "clist" and len(shape) >= 2 and shape[1] == C else None
            rows.append({"array": name, "shape": list(shape), "dtype": str(a.dtype), "bytes": int(a.nbytes),
                         "per_particle": a.nbytes / n, "per_slot": (a.nbytes / (n * per)) if per else None})

    account("state", sim.carry.state)
    account("clist", sim.carry.clist)
    account("geom", sim.geom)
    args = (sim.carry, sim.params, sim.geom, sim.static, 1, steps)
    comp = _advance.lower(*args, gauges_only=False, checkpoint=False).compile()
    ma = (comp.compiled if hasattr(comp, "compiled") else comp).memory_analysis()  # (equinox wraps jax's)
    xla = {k: int(getattr(ma, k)) for k in ("argument_size_in_bytes", "output_size_in_bytes", "temp_size_in_bytes",
                                            "alias_size_in_bytes", "generated_code_size_in_bytes")
           if hasattr(ma, k)}
    total = {p: sum(r["bytes"] for r in rows if r["array"].startswith(p + ".")) for p in ("state", "clist", "geom")}
    return {"side": side, "N": n, "K": K, "contact_slots": C, "dtype": dtype_name, "damage": damage,
            "steps": steps, "arrays": rows, "totals_bytes": total,
            "totals_per_particle": {k: v / n for k, v in total.items()},
            "xla": xla, "xla_per_particle": {k: v / n for k, v in xla.items()}}


def markdown(runs: list) -> str:
    out = []
    for r in runs:
        out.append(f"**{r['dtype']}**, N = {r['N']}, K = {r['K']} bond slots, C = {r['contact_slots']} contact "
                   f"slots, damage {r['damage']}\n")
        out.append("| array | shape | dtype | B / particle | B / slot |\n|---|---|---|---:|---:|")
        for a in sorted(r["arrays"], key=lambda a: -a["bytes"]):
            if a["per_particle"] < 1:
                continue
            out.append(f"| `{a['array']}` | {a['shape']} | {a['dtype']} | {a['per_particle']:.0f} | "
                       + (f"{a['per_slot']:.1f} |" if a["per_slot"] is not None else "– |"))
        t = r["totals_per_particle"]
        x = r["xla_per_particle"]
        out.append(f"\nTotals per particle: state {t['state']:.0f} B, contact list {t['clist']:.0f} B, geometry "
                   f"{t['geom']:.0f} B. XLA, one compiled chunk: arguments "
                   f"{x.get('argument_size_in_bytes', 0):.0f} B, outputs {x.get('output_size_in_bytes', 0):.0f} B, "
                   f"temporaries {x.get('temp_size_in_bytes', 0):.0f} B, aliased "
                   f"{x.get('alias_size_in_bytes', 0):.0f} B per particle.\n")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=int, default=22)
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--damage", default="none")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--out", default=os.path.join(HERE, "memory_per_particle.json"))
    ap.add_argument("--one", nargs=2, metavar=("SIDE", "DTYPE"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(MARK + json.dumps(one(int(a.one[0]), a.one[1], a.damage, a.steps)))
        return 0
    runs = []
    for dt in a.dtypes.split(","):
        p = subprocess.run([sys.executable, __file__, "--one", str(a.side), dt, "--damage", a.damage,
                            "--steps", str(a.steps)], capture_output=True, text=True)
        line = [ln for ln in p.stdout.splitlines() if ln.startswith(MARK)]
        if p.returncode or not line:
            print(p.stderr[-3000:], file=sys.stderr)
            return 1
        runs.append(json.loads(line[-1][len(MARK):]))
    data = {"benchmark": "memory_per_particle", "machine": platform.machine(), "runs": runs}
    with open(a.out, "w") as f:
        json.dump(data, f, indent=1)
    print(markdown(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
