"""How much of Σ and D_crit the Panov gauge trace carries, against the model's own errors (issue #4 study).

Runs the 1-D Panov model at the truth (Σ = 1.2 GPa, D_crit = 0.007 cm) and with
Σ or D_crit changed by a relative ε, and prints the RMS change of the
``pmma_3`` trace over the spall part of the fit window (from 1.5 µs to 2.9 µs
after the 20 % arrival: pull-back and reload, model time).  A model whose
trace is a smooth function of its parameters changes in proportion to ε; the
hard model's does not.  Beside it, the RMS difference between this resolution
and the one twice as fine (``--gen``, the hard model, as the shipped synthetic
trace is made), at the truth, after the best time shift (±40 ns scan) over
the same part and over the whole default window — the error a twin fit has
to explain away with Σ and D_crit::

    python benchmarks/trace_sensitivity.py --spacing 0.05 [--width 0.02] [--softening reference]

``--width 0`` is the hard model.  13 forward runs (a few seconds each in 1-D).
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from calibration.loss import arrival_time  # noqa: E402
from twin_bias import TRUTH, trace  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spacing", type=float, default=0.05, help="model spacing (mm)")
    ap.add_argument("--gen", type=float, default=None, help="finer spacing for the resolution error (default spacing/2)")
    ap.add_argument("--width", type=float, default=0.0, help="differentiable-mode width (0 = hard model)")
    ap.add_argument("--softening", default=None, help="damage.softening (default: the problem's)")
    ap.add_argument("--part", default="1.5,2.9", help="the spall part: start,end after the arrival (µs)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="further config settings of both models, e.g. damage.growth=traction")
    a = ap.parse_args(argv)
    ex = []
    for kv in a.set:
        k, v = kv.split("=", 1)
        ex.append((k, float(v) if v.replace(".", "", 1).isdigit() else v))
    s0, d0 = TRUTH
    gen = a.gen or a.spacing / 2
    t, y0 = trace(a.spacing, s0, d0, a.width, a.softening, ex)
    ta = arrival_time(t, y0, 0.2 * y0.max())
    p0, p1 = (float(x) for x in a.part.split(","))
    spall = (t >= ta + p0) & (t <= ta + p1)
    whole = (t >= ta - 0.5) & (t <= ta + 2.9)

    def rms(d, sel):
        return float(np.sqrt(np.mean(d[sel] ** 2)))

    mode = "hard" if not a.width else f"width {a.width}"
    print(f"1-D Panov, {a.spacing} mm, {mode}, softening {a.softening or 'default'} {a.set or ''}; RMS change of pmma_3 over "
          f"{ta + p0:.2f}-{ta + p1:.2f} us (GPa)")
    for eps in (1e-3, 1e-2, 5e-2):
        dS = trace(a.spacing, s0 * (1 + eps), d0, a.width, a.softening, ex)[1] - y0
        dD = trace(a.spacing, s0, d0 * (1 + eps), a.width, a.softening, ex)[1] - y0
        print(f"  +{100 * eps:g} %:  Sigma {rms(dS, spall):.5f}   D_crit {rms(dD, spall):.5f}   "
              f"(per unit relative change: {rms(dS, spall) / eps:.3f} / {rms(dD, spall) / eps:.3f})")
    tg, yg = trace(gen, s0, d0, 0.0, a.softening, ex)
    best = None
    for sh in np.linspace(-0.04, 0.04, 161):
        d = np.interp(t, tg + sh, yg) - y0
        cand = (rms(d, whole), rms(d, spall), sh)
        best = cand if best is None or cand[0] < best[0] else best
    print(f"  against the hard {gen} mm trace at the truth, best shift {1000 * best[2]:+.1f} ns: RMS difference "
          f"{best[1]:.5f} over the spall part, {best[0]:.5f} over the whole window")


if __name__ == "__main__":
    main()
