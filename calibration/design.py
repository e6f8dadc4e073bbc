"""Experiment design: which shot pins Σ and D_crit best (Fisher information).

For a shot at the truth (:data:`calibration.shots.TRUTH`), the Fisher
information of the trace residuals in ``u = (log Σ, log D_crit, t_shift)``
under independent Gaussian noise σ is

    F = Jᵀ J / σ²,      J = ∂r/∂u  [m, 3]   (``jax.jacfwd``, three tangents),

and the Cramér–Rao standard errors are ``sqrt(diag F⁻¹)``: for ``log Σ`` and
``log D_crit`` these are *relative* errors of Σ and D_crit.  The
"measurement" is the model's own noise-free trace at the truth sampled every
``dt_sample`` (2 ns, as the shipped synthetic trace), so ``F`` grows with the
number of samples in the window (:func:`calibration.loss.default_window`,
0.5 µs before to 2.9 µs after the 20 % arrival).  Several shots combine by
adding their Fisher matrices in ``(log Σ, log D_crit, t_shift_1 … t_shift_n)``
(each shot its own clock)::

    python -m calibration.design --out DIR [--velocities 200,300,400,500] [--thicknesses 2,3.5,5] \\
        [--spacing 0.1] [--joint 250,304,400]

writes ``DIR/design.json`` and ``DIR/design.png`` and prints the table.  The
configurations differ in Δt, capacities and step counts, so each is its own
compiled program; what is vectorised is the three tangents of ``jacfwd``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.files import atomic_write, save_figure
from jaxsph.precision import require_float64

from . import fit_spall, shots
from .loss import default_window

__all__ = ["fisher", "stderr_from_fisher", "combine", "shot_jacobian", "run_design", "main"]

NAMES = ("log_spall_strength", "log_d_crit", "t_shift")
SIGMA = 0.01  # GPa
T_END = 7.5  # µs, the end of the modelled trace


def fisher(J, sigma=SIGMA):
    """``F = JᵀJ/σ²`` [p, p] from ``J`` [m, p]."""
    J = np.asarray(J, float)
    return J.T @ J / sigma**2


def stderr_from_fisher(F):
    """Cramér–Rao standard errors ``sqrt(diag F⁻¹)`` [p] (inf where F is singular)."""
    F = np.asarray(F, float)
    try:
        cov = np.linalg.inv(F)
    except np.linalg.LinAlgError:
        return np.full(F.shape[0], np.inf)
    return np.sqrt(np.clip(np.diag(cov), 0.0, None))


def combine(Fs):
    """Fisher matrix of several shots [2 + n, 2 + n] from each one's [3, 3] in
    ``(log Σ, log D_crit, t_shift)``: Σ and D_crit shared, one shift each."""
    n = len(Fs)
    out = np.zeros((2 + n, 2 + n))
    for k, F in enumerate(Fs):
        idx = [0, 1, 2 + k]
        out[np.ix_(idx, idx)] += F
    return out


def shot_jacobian(spacing_mm=0.1, dt_sample=0.002, t_split=None, **overrides):
    """``(J [m, 3], info)``: ``∂r/∂u`` at the truth for the shot of
    ``overrides`` (e.g. ``flyer__velocity=250``), u = (log Σ, log D_crit, t_shift)."""
    cfg = shots.nonlocal_config(1, spacing_mm, **overrides)
    # one model to T_END: the window of every shot of the grid ends before it (checked)
    t0 = time.perf_counter()
    probe = shots.make_model(cfg, T_END - fit_spall.BOUNDS["t_shift"][1] - 0.1, t_split)
    y_truth = np.asarray(probe.trace(dict(shots.TRUTH)))
    t_meas = np.arange(0.0, probe.time[-1] - 0.05, dt_sample)
    y_meas = np.interp(t_meas, probe.time, y_truth)
    window = tuple(float(w) for w in default_window(t_meas, y_meas))
    if window[1] > probe.time[-1] - 0.1:
        raise ValueError(f"{overrides}: the window ends at {window[1]:.3f} us, after the model's {T_END} us")
    problem = fit_spall.Fit(probe, t_meas, y_meas, ["spall_strength", "d_crit", "t_shift"], window=window)

    def r_of_u(u):
        return problem.residuals({"spall_strength": jnp.exp(u[0]), "d_crit": jnp.exp(u[1]), "t_shift": u[2]})

    u0 = jnp.asarray([np.log(shots.TRUTH["spall_strength"]), np.log(shots.TRUTH["d_crit"]), 0.0])
    J = np.asarray(jax.jit(jax.jacfwd(r_of_u))(u0))
    info = {"window_us": list(window), "samples": int(J.shape[0]), "t_split_us": probe.t_split,
            "peak_GPa": float(np.max(y_truth)), "wall_s": round(time.perf_counter() - t0, 2)}
    return J, info, r_of_u


def run_design(velocities=(200, 300, 400, 500), thicknesses=(2.0, 3.5, 5.0), joint=(250, 304, 400),
               spacing_mm=0.1, sigma=SIGMA, log=print):
    """The design table (module docstring): design.json's dict."""
    rows, cache = [], {}

    def one(v, th):
        key = (float(v), float(th))
        if key not in cache:
            J, info, _ = shot_jacobian(spacing_mm, flyer__velocity=float(v), flyer__thickness=f"{th} mm")
            F = fisher(J, sigma)
            se = stderr_from_fisher(F)
            cache[key] = (F, {"velocity_m_s": float(v), "thickness_mm": float(th), **info,
                              "rel_stderr_spall_strength": float(se[0]), "rel_stderr_d_crit": float(se[1]),
                              "stderr_t_shift_us": float(se[2]),
                              "corr_sigma_dcrit": float(_corr(F)[0, 1])})
            r = cache[key][1]
            log(f"v {v:5.0f} m/s  flyer {th:3.1f} mm  Σ ±{100 * r['rel_stderr_spall_strength']:.3f} %  "
                f"D_crit ±{100 * r['rel_stderr_d_crit']:.3f} %  corr {r['corr_sigma_dcrit']:+.3f}  "
                f"({r['samples']} samples, {r['wall_s']} s)")
        return cache[key]

    for th in thicknesses:
        for v in velocities:
            rows.append(one(v, th)[1])
    th_joint = 5.0
    Fj = combine([one(v, th_joint)[0] for v in joint])
    sej = stderr_from_fisher(Fj)
    singles = [one(v, th_joint)[1] for v in joint]
    joint_row = {"velocities_m_s": [float(v) for v in joint], "thickness_mm": th_joint,
                 "rel_stderr_spall_strength": float(sej[0]), "rel_stderr_d_crit": float(sej[1]),
                 "corr_sigma_dcrit": float(_corr(Fj)[0, 1])}
    best = min(rows, key=lambda r: r["rel_stderr_spall_strength"])
    log(f"joint {joint} m/s at {th_joint} mm: Σ ±{100 * sej[0]:.3f} %  D_crit ±{100 * sej[1]:.3f} %; best single "
        f"shot for Σ: {best['velocity_m_s']:g} m/s, {best['thickness_mm']:g} mm "
        f"(±{100 * best['rel_stderr_spall_strength']:.3f} %)")
    return {"truth": dict(shots.TRUTH), "sigma_GPa": sigma, "spacing_mm": spacing_mm, "dt_sample_us": 0.002,
            "parameters": list(NAMES), "model": {"damage": "cochran-banner-nonlocal",
                                                 **{f"damage.{k}": str(v) for k, v in shots.NONLOCAL.items()}},
            "grid": rows, "joint": joint_row, "joint_singles": singles,
            "best_single_for_spall_strength": {k: best[k] for k in ("velocity_m_s", "thickness_mm",
                                                                    "rel_stderr_spall_strength", "rel_stderr_d_crit")}}


