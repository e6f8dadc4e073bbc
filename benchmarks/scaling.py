"""Scaling: cost per step against the particle count N, log-log.

Runs the deforming copper block of ``benchmarks/throughput.py`` at each size
(``--sizes``, rounded to cubes), for each dtype and with and without bond
damage (``--damage``: the law of the damaged series; Σ so high that no bond
breaks, so the damage code path runs at the undamaged cost of contact),
every configuration in a fresh subprocess (``throughput.py --one``).  Fits
``log(s/step) = a + slope · log N`` per series (over the sizes that ran) and
writes ``benchmarks/scaling.png`` (the fitted slope in the legend) and
``benchmarks/scaling.json``; prints a table and the slopes.  The issue's
target is a slope of 1.0 ± 0.1 (O(N) steps).

Usage::

    .venv/bin/python benchmarks/scaling.py                          # 1e3 .. 1e6
    .venv/bin/python benchmarks/scaling.py --sizes 1e3,1e4,1e5 --dtypes float32
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MARK = "@@THROUGHPUT@@ "


def default_steps(n: int) -> int:
    """Steps per timed call: enough to dwarf the per-call overhead at small N."""
    return 100 if n < 5_000 else 50 if n < 50_000 else 20 if n < 500_000 else 5


def run_config(n: int, dtype: str, damage: str, steps: int, timeout: float) -> dict:
    """One configuration in its own process; a dict with ``error`` on failure."""
    cmd = [sys.executable, os.path.join(HERE, "throughput.py"), "--one", str(n), dtype, "--steps", str(steps),
           "--damage", damage]
    base = {"N_target": n, "dtype": dtype, "damage": damage, "steps": steps}
    try:
        pr = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {**base, "error": f"timeout {timeout:.0f} s"}
    lines = [ln for ln in pr.stdout.splitlines() if ln.startswith(MARK)]
    if pr.returncode != 0 or not lines:
        return {**base, "error": f"rc={pr.returncode}: {((pr.stderr.strip().splitlines() or ['?'])[-1])[:140]}"}
    r = json.loads(lines[-1][len(MARK):])
    return {**base, **r, "s_per_step": r["steady_s"] / r["steps"]}


def fit_slope(rows: list) -> float:
    """Least-squares slope of log(s/step) against log N (nan with < 2 points)."""
    ok = [r for r in rows if "error" not in r]
    if len(ok) < 2:
        return float("nan")
    return float(np.polyfit(np.log([r["N"] for r in ok]), np.log([r["s_per_step"] for r in ok]), 1)[0])


def plot(series: dict, path: str) -> None:
    """Log-log plot of s/step against N, one line per series, slopes in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for (dtype, damage), rows in series.items():
        ok = [r for r in rows if "error" not in r]
        if not ok:
            continue
        N = np.array([r["N"] for r in ok])
        c = np.array([r["s_per_step"] for r in ok])
        label = f"{dtype}, {'damage' if damage != 'none' else 'no damage'}: slope {fit_slope(rows):.2f}"
        ax.loglog(N, c * 1e3, "o-" if damage == "none" else "s--", label=label)
    if series:
        allN = np.array([r["N"] for rows in series.values() for r in rows if "error" not in r] or [1])
        ref = np.array([allN.min(), allN.max()])
        first = [r for rows in series.values() for r in rows if "error" not in r]
        if first:
            c0 = first[0]["s_per_step"] * 1e3 / first[0]["N"]
            ax.loglog(ref, c0 * ref, ":", color="grey", label="slope 1")
    ax.set_xlabel("particles N")
    ax.set_ylabel("cost per step (ms)")
    ax.set_title("jaxsph TL-SPH step cost, 3-D Cu block (75–80 bonds/particle)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _save(series: dict, out: str) -> None:
    """Write ``out.png`` and ``out.json`` (slopes and rows) for what has run."""
    slopes = {f"{dt}/{dm}": fit_slope(rows) for (dt, dm), rows in series.items()}
    plot(series, out + ".png")
    with open(out + ".json", "w") as fh:
        json.dump({"slopes": slopes, "rows": [r for rows in series.values() for r in rows]}, fh, indent=1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="1e3,1e4,1e5,1e6", help="comma list of particle counts")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--damage", default="cochran-banner", help="damage law of the damaged series ('' for none only)")
    p.add_argument("--steps", default=None, help="steps per timed call, one int for all sizes (default by size)")
    p.add_argument("--out", default=os.path.join(HERE, "scaling"), help="output stem (.png and .json)")
    p.add_argument("--timeout", type=float, default=3600.0, help="per-configuration timeout (s)")
    p.add_argument("--merge", action="store_true",
                   help="keep the rows of an existing OUT.json (a new run of the same dtype, damage and size "
                        "replaces its row): add sizes to a measured series")
    a = p.parse_args(argv)
    sizes = [int(float(x)) for x in a.sizes.split(",") if x.strip()]
    damages = ["none"] + ([a.damage] if a.damage and a.damage != "none" else [])
    series = {}
    if a.merge and os.path.exists(a.out + ".json"):
        with open(a.out + ".json") as fh:
            for r in json.load(fh)["rows"]:
                series.setdefault((r["dtype"], r["damage"]), []).append(r)
    for dtype in [d.strip() for d in a.dtypes.split(",") if d.strip()]:
        for damage in damages:
            rows = series.setdefault((dtype, damage), [])
            for n in sizes:
                steps = int(a.steps) if a.steps else default_steps(n)
                print(f"# N≈{n} {dtype} damage={damage} steps={steps} ...", file=sys.stderr, flush=True)
                rows[:] = [r for r in rows if r["N_target"] != n]
                rows.append(run_config(n, dtype, damage, steps, a.timeout))
                rows.sort(key=lambda r: r["N_target"])
                _save(series, a.out)  # after every configuration: a cut run keeps what it measured
                r = rows[-1]
                print("#   " + (r["error"] if "error" in r else
                                f"s/step={r['s_per_step']:.4g} build={r['build_s']:.1f}s rss={r['peak_rss_MB']:.0f}MB"),
                      file=sys.stderr, flush=True)
    print("| dtype | damage | N | steps | s/step | particle-steps/s | set-up s | peak RSS MB |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for (dtype, damage), rows in series.items():
        for r in rows:
            if "error" in r:
                print(f"| {dtype} | {damage} | {r['N_target']} | {r['steps']} | – | – | – | failed: {r['error']} |")
            else:
                print(f"| {dtype} | {damage} | {r['N']} | {r['steps']} | {r['s_per_step']:.4g} | "
                      f"{r['particle_steps_per_s']:.3g} | {r['build_s']:.1f} | {r['peak_rss_MB']:.0f} |")
    slopes = {f"{dt}/{dm}": fit_slope(rows) for (dt, dm), rows in series.items()}
    print("\nlog-log slopes of s/step against N (target 1.0 ± 0.1): "
          + ", ".join(f"{k} {v:.3f}" for k, v in slopes.items()))
    _save(series, a.out)
    return 0 if all("error" not in r for rows in series.values() for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
