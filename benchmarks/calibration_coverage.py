"""Bias and coverage of the spall fit over twins of known truth.

For each truth (Σ GPa, D_crit cm, time offset µs) the hard model at
``--twin-spacing`` makes one noise-free trace; ``--seeds`` noise draws of
``--noise`` GPa (absolute) are added to it and each is fitted from the
default start (Σ 0.8 GPa, D_crit 0.012 cm, the arrival-aligned shift) by
the default fit (:func:`calibration.fit_spall.fit_corrected`: the model at
``--fit-spacing`` defect-corrected to the hard model at ``--reference``).
Printed and written to ``--out`` (JSON): per fit the values and error bars
(statistical, and with the discretisation term), and per truth and over
all the mean relative bias and how often the 95 % interval (±1.96 σ) holds
the truth — with the statistical error bar alone and with the total.

One data sampling serves every seed of a truth, so one compiled program
serves all the fits (the data's values are an argument of the jitted
residuals).  ``--refresh 0`` keeps, for seeds after the first, the
correction of the first seed's converged fit (the fixed point moves by
about one standard error between draws; the correction's change over that
is second order); ``--refresh 1`` re-corrects once per reference.

    python benchmarks/calibration_coverage.py --out runs/coverage.json \\
        --truths 1.0:0.005:0.2,1.2:0.007:0.3,1.4:0.009:0.25 --seeds 10

The JSON records the command line, the settings and the machine
(platform, CPU count) so that a table made from it says where it ran.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from calibration import fit_spall as fs  # noqa: E402
from calibration.loss import default_window  # noqa: E402
from calibration.make_synthetic import generate  # noqa: E402
from calibration.model import SpallModel  # noqa: E402
from calibration.reference import HardReference  # noqa: E402

NAMES = ("spall_strength", "d_crit", "t_shift")


def parse_truths(text):
    out = []
    for item in text.split(","):
        s, d, o = (float(x) for x in item.split(":"))
        out.append({"spall_strength": s, "d_crit": d, "t_shift": o})
    return out


def twin(truth, spacing, t_end=8.0, dt_sample=0.002):
    """Noise-free hard trace at ``truth`` on the measured clock (t_meas = t_model - offset)."""
    t, y, _ = generate(spall_strength=truth["spall_strength"], d_crit=truth["d_crit"], offset=truth["t_shift"],
                       noise=0.0, spacing=spacing, dt_sample=dt_sample, t_end=t_end)
    return t, y


def one_fit(problem, refs, init, refresh, first, log):
    if first or refresh:
        res = fs.fit_corrected(problem, init, refs, max_outer=8 if first else refresh, log=log)
    else:  # the first seed's correction, frozen: one LM from the start
        res = fs._fit_lm(problem, problem.z0(init), 30, 0.0, lambda *a: None, time.perf_counter(), lm_tol=1e-5)
    unc = fs.uncertainty(problem, res["theta"])
    return res, unc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--truths", default="1.0:0.005:0.2,1.2:0.007:0.3,1.4:0.009:0.25")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--noise", type=float, default=0.01, help="GPa")
    ap.add_argument("--twin-spacing", type=float, default=0.025)
    ap.add_argument("--fit-spacing", type=float, default=0.1)
    ap.add_argument("--reference", default="0.025,0.0125")
    ap.add_argument("--refresh", type=int, default=0, help="outer iterations per reference for seeds after the first")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    truths = parse_truths(a.truths)
    refs_mm = fs.parse_references(a.reference)
    cfg = fs._model_config(1, a.fit_spacing)
    rows, t_start = [], time.perf_counter()
    twins = [twin(truth, a.twin_spacing) for truth in truths]
    windows = [default_window(t, y0) for t, y0 in twins]
    t_end = max(float(w[1]) for w in windows) + fs.BOUNDS["t_shift"][1] + 0.1  # one model serves every truth
    model = SpallModel(cfg, t_split=3.5, t_end=t_end)
    refs = [HardReference(cfg, r, t_end + 0.05) for r in refs_mm]
    for ti, truth in enumerate(truths):
        (t, y0), window = twins[ti], windows[ti]
        problem = None
        for seed in range(a.seeds):
            y = y0 + a.noise * np.random.default_rng(1000 * ti + seed).standard_normal(len(y0))
            init = dict(fs.DEFAULT_INIT)
            init["t_shift"] = fs.initial_shift(model.t_pre, model.y_pre, t, y)[0]
            if problem is None:
                problem = fs.Fit(model, t, y, NAMES, window=window)
            else:  # the same sampling and window: the compiled residuals serve
                problem.y_meas = np.asarray(y, float)
            w0 = time.perf_counter()
            res, unc = one_fit(problem, refs, init, a.refresh, seed == 0, log=lambda *x: None)
            disc = fs.discretisation_spread(res.get("levels", []), NAMES) if seed == 0 else first_disc
            if seed == 0:
                first_disc = disc
            row = {"truth": truth, "seed": seed, "wall_s": round(time.perf_counter() - w0, 1)}
            for k, n in enumerate(NAMES):
                se = float(unc["stderr"][k])
                dd = 0.0 if disc is None else disc[n]
                row[n] = {"value": res["theta"][n], "stderr": se, "discretisation": dd,
                          "total": float(np.hypot(se, dd))}
            rows.append(row)
            print(f"truth {ti} seed {seed}: " + "  ".join(
                f"{n} {row[n]['value']:.4g} ± {row[n]['total']:.2g} (true {truth[n]:.4g})" for n in NAMES)
                + f"  [{row['wall_s']} s]", flush=True)

    def summary(sel):
        out = {}
        for n in NAMES:
            v = np.array([r[n]["value"] for r in sel])
            tr = np.array([r["truth"][n] for r in sel])
            se = np.array([r[n]["stderr"] for r in sel])
            tot = np.array([r[n]["total"] for r in sel])
            rel = (v - tr) / (np.abs(tr) if n != "t_shift" else 1.0)
            out[n] = {"mean_bias": float(np.mean(rel)), "rms_error": float(np.sqrt(np.mean(rel**2))),
                      "bias_unit": "relative" if n != "t_shift" else "us",
                      "coverage_stat": float(np.mean(np.abs(v - tr) <= 1.96 * se)),
                      "coverage_total": float(np.mean(np.abs(v - tr) <= 1.96 * tot)), "n": len(sel)}
        return out

    result = {
        "settings": vars(a), "command": " ".join(["python benchmarks/calibration_coverage.py"] + (argv or sys.argv[1:])),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__},
        "wall_s": round(time.perf_counter() - t_start, 1),
        "per_truth": [summary([r for r in rows if r["truth"] == tr]) for tr in truths],
        "all": summary(rows), "fits": rows,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(result, f, indent=1)
    for n in NAMES:
        s = result["all"][n]
        print(f"{n:15s} mean bias {s['mean_bias']:+.4f} ({s['bias_unit']})  95 % coverage: statistical "
              f"{s['coverage_stat']:.2f}, with discretisation {s['coverage_total']:.2f}  (n = {s['n']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
