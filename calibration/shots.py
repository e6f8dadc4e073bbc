"""One plate-impact shot as a calibration problem, with the nonlocal fracture law.

The posterior (:mod:`calibration.posterior`), the joint fit of several shots
(:mod:`calibration.joint`) and the experiment design
(:mod:`calibration.design`) all build their models here, so the fracture law
they use is set in one place, :func:`nonlocal_config`:

- ``damage.model = cochran-banner-nonlocal``, ``damage.growth = traction``,
  ``damage.softening = stress``, ``damage.length = 1.0 mm``,
  ``damage.overstress = 0.5`` (the model runs in the differentiable mode,
  whose flag width takes the place of the overstress ramp: see
  :mod:`jaxsph.damage.model`).

A :class:`Shot` is a measured (or synthetic) trace with the configuration
that produced it (flyer velocity, thickness); :func:`make_fit` turns it into a
:class:`calibration.fit_spall.Fit` through the public surface only
(``Fit(model, t_meas, y_meas, names, fixed=, window=)``, ``Fit.residuals``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxsph import api

from . import fit_spall
from .loss import cubic_hermite, default_window
from .model import CalibrationError, SpallModel

__all__ = ["NONLOCAL", "TRUTH", "START", "nonlocal_config", "Shot", "make_model", "make_fit", "twin_trace",
           "residual_fn"]

#: the nonlocal law's settings (config keys without ``damage.``)
NONLOCAL = {"growth": "traction", "softening": "stress", "length": "1.0 mm", "overstress": 0.5}
#: the material's values (Σ GPa, D_crit cm) and the fits' deliberately wrong start
TRUTH = {"spall_strength": 1.2, "d_crit": 0.007}
START = {"spall_strength": 0.8, "d_crit": 0.012}
#: t_split tried in turn (µs): the latest one whose pre-run flags no bond
T_SPLITS = (3.5, 3.0, 2.5, 2.0, 1.5)


def nonlocal_config(dim=1, spacing_mm=0.05, **overrides):
    """The Panov config with the nonlocal fracture law (module docstring).

    ``overrides``: further settings with ``__`` for ``.`` (``flyer__velocity=250``,
    numbers in the schema's unit or strings with a unit), applied last.
    """
    cfg = fit_spall._model_config(dim, spacing_mm, "cochran-banner-nonlocal")
    for k, v in NONLOCAL.items():
        cfg = api.set_config(cfg, f"damage.{k}", v)
    for k, v in overrides.items():
        cfg = api.set_config(cfg, k.replace("__", "."), v)
    return cfg


@dataclasses.dataclass(frozen=True)
class Shot:
    """A gauge trace (``t`` µs, ``y`` GPa) and the settings of its shot
    (``overrides`` for :func:`nonlocal_config`, e.g. ``{"flyer__velocity": 250}``)."""

    t: np.ndarray
    y: np.ndarray
    overrides: dict
    label: str = ""


def make_model(cfg, window_end_us, t_split=None):
    """A :class:`SpallModel` of ``cfg`` up to ``window_end_us`` plus the shift
    bound; ``t_split`` None tries :data:`T_SPLITS` in turn (a thin or fast
    flyer puts tension in the target earlier)."""
    t_end = float(window_end_us) + fit_spall.BOUNDS["t_shift"][1] + 0.1
    last = None
    for ts in ([t_split] if t_split is not None else T_SPLITS):
        try:
            return SpallModel(cfg, t_split=ts, t_end=t_end)
        except CalibrationError as e:
            last = e
    raise last


def make_fit(shot: Shot, *, dim=1, spacing_mm=0.05, names=("spall_strength", "d_crit", "t_shift"), fixed=None,
             window=None, t_split=None):
    """``(Fit, model)`` for one shot (window: :func:`calibration.loss.default_window`)."""
    cfg = nonlocal_config(dim, spacing_mm, **shot.overrides)
    window = tuple(float(w) for w in (window or default_window(shot.t, shot.y)))
    model = make_model(cfg, window[1], t_split)
    return fit_spall.Fit(model, shot.t, shot.y, list(names), fixed=fixed, window=window), model


def residual_fn(problem):
    """``z [p] -> residuals [m]`` (GPa) of a Fit in its unconstrained ``z``; pure."""
    return lambda z: problem.residuals(problem.theta(z))


def twin_trace(*, spacing_mm=0.05, smooth=True, noise=0.01, seed=0, offset=0.3, dt_sample=0.002, t_end=8.0,
               truth=None, **overrides):
    """A synthetic trace ``(t_meas µs, y GPa, header)`` of the nonlocal law at
    ``truth`` (default :data:`TRUTH`): the run's ``pmma_3`` (differentiable
    mode if ``smooth``, else hard), recorded on the model's own output grid
    (``run.output_dt`` unchanged, so the run has the fit model's Δt: Δt is
    the output interval over a whole number of steps) and resampled every
    ``dt_sample`` by the loss's interpolant; the clock reads
    ``t_model − offset``; plus seeded Gaussian noise of ``noise`` GPa."""
    truth = {**TRUTH, **(truth or {})}
    cfg = nonlocal_config(1, spacing_mm, **overrides)
    sets = {"damage.spall_strength": f"{truth['spall_strength']} GPa", "damage.d_crit": f"{truth['d_crit']} cm",
            "run.t_end": f"{t_end} us"}
    if smooth:
        sets["damage.smooth"] = True
    for k, v in sets.items():
        cfg = api.set_config(cfg, k, v)
    res = api.simulate(cfg)
    t_run = np.arange(offset, float(res.time[-1]), dt_sample)
    y = np.asarray(cubic_hermite(t_run, res.time, res.gauge_GPa("pmma_3")))
    rng = np.random.default_rng(seed)
    t = t_run - offset
    keep = t >= 0.0
    y = y + noise * rng.standard_normal(len(y))
    header = {"SYNTHETIC": "jaxsph-generated twin; NOT a measurement", "damage_model": "cochran-banner-nonlocal",
              "damage_mode": "differentiable" if smooth else "hard",
              **{f"damage_{k}": str(v) for k, v in NONLOCAL.items()},
              "spall_strength": f"{truth['spall_strength']} GPa", "d_crit": f"{truth['d_crit']} cm",
              "time_offset": f"{offset} us (t_model = t_meas + offset)", "noise_sigma": f"{noise} GPa",
              "seed": seed, "model_spacing": f"{spacing_mm} mm", "sampling": f"{dt_sample} us",
              **{k.replace("__", "_"): str(v) for k, v in overrides.items()}}
    return t[keep], y[keep], header


def main(argv=None):
    """``python -m calibration.shots --out DIR --velocities 250,304,400``: one
    SYNTHETIC twin trace per flyer velocity, ``DIR/twin_<v>.csv`` (the seed
    of the k-th is ``--seed + k``)."""
    import argparse
    import os

    from jaxsph.precision import require_float64

    from .traces import write_trace_csv

    ap = argparse.ArgumentParser(prog="python -m calibration.shots", description=main.__doc__.split(":")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--velocities", default="250,304,400", help="flyer velocities, m/s (default 250,304,400)")
    ap.add_argument("--thickness", type=float, default=None, help="flyer thickness, mm (default the problem's)")
    ap.add_argument("--spacing", type=float, default=0.05, help="generator spacing, mm (default 0.05)")
    ap.add_argument("--hard", action="store_true", help="the hard model as generator (default: differentiable)")
    ap.add_argument("--noise", type=float, default=0.01, help="Gaussian noise, GPa (default 0.01)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    require_float64("python -m calibration.shots")
    os.makedirs(a.out, exist_ok=True)
    for k, v in enumerate(float(x) for x in a.velocities.split(",")):
        over = {"flyer__velocity": v, **({} if a.thickness is None else {"flyer__thickness": f"{a.thickness} mm"})}
        t, y, h = twin_trace(spacing_mm=a.spacing, smooth=not a.hard, noise=a.noise, seed=a.seed + k, **over)
        path = os.path.join(a.out, f"twin_{v:g}.csv")
        write_trace_csv(path, t, y, h)
        print(f"wrote {path}: {len(t)} samples, peak {y.max():.3f} GPa (SYNTHETIC)")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
