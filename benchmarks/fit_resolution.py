"""How far the fit's model is from a converged one, in the fit window and in the fitted parameters.

Panov 1-D with the fit's default law (``calibration.fit_spall.DEFAULT_LAW``),
hard model, ``pmma_3``, runs of :func:`fracture_convergence.run_case`
(cached in ``--cache``) at ``--spacings`` with damage on and off, and with
Σ and D_crit raised by 5 % and Δt halved at the fit's spacing and the finest.
Over the fit window [arrival − 0.5, arrival + 2.9] µs and the spall part
[arrival + 1.5, arrival + 2.9] µs, traces aligned at their 20 % arrival:

- ``rms_halving``: RMS difference of successive spacings (damage on / off:
  the scheme's own rate beside the law's);
- ``rms_to_finest``: the fit spacing against the finest;
- ``signature``: RMS change for Σ +5 %, D_crit +5 % (unaligned), Δt/2;
- each of these after a Gaussian filter of the traces (``--taus`` µs): does
  the discretisation error sit at high frequency, where a filtered
  likelihood could drop it?
- ``linearised_bias``: the parameters (log Σ, log D_crit, t_shift) that a
  model at spacing h would fit to the noise-free trace of spacing h'
  (least squares on the finite-difference Jacobian of h): what a fit's
  values mean at another resolution.

Writes ``--out`` (JSON) with the command and machine; ``docs/calibration.md``
renders its tables.

    python benchmarks/fit_resolution.py --out benchmarks/results/fit_resolution.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import fracture_convergence as fc  # noqa: E402
import numpy as np  # noqa: E402

from calibration.fit_spall import DEFAULT_LAW  # noqa: E402

WINDOWS = {"fit window": (-0.5, 2.9), "spall part": (1.5, 2.9)}


def _settings(extra=()):
    return [(k, v) for k, v in DEFAULT_LAW] + list(extra)


def gauss(t, y, tau):
    if tau <= 0:
        return y
    dt = t[1] - t[0]
    n = int(4 * tau / dt)
    k = np.exp(-0.5 * ((np.arange(-n, n + 1) * dt) / tau) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(y, n, mode="edge"), k, mode="valid")


def rms(a, b, tau, win, align=True):
    ta = fc.arrival(a["t"], a["y"])
    tb = fc.arrival(b["t"], b["y"]) if align else ta
    tt = np.arange(ta + win[0], ta + win[1], 0.002)
    d = np.interp(tt, a["t"], gauss(a["t"], a["y"], tau)) - np.interp(tt - ta + tb, b["t"], gauss(b["t"], b["y"], tau))
    return float(np.sqrt(np.mean(d**2)))


def linearised_bias(runs, h, other, win=(-0.5, 2.9)):
    b = runs[("on", h)]
    ta = fc.arrival(b["t"], b["y"])
    tt = np.arange(ta + win[0], ta + win[1], 0.01)

    def on(r, t, s=0.0):
        return np.interp(t + s, r["t"], r["y"])

    y0 = on(b, tt)
    J = np.stack([(on(runs[("sig5", h)], tt) - y0) / np.log(1.05), (on(runs[("dc5", h)], tt) - y0) / np.log(1.05),
                  (on(b, tt, 0.005) - on(b, tt, -0.005)) / 0.01], 1)
    r = runs[("on", other)]
    d = on(r, tt - ta + fc.arrival(r["t"], r["y"])) - y0
    x, *_ = np.linalg.lstsq(J, d, rcond=None)
    return {"model_mm": h, "data_mm": other, "sigma_rel": float(np.expm1(x[0])), "d_crit_rel": float(np.expm1(x[1])),
            "t_shift_us": float(x[2]), "rms_data_GPa": float(np.sqrt(np.mean(d**2))),
            "rms_after_fit_GPa": float(np.sqrt(np.mean((d - J @ x) ** 2)))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spacings", default="0.1,0.05,0.025,0.0125")
    ap.add_argument("--fit-spacing", type=float, default=0.05)
    ap.add_argument("--taus", default="0,0.05,0.2")
    ap.add_argument("--cache", default="runs/fit_resolution_cache")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    sp = [float(x) for x in a.spacings.split(",")]
    taus = [float(x) for x in a.taus.split(",")]
    os.makedirs(a.cache, exist_ok=True)
    t0 = time.perf_counter()
    runs = {}
    d_crit = dict(DEFAULT_LAW).get("damage.d_crit", "0.007 cm")
    dc5 = f"{round(float(str(d_crit).split()[0]) * 1.05, 12)!r} cm"
    for h in sp:
        runs[("on", h)] = fc.run_case(h, _settings(), cache=a.cache, t_end=7.0)
        runs[("off", h)] = fc.run_case(h, [("damage.model", "none")], cache=a.cache, t_end=7.0)
    for h in (a.fit_spacing, sp[-1]):
        runs[("sig5", h)] = fc.run_case(h, _settings(), sigma_factor=1.05, cache=a.cache, t_end=7.0)
        runs[("dc5", h)] = fc.run_case(h, _settings([("damage.d_crit", dc5)]), cache=a.cache, t_end=7.0)
        runs[("dt2", h)] = fc.run_case(h, _settings(), dt_factor=0.5, cache=a.cache, t_end=7.0)
    tables = []
    for wname, win in WINDOWS.items():
        for tau in taus:
            row = {"window": wname, "tau_us": tau}
            for tag in ("on", "off"):
                row[f"rms_halving_{tag}"] = [rms(runs[(tag, sp[i])], runs[(tag, sp[i + 1])], tau, win)
                                             for i in range(len(sp) - 1)]
            row["rms_fit_to_finest"] = rms(runs[("on", a.fit_spacing)], runs[("on", sp[-1])], tau, win)
            for h in (a.fit_spacing, sp[-1]):
                for k in ("sig5", "dc5", "dt2"):
                    row[f"{k}@{h:g}"] = rms(runs[(k, h)], runs[("on", h)], tau, win, align=False)
            tables.append(row)
    bias = [linearised_bias(runs, h, o) for h in (a.fit_spacing, sp[-1]) for o in sp if o != h]
    out = {"command": " ".join(["python benchmarks/fit_resolution.py"] + (argv or sys.argv[1:])),
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "law": dict(DEFAULT_LAW), "spacings_mm": sp, "fit_spacing_mm": a.fit_spacing,
           "rms": tables, "linearised_bias": bias, "wall_s": round(time.perf_counter() - t0, 1)}
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    for row in tables:
        print(row["window"], f"tau {row['tau_us']}", {k: (np.round(v, 4).tolist() if isinstance(v, list) else
                                                         round(v, 4)) for k, v in row.items()
                                                     if k not in ("window", "tau_us")})
    for b in bias:
        print(f"model {b['model_mm']} mm fitting data {b['data_mm']} mm: Σ {b['sigma_rel']:+.3f}, "
              f"D_crit {b['d_crit_rel']:+.3f}, t_shift {b['t_shift_us']:+.4f} us, "
              f"RMS {b['rms_data_GPa']:.4f} -> {b['rms_after_fit_GPa']:.4f} GPa")
    return 0


if __name__ == "__main__":
    sys.exit(main())