def _corr(F):
    c = np.linalg.inv(F)
    s = np.sqrt(np.diag(c))
    return c / np.outer(s, s)


def plot(design, path):
    """Relative stderr of Σ and D_crit against velocity, one line per thickness; the joint set as a marker."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, key, title in zip(axes, ("rel_stderr_spall_strength", "rel_stderr_d_crit"), ("Σ", "D_crit")):
        for th in sorted({r["thickness_mm"] for r in design["grid"]}):
            rr = [r for r in design["grid"] if r["thickness_mm"] == th]
            ax.plot([r["velocity_m_s"] for r in rr], [100 * r[key] for r in rr], "o-", label=f"flyer {th:g} mm")
        ax.axhline(100 * design["joint"][key], color="k", ls="--",
                   label="joint " + "+".join(f"{v:g}" for v in design["joint"]["velocities_m_s"]) + " m/s")
        ax.set_yscale("log")
        for axis in (ax.yaxis.set_major_formatter, ax.yaxis.set_minor_formatter):
            axis(matplotlib.ticker.FuncFormatter(lambda y, _: f"{y:g}"))
        ax.set_xlabel("flyer velocity (m/s)")
        ax.set_ylabel(f"relative stderr of {title} (%)")
        ax.set_title(f"{title}, σ = {1e3 * design['sigma_GPa']:g} MPa noise")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def table(design) -> str:
    lines = ["velocity m/s  flyer mm  Σ rel. stderr %  D_crit rel. stderr %  corr(Σ, D_crit)  samples"]
    for r in design["grid"]:
        lines.append(f"{r['velocity_m_s']:12.0f}  {r['thickness_mm']:8.1f}"
                     f"  {100 * r['rel_stderr_spall_strength']:15.3f}"
                     f"  {100 * r['rel_stderr_d_crit']:20.3f}  {r['corr_sigma_dcrit']:+15.3f}  {r['samples']:7d}")
    j = design["joint"]
    lines.append(f"joint {'+'.join(f'{v:g}' for v in j['velocities_m_s'])} m/s, {j['thickness_mm']:g} mm: "
                 f"Σ {100 * j['rel_stderr_spall_strength']:.3f} %, D_crit {100 * j['rel_stderr_d_crit']:.3f} %, "
                 f"corr {j['corr_sigma_dcrit']:+.3f}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m calibration.design", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output directory: design.json, design.png")
    ap.add_argument("--velocities", default="200,300,400,500", help="flyer velocities, m/s")
    ap.add_argument("--thicknesses", default="2,3.5,5", help="flyer thicknesses, mm")
    ap.add_argument("--joint", default="250,304,400", help="velocities of the combined set (5 mm flyer)")
    ap.add_argument("--spacing", type=float, default=0.1, help="model spacing, mm (default 0.1)")
    ap.add_argument("--sigma", type=float, default=SIGMA, help="noise, GPa (default 0.01)")
    a = ap.parse_args(argv)

    def floats(s):
        return [float(x) for x in s.split(",") if x.strip()]

    require_float64("calibration.design")
    d = run_design(floats(a.velocities), floats(a.thicknesses), floats(a.joint), a.spacing, a.sigma)
    os.makedirs(a.out, exist_ok=True)
    with atomic_write(os.path.join(a.out, "design.json")) as f:
        f.write(json.dumps(fit_spall._json_safe(d), indent=2, allow_nan=False))
    plot(d, os.path.join(a.out, "design.png"))
    print(table(d))
    print(f"wrote {a.out}/design.json, design.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
