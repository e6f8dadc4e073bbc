"""What particle contact costs in an undamaged body.

The throughput block of ``benchmarks/throughput.py`` (a deforming 3-D copper
block, no damage) with particle contact on and off, each configuration in a
fresh subprocess (``throughput.py --one``), timed over ``--steps`` steps
after the compilation.  With contact on, a step whose contact list holds
only pairs joined by intact bonds skips the weights and the pair loop
(``jaxsph.boundaries.contact.contact_possible``); what is left is the check
of the skin and, every time a particle has moved half the skin, the
rebuild of the list.  ``rebuilds`` counts those in the timed steps, and
``ratio`` is the contact-on rate over the contact-off rate of the same size
and dtype.

Usage::

    .venv/bin/python benchmarks/contact_cost.py                       # 10,648 and 97,336 particles, float64
    .venv/bin/python benchmarks/contact_cost.py --sizes 10648 --steps 40 --dtypes float64,float32

Writes ``benchmarks/contact_cost.json`` (``--json``), rendered in
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import throughput  # noqa: E402


def one(n, dtype, steps, contact, timeout):
    """One configuration through ``throughput.py --one`` (its own process, so its peak RSS is its own)."""
    cmd = [sys.executable, os.path.join(HERE, "throughput.py"), "--one", str(n), dtype, "--steps", str(steps),
           "--contact", "on" if contact else "off"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith(throughput.MARK)]
    if p.returncode or not lines:
        raise RuntimeError(f"N={n} {dtype} contact={contact}: {p.stderr[-2000:]}")
    return json.loads(lines[-1][len(throughput.MARK):])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10648,97336", help="comma list of particle counts (cubes)")
    ap.add_argument("--steps", type=int, default=40, help="timed steps per configuration (default 40: "
                    "about two rebuilds of the contact list in the block's motion)")
    ap.add_argument("--dtypes", default="float64", help="comma list of float64, float32")
    ap.add_argument("--json", default=os.path.join(HERE, "contact_cost.json"))
    ap.add_argument("--timeout", type=float, default=1800.0)
    args = ap.parse_args(argv)
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        for dtype in args.dtypes.split(","):
            off = one(n, dtype, args.steps, False, args.timeout)
            on = one(n, dtype, args.steps, True, args.timeout)
            rows.append({"N": off["N"], "dtype": dtype, "steps": args.steps, "K": off["K"],
                         "s_per_step_off": off["steady_s"] / args.steps, "s_per_step_on": on["steady_s"] / args.steps,
                         "ratio": off["steady_s"] / on["steady_s"], "rebuilds": on["rebuilds"],
                         "contact_capacity": on["contact_capacity"], "cell_capacity": on["cell_capacity"],
                         "reallocs": on["reallocs"], "peak_rss_MB_off": off["peak_rss_MB"],
                         "peak_rss_MB_on": on["peak_rss_MB"]})
            r = rows[-1]
            print(f"N {r['N']:7d} {dtype}: off {r['s_per_step_off']:.4f} s/step, on {r['s_per_step_on']:.4f} "
                  f"s/step ({r['rebuilds']} rebuilds), on/off rate {r['ratio']:.2f}; peak RSS "
                  f"{r['peak_rss_MB_off']:.0f} / {r['peak_rss_MB_on']:.0f} MB", flush=True)
    out = {"benchmark": "contact_cost", "machine": f"{platform.processor() or platform.machine()}, "
           f"{os.cpu_count()} cores", "rows": rows}
    with open(args.json, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
