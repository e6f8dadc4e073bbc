"""Gradient-based vs derivative-free calibration, and the thesis form's bias.

1. The same twin problem (synthetic trace from the hard model at 0.05 mm,
   model at 0.1 mm, 1-D) fitted by L-BFGS through ``jax.grad`` and by
   scipy's Nelder–Mead on the same unconstrained variables; prints forward
   runs, gradient evaluations, wall time and the values found.
2. The thesis' per-step law (``cochran-banner-thesis``, interaction area):
   generator at 0.05 mm, fit at 0.1 mm — its resolution dependence shows as
   a bias of the fitted values.

::

    .venv/bin/python benchmarks/fit_compare.py [--maxfev 200]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from calibration import fit_spall  # noqa: E402
from calibration.make_synthetic import generate  # noqa: E402
from calibration.traces import write_trace_csv  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--maxfev", type=int, default=200)
    ap.add_argument("--lbfgs-iter", type=int, default=20)
    a = ap.parse_args(argv)
    d = tempfile.mkdtemp()
    rows = {}
    for law in ("cochran-banner", "cochran-banner-thesis"):
        t, y, h = generate(spacing=0.05, t_end=7.0, model=law)
        path = os.path.join(d, f"{law}.csv")
        write_trace_csv(path, t, y, h)
        t0 = time.perf_counter()
        out = fit_spall.run_fit(path, os.path.join(d, f"fit_{law}"), spacing_mm=0.1, max_iter=a.lbfgs_iter,
                                landscape_n=0, damage_model=law, log=lambda *x: None)
        rows[f"{law} L-BFGS"] = dict(wall_s=time.perf_counter() - t0, forward=out["forward_evaluations"],
                                     grad=out["gradient_evaluations"], loss=out["loss"],
                                     **{k: v["value"] for k, v in out["fitted"].items()})
        if law == "cochran-banner":
            # Nelder–Mead on the same problem and variables
            from calibration.loss import default_window
            from calibration.model import SpallModel
            from jaxsph import api
            cfg = api.config_for("panov", sph__spacing="0.1 mm", damage__model=law)  # the law fitted above
            win = default_window(t, y)
            model = SpallModel(cfg, t_split=3.5, t_end=float(win[1]) + 1.1)
            prob = fit_spall.Fit(model, t, y, ["spall_strength", "d_crit", "t_shift"], window=win)
            f = jax.jit(lambda z: prob.loss_z(z)[0])
            z0 = np.asarray(prob.z0(fit_spall.DEFAULT_INIT))
            t0 = time.perf_counter()
            r = minimize(lambda z: float(f(z)), z0, method="Nelder-Mead",
                         options=dict(maxfev=a.maxfev, xatol=1e-4, fatol=1e-9))
            th = {k: float(v) for k, v in prob.theta(r.x).items()}
            rows["cochran-banner Nelder-Mead"] = dict(wall_s=time.perf_counter() - t0, forward=int(r.nfev), grad=0,
                                                      loss=float(r.fun), **th)
    print("| fit | forward runs | gradients | wall s | loss | Σ GPa | D_crit cm | t_shift µs |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for k, r in rows.items():
        print(f"| {k} | {r['forward']} | {r['grad']} | {r['wall_s']:.0f} | {r['loss']:.3e} | "
              f"{r['spall_strength']:.4g} | {r['d_crit']:.4g} | {r['t_shift']:.4g} |")
    print("truth: Σ = 1.2 GPa, D_crit = 0.007 cm, t_shift = 0.3 µs")
    json.dump(rows, open(os.path.join(d, "rows.json"), "w"), indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
