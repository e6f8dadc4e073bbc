"""Linearised bias of the twin fit from resolution and smoothing (issue #4 study).

Runs the 1-D Panov model at the truth (Σ = 1.2 GPa, D_crit = 0.007 cm) as the
generator (hard model, noise-free) and as the fit model, takes the fit
model's sensitivities to Σ and D_crit by central differences at ±5 % and to
the shift by ``dy/dt``, and prints the Gauss–Newton step from the truth,
``−(JᵀJ)⁻¹Jᵀ(y_model − y_generator)``, over windows from 0.5 µs before the
20 % arrival to several ends after it — the bias a fit would have if the loss
were quadratic around the truth::

    python benchmarks/twin_bias.py --fit 0.05 --gen 0.025 [--width 0.02] [--after 2.9,3.3,3.9]

``--width 0`` is the hard model; ``--softening`` sets ``damage.softening`` of both.  About 10 forward runs (seconds each in 1-D).
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from calibration.loss import default_window  # noqa: E402
from jaxsph import api  # noqa: E402

TRUTH = (1.2, 0.007)


def trace(spacing_mm, sigma, d_crit, width=0.0, softening=None, extra=()):
    """``(time µs, pmma_3 GPa)`` of the calibration's law (``cochran-banner``, as
    ``calibration/fit_spall.py`` passes it); ``extra``: further ``(key, value)``
    config settings (``damage.model`` among them replaces the law)."""
    cfg = api.config_for("panov", dim=1)
    kv = [("damage.model", "cochran-banner"),
          ("damage.spall_strength", f"{sigma} GPa"), ("damage.d_crit", f"{d_crit} cm"),
          ("sph.spacing", f"{spacing_mm} mm"), ("run.output_dt", "0.002 us"), ("run.t_end", "8.0 us")]
    if width:
        kv += [("damage.smooth", True), ("damage.width", width)]
    if softening:
        kv += [("damage.softening", softening)]
    kv += list(extra)
    for k, v in kv:
        cfg = api.set_config(cfg, k, v)
    r = api.simulate(cfg)
    return np.asarray(r.time), np.asarray(r.gauge_GPa("pmma_3"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fit", type=float, default=0.05, help="fit model spacing (mm)")
    ap.add_argument("--gen", type=float, default=0.025, help="generator spacing (mm), hard model")
    ap.add_argument("--width", type=float, default=0.02, help="fit model width (0 = hard)")
    ap.add_argument("--after", default="2.9,3.3,3.9", help="window ends after the arrival (µs)")
    ap.add_argument("--softening", default=None, help="damage.softening of both runs (default: the problem's)")
    ap.add_argument("--offset", type=float, default=0.3, help="the generator's time offset (µs)")
    a = ap.parse_args(argv)
    s0, d0 = TRUTH
    sf = a.softening
    t, yg = trace(a.gen, s0, d0, 0.0, sf)
    _, y0 = trace(a.fit, s0, d0, a.width, sf)
    h = 0.05
    cS = (trace(a.fit, s0 * (1 + h), d0, a.width, sf)[1] - trace(a.fit, s0 * (1 - h), d0, a.width, sf)[1]) / (2 * h)
    cD = (trace(a.fit, s0, d0 * (1 + h), a.width, sf)[1] - trace(a.fit, s0, d0 * (1 - h), a.width, sf)[1]) / (2 * h)
    cT = np.gradient(y0, t)
    sig = 0.02 * yg.max()  # the shipped trace's noise
    print(f"fit {a.fit} mm (width {a.width}, softening {sf or 'default'}) against hard {a.gen} mm, truth Σ = {s0} GPa, D_crit = {d0} cm")
    for after in (float(x) for x in a.after.split(",")):
        w0, w1 = (float(w) + a.offset for w in default_window(t - a.offset, yg, after_us=after))
        sel = (t >= w0) & (t <= w1)
        J = np.stack([cS, cD, cT], 1)[sel]
        r = (y0 - yg)[sel]
        d = -np.linalg.lstsq(J, r, rcond=None)[0]
        cov = sig**2 * np.linalg.inv(J.T @ J)
        corr = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
        # the misfit at the truth once the best shift is taken out, against what a 5 % change of
        # Σ or D_crit does to the trace (each with the shift taken out too): information budget
        def perp(a):
            return a - J[:, 2] * (J[:, 2] @ a) / (J[:, 2] @ J[:, 2])

        def rms(a):
            return float(np.sqrt(np.mean(a**2)))

        print(f"  window end {after:.1f} us: RMS misfit at the truth after the best shift {rms(perp(r)):.4f} GPa;"
              f" RMS change from +5 % Sigma {rms(perp(0.05 * J[:, 0])):.4f}, from +5 % D_crit {rms(perp(0.05 * J[:, 1])):.4f} GPa")
        print(f"  window end {after:.1f} us after arrival: dSigma {100 * d[0]:+6.1f} %  dD_crit {100 * d[1]:+6.1f} %"
              f"  dshift {1000 * d[2]:+5.1f} ns  RMS misfit at truth {np.sqrt(np.mean(r**2)):.4f} GPa"
              f"  (2 %-noise s.e. {100 * np.sqrt(cov[0, 0]):.1f} / {100 * np.sqrt(cov[1, 1]):.1f} %, corr {corr:+.2f})")


if __name__ == "__main__":
    main()
