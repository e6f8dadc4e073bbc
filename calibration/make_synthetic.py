"""Generate the SYNTHETIC reference trace ``calibration/data/panov_synthetic.csv``.

This is *not* Panov's measurement (which is not published in machine-readable
form): it is jaxsph's own 1-D Panov run with the hard (non-smooth) damage
model at 2× the default fit resolution (spacing 0.025 mm), known Σ and
D_crit, a time offset (the trace's clock reads ``t_model - offset``, so a
fit should find ``t_shift = offset``), resampled every 2 ns and with
Gaussian noise of 1 % of the peak (0.01 GPa)::

    python -m calibration.make_synthetic --out calibration/data/panov_synthetic.csv

The generating values, offset, noise and seed are written into the header.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from jaxsph import api
from jaxsph.precision import require_float64

from .traces import write_trace_csv

DEFAULTS = dict(spall_strength=1.2, d_crit=0.007, offset=0.3, noise=0.01, seed=2010, spacing=0.025, dt_sample=0.002,
                t_end=8.0)


def generate(spall_strength=1.2, d_crit=0.007, offset=0.3, noise=0.01, seed=2010, spacing=0.025, dt_sample=0.002,
             t_end=8.0, model=None, softening=None, width=None, velocity=None):
    """Return ``(t_us, stress_GPa, header)`` (``model``: the damage law, default the fit's
    (:data:`calibration.fit_spall.DEFAULT_LAW`); ``softening``: ``damage.softening``, default the law's;
    ``width``: generate with the differentiable model of that width instead of the hard one;
    ``velocity``: the flyer's, m/s, default the problem's)."""
    from .fit_spall import _model_config

    cfg = _model_config(1, spacing, model)
    if velocity is not None:
        cfg = api.set_config(cfg, "flyer.velocity", f"{velocity} m/s")
    model = api.resolve_config(cfg)["damage.model"]
    for k, v in (("damage.spall_strength", f"{spall_strength} GPa"),
                 ("damage.d_crit", f"{d_crit} cm"), ("sph.spacing", f"{spacing} mm"),
                 ("run.output_dt", f"{dt_sample} us"), ("run.t_end", f"{t_end} us")):
        cfg = api.set_config(cfg, k, v)
    if softening is not None:
        cfg = api.set_config(cfg, "damage.softening", softening)
    if width is not None:
        cfg = api.set_config(cfg, "damage.smooth", True)
        cfg = api.set_config(cfg, "damage.width", width)
    res = api.simulate(cfg)
    y = res.gauge_GPa("pmma_3")
    rng = np.random.default_rng(seed)
    sig = noise * float(np.max(y))
    t_meas = res.time - offset
    keep = t_meas >= 0.0
    y_noisy = y + sig * rng.standard_normal(len(y))
    header = {
        "SYNTHETIC": "jaxsph-generated trace for tests and demos; NOT the Panov (2006) measurement",
        "generator": "python -m calibration.make_synthetic",
        "damage_model": model, **({} if softening is None else {"damage_softening": softening}),
        "damage_mode": "hard" if width is None else f"differentiable, width {width}",
        "spall_strength": f"{spall_strength} GPa", "d_crit": f"{d_crit} cm",
        "time_offset": f"{offset} us (t_model = t_meas + offset)", "noise_sigma": f"{sig:.6g} GPa ({noise:.3g} of peak)",
        "seed": seed, "model_spacing": f"{spacing} mm", "model_dim": 1, "sampling": f"{dt_sample} us",
        "gauge": "pmma_3 (3rd PMMA layer), longitudinal stress, compression positive",
    }
    return t_meas[keep], y_noisy[keep], header


def main(argv=None):
    """Command line entry; enables JAX's float64 (the model runs in float64), not at import."""
    require_float64("python -m calibration")
    ap = argparse.ArgumentParser(prog="python -m calibration.make_synthetic", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    for k, v in DEFAULTS.items():
        ap.add_argument(f"--{k.replace('_', '-')}", type=type(v), default=v)
    ap.add_argument("--model", default=None, help="damage law (default: the fit's, the nonlocal law)")
    ap.add_argument("--softening", default=None, help="damage.softening of the generator (default: the problem's)")
    ap.add_argument("--width", type=float, default=None,
                    help="generate with the differentiable model of this width (default: the hard model)")
    a = ap.parse_args(argv)
    if a.width is not None and not a.width > 0:
        ap.error(f"--width = {a.width}: expected a positive relative width")
    kw = {k: getattr(a, k) for k in DEFAULTS}
    t, y, h = generate(model=a.model, softening=a.softening, width=a.width, **kw)
    write_trace_csv(a.out, t, y, h)
    print(f"wrote {a.out}: {len(t)} samples, peak {y.max():.3f} GPa (SYNTHETIC)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
