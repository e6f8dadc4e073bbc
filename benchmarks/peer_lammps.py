"""Peer benchmark: the deforming copper block through LAMMPS smd/tlsph and jaxsph.

One run, one Markdown table.  The block is the one of
``benchmarks/throughput.py`` (``side**3`` particles on a cubic lattice,
kernel support 2.6 spacings, a converging ramp in x, a shear ramp in y and
1 % noise); LAMMPS runs it with MACHDYN ``smd/tlsph``
(``in.tlsph_block`` and ``run_tlsph_block.sh`` in ``--lammps-dir``) at each
``--ranks`` count, jaxsph with :func:`benchmarks.throughput.run_one` for
each dtype × contact setting.  Every configuration runs in a fresh
subprocess, so its peak RSS (``ru_maxrss`` of the process tree; for LAMMPS
the largest rank's, times the rank count) is its own.

Columns: seconds per step, particle-steps/s, bond-updates/s (bonds counted
per particle, both copies, as LAMMPS' ``smd/tlsph/num/neighs`` sums them),
the ratio of particle-steps/s to LAMMPS at the largest rank count, peak RSS
and RSS per particle (which includes the interpreter and libraries,
~0.2–0.3 GB per process).  jaxsph rates are from the second timed call
(compilation excluded); LAMMPS' from the loop time of the timed run.

Usage::

    .venv/bin/python benchmarks/peer_lammps.py                       # side 46 = 97,336 particles
    .venv/bin/python benchmarks/peer_lammps.py --side 20 --lammps-steps 50 --jax-steps 20

LAMMPS needs MPICH (``apt-get install libmpich12 mpich``) and the pip wheel
``lammps==2025.7.22.4.0`` in a venv of its own (``$LMP_VENV``, default
a temporary directory of its own); the launcher installs both on first use.  A failed
configuration is a table row that says why, not an aborted run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
LMP_DIR = os.environ.get("LMP_DIR", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "bench",
                                                  "lammps"))  # ../shared beside the checkout
LMP_LINE = re.compile(r"LAMMPS smd/tlsph: N=(\d+) procs=(\d+) steps=(\d+) bonds=(\d+) .*?s/step=([0-9.eE+-]+)")
MARK = "@@PEER@@ "


def _child(cmd: list, timeout: float) -> tuple:
    """Run ``cmd`` in a wrapper process that reports the peak RSS of its
    process tree (``RUSAGE_CHILDREN``, KiB); returns (rc, stdout, stderr, MB)."""
    code = ("import json, resource, subprocess, sys\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "sys.stdout.write(p.stdout); sys.stderr.write(p.stderr)\n"
            f"print({MARK!r} + json.dumps(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0))\n"
            "sys.exit(p.returncode)\n")
    pr = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True, timeout=timeout)
    rss = [float(ln[len(MARK):]) for ln in pr.stdout.splitlines() if ln.startswith(MARK)]
    return pr.returncode, pr.stdout, pr.stderr, (rss[-1] if rss else float("nan"))


def _tail(text: str) -> str:
    return ((text or "").strip().splitlines() or ["?"])[-1][:140]


def run_lammps(side: int, steps: int, ranks: int, lmp_dir: str, timeout: float) -> dict:
    """One LAMMPS configuration: a row of the table (or one with ``error``)."""
    row = {"code": "LAMMPS smd/tlsph", "config": f"{ranks} MPI rank" + ("s" if ranks > 1 else ""),
           "ranks": ranks, "steps": steps}
    script = os.path.join(lmp_dir, "run_tlsph_block.sh")
    if not os.path.exists(script):
        return {**row, "error": f"no launcher {script}"}
    try:
        rc, out, err, rss = _child(["bash", script, str(side), str(steps), str(ranks)], timeout)
    except subprocess.TimeoutExpired:
        return {**row, "error": f"timeout {timeout:.0f} s"}
    m = LMP_LINE.search(out)
    if rc != 0 or not m:
        return {**row, "error": f"rc={rc}: {_tail(err or out)}"}
    n, _, st, bonds, s_step = int(m[1]), int(m[2]), int(m[3]), int(m[4]), float(m[5])
    return {**row, "N": n, "steps": st, "bonds": bonds, "s_per_step": s_step,
            "particle_steps_per_s": n / s_step, "bond_updates_per_s": bonds / s_step,
            "peak_rss_MB": rss * ranks, "rss_note": f"largest rank × {ranks}" if ranks > 1 else ""}


def run_jaxsph(side: int, steps: int, dtype: str, contact: str, timeout: float) -> dict:
    """One jaxsph configuration via ``throughput.py --one`` (its own process)."""
    row = {"code": "jaxsph", "config": f"{dtype}, contact {contact}", "steps": steps}
    cmd = [sys.executable, os.path.join(HERE, "throughput.py"), "--one", str(side**3), dtype,
           "--steps", str(steps), "--contact", contact]
    try:
        rc, out, err, rss = _child(cmd, timeout)
    except subprocess.TimeoutExpired:
        return {**row, "error": f"timeout {timeout:.0f} s"}
    lines = [ln for ln in out.splitlines() if ln.startswith("@@THROUGHPUT@@ ")]
    if rc != 0 or not lines:
        return {**row, "error": f"rc={rc}: {_tail(err)}"}
    r = json.loads(lines[-1].split(" ", 1)[1])
    note = "contact overflow" if r["contact_overflow"] else ("CFL/NaN flagged" if r["errors"] else "")
    return {**row, "N": r["N"], "bonds": r["bonds"], "s_per_step": r["steady_s"] / r["steps"],
            "particle_steps_per_s": r["particle_steps_per_s"], "bond_updates_per_s": r["bond_updates_per_s"],
            "peak_rss_MB": r["peak_rss_MB"], "build_s": r["build_s"], "jit_s": r["jit_s"], "rss_note": note}


def markdown(rows: list, ref: dict | None) -> str:
    """The table; ``ref`` is the LAMMPS row the ratio is taken to."""
    head = ["code", "configuration", "N", "bonds", "steps", "s/step", "particle-steps/s", "bond-updates/s",
            f"ratio to LAMMPS {ref['ranks'] if ref else '?'} ranks", "peak RSS MB", "kB / particle", "notes"]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" if h in ("code", "configuration", "notes")
                                                           else "---:" for h in head) + "|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['code']} | {r['config']} | " + " | ".join(["–"] * 9) + f" | failed: {r['error']} |")
            continue
        ratio = f"{r['particle_steps_per_s'] / ref['particle_steps_per_s']:.2f}" if ref else "–"
        out.append(f"| {r['code']} | {r['config']} | {r['N']} | {r['bonds']} | {r['steps']} | "
                   f"{r['s_per_step']:.4f} | {r['particle_steps_per_s']:.3g} | {r['bond_updates_per_s']:.3g} | "
                   f"{ratio} | {r['peak_rss_MB']:.0f} | {r['peak_rss_MB'] * 1024 / r['N']:.1f} | "
                   f"{r.get('rss_note') or 'ok'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--side", type=int, default=46, help="particles per edge (46: 97,336 particles)")
    p.add_argument("--lammps-steps", type=int, default=100, help="timed LAMMPS steps")
    p.add_argument("--jax-steps", type=int, default=20, help="steps per timed jaxsph call")
    p.add_argument("--ranks", default="1,2", help="comma list of MPI rank counts")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--contact", default="on,off", help="comma list of on, off")
    p.add_argument("--lammps-dir", default=LMP_DIR, help="folder of in.tlsph_block and run_tlsph_block.sh")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    p.add_argument("--timeout", type=float, default=3600.0, help="per-configuration timeout (s)")
    a = p.parse_args(argv)
    split = lambda s: [x.strip() for x in s.split(",") if x.strip()]  # noqa: E731
    t0 = time.perf_counter()
    rows = []
    for nr in [int(x) for x in split(a.ranks)]:
        print(f"# LAMMPS side={a.side} ranks={nr} ...", file=sys.stderr, flush=True)
        rows.append(run_lammps(a.side, a.lammps_steps, nr, a.lammps_dir, a.timeout))
        print("#   " + json.dumps(rows[-1]), file=sys.stderr, flush=True)
    for dt in split(a.dtypes):
        for c in split(a.contact):
            print(f"# jaxsph side={a.side} {dt} contact {c} ...", file=sys.stderr, flush=True)
            rows.append(run_jaxsph(a.side, a.jax_steps, dt, c, a.timeout))
            print("#   " + json.dumps(rows[-1]), file=sys.stderr, flush=True)
    lmp = [r for r in rows if r["code"].startswith("LAMMPS") and "error" not in r]
    ref = max(lmp, key=lambda r: r["ranks"]) if lmp else None
    print(f"Peer benchmark — 3-D copper block, side {a.side} ({a.side**3} particles); {os.cpu_count()} CPU cores, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
          f"total {time.perf_counter() - t0:.0f} s\n")
    print(markdown(rows, ref))
    print("\nRates: LAMMPS from the timed run's loop time; jaxsph from its second timed call (no compilation). "
          "Peak RSS: ru_maxrss of the configuration's process tree (LAMMPS: largest rank × ranks).")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0 if all("error" not in r for r in rows) else 1


if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    sys.exit(main())
